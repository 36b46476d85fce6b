"""Experiment folders -> a table of images (trial, side, step, path), with clear problem reports.

Layouts accepted (DESIGN.md, "Experiment folder")::

    EXP/experiment.toml           optional metadata (rockrotate.config.Experiment)
    EXP/rock_rotate/left/*.jpg    images in step order (natural sort of file names)
    EXP/rock_rotate/right/*.jpg
    EXP/control/left/*.jpg
    EXP/control/right/*.jpg

or one sequence per side whose later part is the control (as in Figs. 2-4), marked in
``EXP/manifest.toml``::

    [sequence]
    control_start = 12            # 0-based position (natural order) of the first control image
    # control_first = "DSC_0456.jpg"   # ... or its file name
    [sequence.right]              # optional per-side override
    control_first = "DSC_0789.jpg"

with the images in ``EXP/left/`` and ``EXP/right/``. Optionally ``EXP/fill/*.jpg``: photographs
of the mixed fill before the first rock (either camera), whose I_s is the mixed level the
control must rise above for a "segregated" verdict (``rockrotate.config.VerdictRules``).
Only files directly in a side folder
with an image suffix count; hidden files and names containing ``label``, ``truth`` or
``mask`` (ground truth written beside synthetic photographs) are skipped.
"""
from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..errors import RockrotateError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TRIALS = ("rock_rotate", "control")
SIDES = ("left", "right")
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".tif", ".tiff", ".nef", ".cr2", ".cr3",
                            ".arw", ".dng", ".raf", ".orf", ".rw2"})
_SKIP = re.compile(r"label|truth|mask", re.IGNORECASE)
_DIGITS = re.compile(r"(\d+)")
MANIFEST = "manifest.toml"
FILL = "fill"                     # EXP/fill/: photographs of the mixed fill, before any rock


def natural_key(name: str) -> tuple:
    """Sort key that orders ``img2`` before ``img10`` (digits compared as numbers)."""
    parts = _DIGITS.split(name)
    return tuple((0, int(p), p) if p.isdigit() else (1, p.lower(), p) for p in parts)


def list_images(folder: Path) -> list[Path]:
    """Image files directly in ``folder``, naturally sorted (see module docstring)."""
    return sorted((p for p in folder.iterdir()
                   if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES
                   and not p.name.startswith(".") and not _SKIP.search(p.stem)),
                  key=lambda p: natural_key(p.name))


@dataclass(frozen=True)
class ExperimentImages:
    """The images of one experiment folder and what is wrong with it.

    Attributes
    ----------
    folder : Path
    images : DataFrame
        Columns trial, side, step (0-based within trial and side), path (str).
    problems : list of str
        One line each, naming the folder or file; analysis continues with what is there.
    layout : str
        ``"folders"`` or ``"sequence"``.
    """

    folder: Path
    images: pd.DataFrame
    problems: list[str] = field(default_factory=list)
    layout: str = "folders"


def _rows(trial: str, side: str, paths: list[Path]) -> list[dict]:
    return [{"trial": trial, "side": side, "step": i, "path": str(p)}
            for i, p in enumerate(paths)]


def _read_manifest(path: Path) -> dict:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise RockrotateError(f"{path}: cannot read manifest ({error})") from None
    sequence = data.get("sequence")
    if not isinstance(sequence, dict):
        raise RockrotateError(f"{path}: needs a [sequence] table with control_start or "
                              "control_first")
    return sequence


def _split_sequence(folder: Path, side: str, paths: list[Path], spec: dict,
                    manifest: Path) -> list[dict]:
    if "control_first" in spec:
        names = [p.name for p in paths]
        if spec["control_first"] not in names:
            raise RockrotateError(f"{manifest}: control_first = {spec['control_first']!r} is "
                                  f"not an image in {folder / side}")
        start = names.index(spec["control_first"])
    elif "control_start" in spec:
        start = spec["control_start"]
        if not isinstance(start, int) or not 0 < start < len(paths):
            raise RockrotateError(f"{manifest}: control_start must be an integer in "
                                  f"[1, {len(paths) - 1}] for {side}, got {start!r}")
    else:
        raise RockrotateError(f"{manifest}: [sequence] needs control_start or control_first")
    return _rows("rock_rotate", side, paths[:start]) + _rows("control", side, paths[start:])


def find_fill_images(folder: str | Path) -> list[Path]:
    """Photographs of the mixed fill (``EXP/fill/``), naturally sorted; [] without them."""
    fill = Path(folder) / FILL
    return list_images(fill) if fill.is_dir() else []


def find_images(folder: str | Path) -> ExperimentImages:
    """Discover the images of one experiment folder.

    Parameters
    ----------
    folder : path
        The experiment folder (layouts in the module docstring).

    Returns
    -------
    ExperimentImages
        The table and the problems found (missing side or trial, unequal step counts).

    Raises
    ------
    RockrotateError
        If the folder does not exist, holds no images in a known layout, or its manifest is
        malformed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RockrotateError(f"{folder}: not a folder")
    rows: list[dict] = []
    problems: list[str] = []
    manifest = folder / MANIFEST
    if manifest.is_file():
        layout = "sequence"
        sequence = _read_manifest(manifest)
        for side in SIDES:
            side_dir = folder / side
            paths = list_images(side_dir) if side_dir.is_dir() else []
            if not paths:
                problems.append(f"{side_dir}: missing side (no images)")
                continue
            spec = {k: v for k, v in sequence.items() if not isinstance(v, dict)}
            spec.update(sequence.get(side, {}))
            rows += _split_sequence(folder, side, paths, spec, manifest)
    else:
        layout = "folders"
        if not any((folder / t).is_dir() for t in TRIALS):
            raise RockrotateError(f"{folder}: no rock_rotate/ or control/ folder and no "
                                  f"{MANIFEST}; not an experiment folder")
        for trial in TRIALS:
            if not (folder / trial).is_dir():
                problems.append(f"{folder / trial}: missing trial")
                continue
            for side in SIDES:
                side_dir = folder / trial / side
                paths = list_images(side_dir) if side_dir.is_dir() else []
                if not paths:
                    problems.append(f"{side_dir}: missing side (no images)")
                rows += _rows(trial, side, paths)
    images = pd.DataFrame(rows, columns=["trial", "side", "step", "path"])
    if images.empty:
        raise RockrotateError(f"{folder}: no images found")
    counts = images.groupby(["trial", "side"]).size()
    for trial in TRIALS:
        per_side = {s: int(counts.get((trial, s), 0)) for s in SIDES}
        if all(per_side.values()) and len(set(per_side.values())) > 1:
            problems.append(f"{folder}: unequal step counts in {trial}: "
                            + ", ".join(f"{s} {n}" for s, n in per_side.items()))
    return ExperimentImages(folder=folder, images=images, problems=problems, layout=layout)


def image_size_problems(measured: pd.DataFrame) -> list[str]:
    """One line per image whose (height, width) differs from its camera's most common size.

    Each side is one camera (the paper used one for left-leaning and one for right-leaning
    photographs), so sizes are compared within a side only. ``measured`` has columns path,
    height_px, width_px and optionally side; rows of unreadable files (NaN) are skipped.
    """
    sizes = measured.dropna(subset=["height_px", "width_px"])
    groups = sizes.groupby("side", sort=False) if "side" in sizes else [(None, sizes)]
    problems = []
    for _, group in groups:
        pairs = list(zip(group["height_px"].astype(int), group["width_px"].astype(int)))
        if not pairs:
            continue
        common = max(sorted(set(pairs)), key=pairs.count)
        problems += [f"{path}: image size {w}x{h} px differs from the other images' "
                     f"{common[1]}x{common[0]} px from the same camera"
                     for path, (h, w) in zip(group["path"], pairs) if (h, w) != common]
    return problems


def is_experiment_folder(folder: Path) -> bool:
    """True when ``folder`` looks like an experiment (trial folders or a manifest)."""
    return (folder / MANIFEST).is_file() or any((folder / t).is_dir() for t in TRIALS)


def find_experiments(root: str | Path) -> list[Path]:
    """Every experiment folder under ``root`` (itself included), naturally sorted.

    The search does not descend into an experiment folder or into ``*-analysis`` outputs.
    """
    root = Path(root)
    if not root.is_dir():
        raise RockrotateError(f"{root}: not a folder")
    found: list[Path] = []

    def walk(folder: Path) -> None:
        if folder.name.endswith("-analysis") or folder.name.startswith("."):
            return
        if is_experiment_folder(folder):
            found.append(folder)
            return
        for child in sorted((c for c in folder.iterdir() if c.is_dir()),
                            key=lambda c: natural_key(c.name)):
            walk(child)

    walk(root)
    if not found:
        raise RockrotateError(f"{root}: no experiment folders found (folders with "
                              f"rock_rotate/, control/ or {MANIFEST})")
    return found

"""Orchestration: an experiment folder -> measurements, verdict, report; a batch -> summary.

Nothing here computes anything itself: images come from :mod:`rockrotate.io.experiment`,
colours from :func:`rockrotate.segment.calibrate` (once per experiment), I_s from
:func:`rockrotate.measure.measure_image`, the verdict from :func:`rockrotate.classify
.classify_series`, theory from :mod:`rockrotate.theory`, figures from :mod:`rockrotate.report`.
A bad file is recorded with its path and the rest goes on.
"""
from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import __version__, theory
from .classify import Verdict, classify_series
from .config import AnalysisConfig, Experiment
from .errors import RockrotateError
from .io.experiment import (FILL, find_experiments, find_fill_images, find_images,
                            image_size_problems)
from .series import SIDES, TRIALS

MEASUREMENT_COLUMNS = ["trial", "side", "step", "path", "intensity_of_segregation",
                       "fraction_a", "cells_used", "lacey_index", "height_px", "width_px"]

# Worker state: the colour model is sent once per worker process, not once per image.
_WORKER: dict[str, Any] = {}


def _init_worker(grid, calibration, colors) -> None:
    _WORKER.update(grid=grid, calibration=calibration, colors=colors)


def _measure_path(path: str) -> dict:
    """Measure one image in a worker; errors come back as text, never raised."""
    from .io.images import read_image
    from .measure import measure_image

    try:
        image = read_image(path)
        m = measure_image(image, grid=_WORKER["grid"], calibration=_WORKER["calibration"],
                          colors=_WORKER["colors"])
        out = {"intensity_of_segregation": float(m.intensity_of_segregation),
               "fraction_a": float(m.fraction_a), "cells_used": int(m.cells_used),
               "height_px": int(image.shape[0]), "width_px": int(image.shape[1])}
        lacey = getattr(m, "lacey", None)
        out["lacey_index"] = float(lacey) if lacey is not None else np.nan
        return out
    except (RockrotateError, OSError, ValueError, ArithmeticError, RuntimeWarning) as error:
        # RuntimeWarning: numerical trouble that a strict warning filter turned into an error
        return {"error": " ".join(str(error).split()) or type(error).__name__}


def _workers(requested: int | None, n_jobs: int) -> int:
    return max(1, min(requested or os.cpu_count() or 1, n_jobs))


def _context():
    """Start workers with ``forkserver`` where available: forking a process that already
    runs threads (numba, dask, tqdm) can deadlock, and Python >= 3.12 warns about it."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _map(function, items: list, *, workers: int, initializer=None, initargs=(),
         progress: bool, desc: str) -> list:
    """``[function(i) for i in items]`` in worker processes, in order, with a progress bar."""
    from tqdm import tqdm

    bar = tqdm(total=len(items), desc=desc, unit="img" if desc == "measuring" else "exp",
               file=sys.stderr, disable=not progress, leave=False)
    try:
        if workers == 1:
            if initializer:
                initializer(*initargs)
            out = []
            for item in items:
                out.append(function(item))
                bar.update()
            return out
        with ProcessPoolExecutor(max_workers=workers, initializer=initializer,
                                 initargs=initargs, mp_context=_context()) as pool:
            out = []
            for result in pool.map(function, items, chunksize=max(1, len(items) // (8 * workers))):
                out.append(result)
                bar.update()
            return out
    finally:
        bar.close()


def _calibration_sample(images: pd.DataFrame, n: int) -> list[str]:
    """Up to ``n`` paths spread evenly over every (trial, side) series, first and last kept."""
    paths: list[str] = []
    groups = [g for _, g in images.groupby(["trial", "side"], sort=True)]
    per = max(1, -(-n // max(len(groups), 1)))
    for group in groups:
        index = np.unique(np.round(np.linspace(0, len(group) - 1, per)).astype(int))
        paths += list(group["path"].iloc[index])
    return paths[:max(n, len(groups))]


def theory_metadata(experiment: Experiment) -> dict:
    """Experiment metadata plus f/f_c (Eq. 16, paper constants) and the predicted outcome."""
    out = experiment.to_user()
    out["size_ratio"] = experiment.size_ratio
    if experiment.missing:
        out.update(f_over_fc=None, predicted=None, boundary_length_cm=None,
                   theory_note=f"f/f_c needs {', '.join(experiment.missing)} (experiment.toml "
                               "or command-line flags)")
        return out
    c, d = experiment.concentration, experiment.size_ratio
    ratio = float(theory.frequency_ratio(experiment.length, experiment.height, d, c))
    out.update(f_over_fc=ratio, predicted=theory.predicted_outcome(ratio),
               peclet=float(theory.peclet(theory.PAPER_BETA, theory.PAPER_ALPHA, c, d)),
               boundary_length_cm=float(theory.boundary_aspect_ratio(d, c))
               * experiment.height / 1e-2,
               beta=theory.PAPER_BETA, alpha=theory.PAPER_ALPHA,
               theory_note="Eq. 16 with the paper's beta = 0.2, alpha = 4")
    return out


@dataclass
class ExperimentResult:
    """Everything :func:`analyze_experiment` found about one experiment.

    Attributes
    ----------
    folder : Path
    experiment : Experiment
    measurements : DataFrame
        One row per image (:data:`MEASUREMENT_COLUMNS` plus ``error``; NaN I_s where the
        image failed and ``error`` says why).
    verdict : Verdict
    problems : list of str
        Files and series that could not be used, one line each, naming them.
    metadata : dict
        Experiment metadata and theory (f/f_c).
    overlays : list of (str, ndarray)
        Captioned overlay images for the report.
    config : AnalysisConfig
    fill : dict or None
        The mixed fill's photographs (``EXP/fill/``): ``images``, their
        ``intensity_of_segregation`` and the ``mixed_level`` (their mean) the verdict used;
        None without fill photographs or when the rules gave a mixed level.
    """

    folder: Path
    experiment: Experiment
    measurements: pd.DataFrame
    verdict: Verdict
    problems: list[str]
    metadata: dict
    overlays: list = field(default_factory=list)
    config: AnalysisConfig = field(default_factory=AnalysisConfig)
    fill: dict | None = None

    @property
    def failures(self) -> list[str]:
        """The images (series and fill) that could not be read or measured, ``"path:
        reason"`` each."""
        bad = self.measurements[self.measurements["error"].notna()]
        return ([f"{p}: {e}" for p, e in zip(bad["path"], bad["error"])]
                + list((self.fill or {}).get("errors", [])))

    @property
    def failed(self) -> bool:
        """True when some image could not be measured."""
        return bool(self.failures)

    def to_dict(self) -> dict:
        """The content of ``verdict.json``.

        Keys: ``verdict`` (mixed | segregated | boundary | inconclusive), ``reasons``,
        ``plateaus`` ({trial: {side: {mean, uncertainty, start_step, steps, ...}}}),
        ``decisions`` (each with estimate, interval, ``statistic``, ``threshold``, rule,
        passed), ``reference``, ``rules``, ``excluded``, ``experiment`` (metadata with
        size_ratio, ``f_over_fc``, predicted, boundary_length_cm), ``problems``, ``images``
        (total, measured), ``fill`` (the mixed fill's photographs, their I_s and the mixed
        level from them, or None), ``config`` and ``rockrotate_version``.
        """
        config = asdict(self.config)
        return {**self.verdict.to_dict(), "experiment": self.metadata,
                "problems": list(self.problems), "fill": self.fill,
                "images": {"total": int(len(self.measurements)),
                           "measured": int(self.measurements["error"].isna().sum())},
                "config": config, "rockrotate_version": __version__}

    def summary_row(self) -> dict:
        """One row of a batch ``summary.csv``."""
        row = {k: self.metadata.get(k) for k in ("name", "small_mm", "large_mm", "size_ratio",
                                                 "length_cm", "height_cm", "concentration")}
        row["verdict"] = self.verdict.verdict
        for trial in TRIALS:
            for side in SIDES:
                p = self.verdict.plateaus.get(trial, {}).get(side)
                row[f"plateau_{trial}_{side}"] = None if p is None else p.mean
                row[f"plateau_{trial}_{side}_uncertainty"] = None if p is None else p.uncertainty
        row["f_over_fc"] = self.metadata.get("f_over_fc")
        row["predicted"] = self.metadata.get("predicted")
        row["images"] = int(len(self.measurements))
        row["problems"] = len(self.problems)
        row["folder"] = str(self.folder)
        row["error"] = None
        return row

    def write(self, out: str | Path) -> Path:
        """Write measurements.csv, verdict.json, figures and report.html into ``out``."""
        from .io.write import write_bytes, write_csv, write_json, write_text
        from .report import figure_png, plot_overlay, plot_series, render_report_html

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / "measurements.csv", self.measurements)
        write_json(out / "verdict.json", self.to_dict())
        good = self.measurements[self.measurements["error"].isna()]
        figures = {}
        if not good.empty:
            ax = plot_series(good, verdict=self.verdict,
                             title=f"{self.metadata.get('name')}: verdict "
                                   f"{self.verdict.verdict}")
            figures["I_s against step (solid: left-leaning, dashed: right-leaning; thick: "
                    "plateau with its 95% band)"] = png = figure_png(ax)
            write_bytes(out / "series.png", png)
        overlays = []
        for i, (caption, rgb) in enumerate(self.overlays):
            png = figure_png(plot_overlay(rgb, title=caption))
            write_bytes(out / f"overlay_{i}.png", png)
            overlays.append((caption, png))
        html = render_report_html(title=f"rockrotate analysis: {self.metadata.get('name')}",
                                  verdict=self.to_dict(), metadata=self.metadata,
                                  figures=figures, overlays=overlays, problems=self.problems)
        write_text(out / "report.html", html)
        return out


def default_output(folder: str | Path) -> Path:
    """``EXP/../<name>-analysis`` [path]."""
    folder = Path(folder).resolve()
    return folder.parent / f"{folder.name}-analysis"


def check_output(out: str | Path, inputs: Path) -> Path:
    """Refuse an output folder inside (or equal to) the input folder."""
    out, inputs = Path(out).resolve(), Path(inputs).resolve()
    if out == inputs or inputs in out.parents:
        raise RockrotateError(f"--out {out} is inside the input folder {inputs}; "
                              "outputs never go into the input folders")
    return out


def _overlays(table: pd.DataFrame, config: AnalysisConfig, calibration) -> list:
    """A few captioned overlays: first and last image of each trial (left side first)."""
    from .io.images import read_image
    from .measure import measure_image

    try:
        from .overlay import render_overlay
    except ImportError:  # the overlay module is optional: show the photograph itself
        def render_overlay(image, measurement):
            return image

    picks = []
    for trial in TRIALS:
        rows = table[(table["trial"] == trial) & table["error"].isna()]
        if rows.empty:
            continue
        side = "left" if (rows["side"] == "left").any() else rows["side"].iloc[0]
        rows = rows[rows["side"] == side]
        picks += [rows.iloc[0], rows.iloc[-1]] if len(rows) > 1 else [rows.iloc[0]]
    out = []
    for row in picks[:config.overlay_images]:
        try:
            image = read_image(row["path"])
            m = measure_image(image, grid=config.grid, calibration=calibration,
                              colors=config.colors, return_labels=True)
            out.append((f"{row['trial']}/{row['side']} step {row['step']} "
                        f"({Path(row['path']).name}): I_s = {m.intensity_of_segregation:.3f}",
                        render_overlay(image, m)))
        except (RockrotateError, OSError, ValueError, ArithmeticError, RuntimeWarning) as error:
            out.append((f"{row['path']}: no overlay ({error})",
                        np.full((8, 64, 3), 255, np.uint8)))
    return out


def _calibrate(folder: Path, paths: list[str], config: AnalysisConfig, problems: list[str]):
    """One colour model for the experiment from a spread of its images.

    An image that cannot be read or breaks the calibration is left out and named in
    ``problems``; the measurement pass reports it again if it cannot be measured either.
    """
    from .io.images import read_image
    from .segment import calibrate

    sample = {}
    for path in paths:
        try:
            sample[path] = read_image(path)
        except (RockrotateError, OSError, ValueError):
            pass  # the measurement pass names the file
    if not sample:
        raise RockrotateError(f"{folder}: none of the calibration images could be read")
    trouble = (RockrotateError, ValueError, ArithmeticError, RuntimeWarning)
    try:
        return calibrate(list(sample.values()), colors=config.colors)
    except trouble:
        pass
    usable = []
    for path, image in sample.items():
        try:
            calibrate([image], colors=config.colors)
            usable.append(image)
        except trouble as error:
            problems.append(f"{path}: left out of the colour calibration "
                            f"({' '.join(str(error).split()) or type(error).__name__})")
    if not usable:
        raise RockrotateError(f"{folder}: colour calibration failed on every sampled image")
    return calibrate(usable, colors=config.colors)


def analyze_experiment(folder: str | Path, config: AnalysisConfig | None = None, *,
                       out: str | Path | None = None) -> ExperimentResult:
    """Analyse one experiment folder: calibrate once, measure every image, classify.

    Parameters
    ----------
    folder : path
        Experiment folder (layouts in :mod:`rockrotate.io.experiment`).
    config : AnalysisConfig, optional
    out : path, optional
        When given, the results are written there (see :meth:`ExperimentResult.write`).

    Returns
    -------
    ExperimentResult

    Raises
    ------
    RockrotateError
        If the folder has no images, the colour calibration fails, or no image at all
        could be measured.
    """
    config = config or AnalysisConfig()
    folder = Path(folder)
    if out is not None:
        check_output(out, folder)
    found = find_images(folder)
    experiment = Experiment.from_folder(folder, **config.overrides)
    problems = list(found.problems)
    images = found.images

    calibration = _calibrate(folder, _calibration_sample(images, config.calibration_images),
                             config, problems)

    paths = list(images["path"])
    # the mixed fill's photographs (EXP/fill/), measured alongside, unless a level is given
    fill_paths = ([] if config.rules.mixed_level is not None
                  else [str(p) for p in find_fill_images(folder)])
    results = _map(_measure_path, paths + fill_paths,
                   workers=_workers(config.workers, len(paths) + len(fill_paths)),
                   initializer=_init_worker, initargs=(config.grid, calibration, config.colors),
                   progress=config.progress, desc="measuring")
    rules, fill = _fill_rules(folder, config.rules, fill_paths, results[len(paths):], problems)
    results = results[:len(paths)]
    measured = pd.DataFrame(results, index=images.index)
    for column in MEASUREMENT_COLUMNS[4:] + ["error"]:
        if column not in measured:
            measured[column] = np.nan if column != "error" else None
    table = pd.concat([images, measured[MEASUREMENT_COLUMNS[4:]]], axis=1)
    table["error"] = pd.Series([e if isinstance(e, str) else None for e in measured["error"]],
                               index=table.index, dtype=object)
    problems += [f"{p}: {e}" for p, e in zip(table["path"], table["error"]) if e is not None]
    problems += image_size_problems(table)
    good = table[table["error"].isna()]
    if good.empty:
        raise RockrotateError(f"{folder}: no image could be measured (first error: "
                              f"{table['error'].dropna().iloc[0]})")
    verdict = classify_series(good, rules=rules)
    result = ExperimentResult(folder=folder, experiment=experiment, measurements=table,
                              verdict=verdict, problems=problems,
                              metadata=theory_metadata(experiment),
                              overlays=_overlays(table, config, calibration), config=config,
                              fill=fill)
    if out is not None:
        result.write(out)
    return result


def _fill_rules(folder: Path, rules, paths: list[str], results: list[dict],
                problems: list[str]):
    """The verdict rules with the mixed level measured on the fill photographs (their mean
    I_s), and what was measured there (None without fill photographs)."""
    if not paths:
        return rules, None
    values = [r["intensity_of_segregation"] for r in results if "error" not in r]
    errors = [f"{p}: {r['error']}" for p, r in zip(paths, results) if "error" in r]
    problems += errors
    fill = {"images": paths, "intensity_of_segregation": values, "mixed_level": None,
            "errors": errors}
    if not values:
        problems.append(f"{folder / FILL}: no fill photograph could be measured; whether the "
                        f"control segregated is not checked")
        return rules, fill
    fill["mixed_level"] = float(np.mean(values))
    return replace(rules, mixed_level=fill["mixed_level"]), fill


def _batch_one(args: tuple[str, str, AnalysisConfig]) -> dict:
    """Analyse and write one experiment of a batch; failures come back as a row."""
    folder, out, config = args
    try:
        result = analyze_experiment(folder, config, out=out)
        return {"row": result.summary_row(), "problems": result.problems,
                "failures": result.failures}
    except (RockrotateError, OSError, ValueError) as error:
        name = Path(folder).name
        row = {"name": name, "verdict": "failed", "folder": folder,
               "error": " ".join(str(error).split())}
        try:
            meta = theory_metadata(Experiment.from_folder(folder, **config.overrides))
            row.update({k: meta.get(k) for k in ("small_mm", "large_mm", "size_ratio",
                                                 "length_cm", "height_cm", "concentration",
                                                 "f_over_fc", "predicted")})
        except RockrotateError:
            pass
        return {"row": row, "problems": [f"{folder}: {row['error']}"],
                "failures": [f"{folder}: {row['error']}"]}


SUMMARY_COLUMNS = ["name", "small_mm", "large_mm", "size_ratio", "length_cm", "height_cm",
                   "concentration", "verdict"] + [
    f"plateau_{t}_{s}{u}" for t in TRIALS for s in SIDES for u in ("", "_uncertainty")] + [
    "f_over_fc", "predicted", "images", "problems", "folder", "error"]


@dataclass
class BatchResult:
    """Outcome of :func:`analyze_batch`: the summary table and every problem, named."""

    summary: pd.DataFrame
    problems: list[str]
    failures: list[str]
    out: Path

    @property
    def failed(self) -> bool:
        """True when an experiment or an image failed."""
        return bool(self.failures)


def analyze_batch(root: str | Path, config: AnalysisConfig | None = None, *,
                  out: str | Path | None = None, scheduler: str | None = None,
                  workers: int | None = None) -> BatchResult:
    """Analyse every experiment folder under ``root``; write each and a ``summary.csv``.

    Experiments run in parallel — local worker processes by default, or tasks on the
    dask.distributed cluster at ``scheduler`` — each measuring its images serially.

    Parameters
    ----------
    root : path
    config : AnalysisConfig, optional
    out : path, optional
        Output folder (default ``ROOT/../<root>-analysis``); experiment ``NAME`` goes to
        ``out/NAME-analysis`` and the summary to ``out/summary.csv``.
    scheduler : str, optional
        Address of a dask.distributed scheduler (``tcp://host:8786``), or a
        ``distributed.Client`` object.
    workers : int, optional
        Local worker processes (default: all cores).
    """
    from .io.write import write_csv

    config = config or AnalysisConfig()
    root = Path(root)
    folders = find_experiments(root)
    out = check_output(out if out is not None else default_output(root), root)
    inner = replace(config, workers=1, progress=False)
    names = [f.name for f in folders]
    jobs = [(str(f), str(out / (f"{f.name}-analysis" if names.count(f.name) == 1 else
                                f"{f.parent.name}-{f.name}-analysis")), inner)
            for f in folders]
    if scheduler is not None:
        results = _run_dask(jobs, scheduler, progress=config.progress)
    else:
        results = _map(_batch_one, jobs, workers=_workers(workers or config.workers, len(jobs)),
                       progress=config.progress, desc="experiments")
    summary = pd.DataFrame([r["row"] for r in results])
    summary = summary.reindex(columns=SUMMARY_COLUMNS + [c for c in summary.columns
                                                         if c not in SUMMARY_COLUMNS])
    write_csv(out / "summary.csv", summary)
    problems = [p for r in results for p in r["problems"]]
    problems += _batch_diagram(summary, out)
    failures = [p for r in results for p in r["failures"]]
    return BatchResult(summary=summary, problems=problems, failures=failures, out=out)


def _batch_diagram(summary: pd.DataFrame, out: Path) -> list[str]:
    """Write ``out/diagram.png`` (Fig. 5a of the batch, with the fit when K is bounded).

    Returns a one-line note when the diagram or the fit cannot be made (missing metadata,
    unbounded K); the batch itself is not failed by that.
    """
    from .fit import check_summary, fit_summary
    from .io.write import write_figure
    from .report import plot_phase_diagram

    needed = ["small_mm", "large_mm", "length_cm", "height_cm", "concentration"]
    usable = summary.dropna(subset=needed)
    if usable.empty:
        return [f"{out / 'diagram.png'}: not drawn (no experiment has "
                f"{', '.join(needed)})"]
    notes = []
    try:
        fit = fit_summary(usable)
    except RockrotateError as error:
        fit = None
        notes.append(f"{out / 'diagram.png'}: drawn without a fitted curve ({error})")
    frame = check_summary(usable, source="summary")
    write_figure(out / "diagram.png", plot_phase_diagram(frame, fit=fit).figure, dpi=130)
    return notes


def _run_dask(jobs: list, scheduler, *, progress: bool) -> list:
    """Run batch jobs as dask.distributed tasks (the optional ``cluster`` extra)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RockrotateError("--scheduler needs dask.distributed: pip install "
                              "'rockrotate[cluster]'") from None
    from tqdm import tqdm

    own = not hasattr(scheduler, "submit")
    try:
        client = Client(scheduler, timeout="10s") if own else scheduler
    except (OSError, TimeoutError) as error:
        raise RockrotateError(f"--scheduler {scheduler}: cannot connect ({error})") from None
    try:
        futures = client.map(_batch_one, jobs, pure=False)
        with tqdm(total=len(futures), desc="experiments", file=sys.stderr,
                  disable=not progress, leave=False) as bar:
            for _ in as_completed(futures):
                bar.update()
        return client.gather(futures)
    finally:
        if own:
            client.close()

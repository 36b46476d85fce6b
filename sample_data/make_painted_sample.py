"""Make a small synthetic experiment folder with rockrotate's test painter.

The shipped sample (``sample_data/twin-3-5mm-46cm``) is made by the digital twin; this script
paints the simpler, twin-free folders the pipeline tests use (tests/rockrotate/_rr_painted.py).

Usage (from the repository root)::

    python sample_data/make_painted_sample.py --out /tmp/exp-3-5mm-46cm   # case mixed, seed 46
    python sample_data/make_painted_sample.py --out DIR --case boundary --steps 8 --seed 3

Each photograph is painted by :func:`rockrotate.painter.paint_tube` with a pattern whose
degree of segregation ``s`` (0 = random mixture, 1 = small beads fully at the bottom)
relaxes from the filled state towards the equilibrium of its trial and side, with a little
jitter from step to step. The equilibria of each case follow Sec. VI of the paper:

- ``mixed`` (the default, a 46 cm tube of 3/5 mm beads: f/f_c = 8.9 by Eq. 16): rock-and-
  rotate stays mixed, control segregates;
- ``segregated``: both trials segregate;
- ``boundary``: rock-and-rotate's right-leaning photographs segregate, the left-leaning
  ones do not (Fig. 4b).

Besides the images the folder gets ``experiment.toml`` and ``truth.csv`` (the painter's
exact I_s and fraction of A for every photograph, from its per-pixel truth).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from rockrotate.io.write import write_csv, write_image, write_text
from rockrotate.painter import paint_tube

#: Equilibrium degree of segregation per (trial, side) for each case [-].
CASES = {
    "mixed": {("rock_rotate", "left"): 0.12, ("rock_rotate", "right"): 0.15,
              ("control", "left"): 0.9, ("control", "right"): 0.85},
    "segregated": {("rock_rotate", "left"): 0.88, ("rock_rotate", "right"): 0.9,
                   ("control", "left"): 0.9, ("control", "right"): 0.86},
    "boundary": {("rock_rotate", "left"): 0.12, ("rock_rotate", "right"): 0.75,
                 ("control", "left"): 0.9, ("control", "right"): 0.88},
}
DEFAULT_COLOURS = ("#d03a2f", "#2f5fd0")  # A (small) red, B (large) blue
TOML = """# Synthetic experiment painted by sample_data/make_painted_sample.py (case {case!r},
# seed {seed}). Values as in the paper's Table I / Sec. IV.
small_mm = {small_mm:g}
large_mm = {large_mm:g}
length_cm = {length_cm:g}
height_cm = {height_cm:g}
concentration = 0.5
"""


def segregation_pattern(s: float, *, small_radius_px: float, large_radius_px: float,
                        width: float = 0.12):
    """p(u, v) for the painter: probability that a bead site is A (small) [-].

    The local volume (= wall area) fraction of A is ``phi = 0.5 + 0.5 s tanh((v - 0.5) /
    width)``: ``s`` in [0, 1] scales an interface at mid-height with A below (v runs down
    the height), and the mean over the height stays 1/2. A site is A with probability
    ``(phi / r_a^2) / (phi / r_a^2 + (1 - phi) / r_b^2)`` (painter docstring), so that the
    areas, not the bead counts, are 1:1.
    """
    wa, wb = 1.0 / small_radius_px**2, 1.0 / large_radius_px**2

    def p(u, v):
        phi = 0.5 + 0.5 * s * np.tanh((np.asarray(v, dtype=float) - 0.5) / width)
        phi = np.broadcast_to(phi, np.broadcast(np.asarray(u), phi).shape)
        return phi * wa / (phi * wa + (1.0 - phi) * wb)
    return p


def write_painted_experiment(folder: str | Path, *, case: str = "mixed", steps: int = 10,
                             seed: int = 0, colors: tuple[str, str] = DEFAULT_COLOURS,
                             length_px: int = 900, height_px: int = 120,
                             small_radius_px: float = 4.2, large_radius_px: float = 7.0,
                             metadata: dict | None = None, jpeg_quality: int = 88,
                             suffix: str = ".jpg", jitter: float = 0.03,
                             tau: float = 1.5) -> pd.DataFrame:
    """Paint one experiment folder; returns its truth table (also written as truth.csv).

    Parameters
    ----------
    folder : path
        Created (with rock_rotate/{left,right} and control/{left,right}).
    case : {"mixed", "segregated", "boundary"}
    steps : int
        Photographs per trial and side.
    seed : int
        Seed of every random choice.
    colors : (str, str)
        Colours of A (small) and B (large).
    length_px, height_px : int
        Tube interior in the photographs [px].
    small_radius_px, large_radius_px : float
        Bead radii [px]; the defaults give the 3/5 mm size ratio 0.6.
    metadata : dict, optional
        experiment.toml values (small_mm, large_mm, length_cm, height_cm).
    """
    folder = Path(folder)
    levels = CASES[case]
    meta = {"small_mm": 3, "large_mm": 5, "length_cm": 46, "height_cm": 1.8,
            **(metadata or {})}
    rng = np.random.default_rng(seed)
    rows = []
    for (trial, side), s_eq in levels.items():
        # Initially layered ("mixed" fill, Sec. IV): a little segregation to start from.
        s0 = 0.3 if trial == "rock_rotate" else levels[("rock_rotate", side)]
        for step in range(steps):
            s = s_eq + (s0 - s_eq) * math.exp(-step / tau) + jitter * rng.standard_normal()
            painted = paint_tube(
                seed=int(rng.integers(2**31)), length_px=length_px, height_px=height_px,
                small_radius_px=small_radius_px, large_radius_px=large_radius_px,
                colors=colors, pattern=segregation_pattern(
                    float(np.clip(s, 0, 1)), small_radius_px=small_radius_px,
                    large_radius_px=large_radius_px),
                margin_px=24, tilt_deg=0.0 if side == "left" else 1.0,
                illumination_falloff=0.05 if side == "left" else 0.12,
                noise_sigma=2 / 255, jpeg_quality=jpeg_quality if suffix == ".jpg" else None)
            name = f"{trial}/{side}/IMG_{step + 1:03d}{suffix}"
            write_image(folder / name, painted.image, jpeg_quality=jpeg_quality)
            truth = painted.truth((4, 20))
            rows.append({"trial": trial, "side": side, "step": step, "file": name,
                         "segregation_degree": float(s),
                         "intensity_of_segregation": truth.intensity_of_segregation,
                         "fraction_a": truth.fraction_a})
    truth = pd.DataFrame(rows)
    write_csv(folder / "truth.csv", truth)
    write_text(folder / "experiment.toml", TOML.format(case=case, seed=seed, **meta))
    return truth


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="experiment folder to write")
    parser.add_argument("--case", choices=sorted(CASES), default="mixed")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--seed", type=int, default=46)
    args = parser.parse_args(argv)
    truth = write_painted_experiment(args.out, case=args.case, steps=args.steps, seed=args.seed)
    print(f"{args.out}: {len(truth)} photographs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

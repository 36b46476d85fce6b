"""Can the continuum rung show a boundary case (Fig. 4: rock_rotate left != right)?

A rock-and-rotate leg followed by the inversion is a map F of the depth profile; a
left/right difference that survives the experiment needs F's fixed point to be approached
with alternating sign and slowly (multiplier near -1). This benchmark measures both ways:

1. the leg map alone (``twin.continuum.solve_legs``, start mixed): the signed segregation
   s (mean depth of the small beads - H/2) after odd and even legs, |s_odd - s_even| after
   60 legs (the rung's rocks per trial) and after 600, over the segregation number ``a`` of a
   leg, at layer Peclet numbers ``a / b`` (per unit of beta + alpha; the paper's geometry
   gives (H / R_1)(1 - d_bar): 4.8 for 3/5 mm, 10.8 for 2/5 mm);
2. rockrotate's verdicts on the rung's own I_s series for 3/5 mm over tube lengths, with
   Eq. 7's constants the paper's (beta 0.2, alpha 4) times a scale: where "boundary" occurs.

Usage::

    python benchmarks/continuum_boundary.py [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

PECLET = (4.8, 20.0, 100.0, 500.0)
LEG_NUMBERS = np.logspace(-2, 0.3, 24)
SCALES = {1: range(40, 1601, 40), 12: range(30, 251, 10), 32: range(30, 71, 2),
          48: range(16, 60, 2)}
CELLS = 64


def leg_map(peclet: float) -> dict:
    """|s_odd - s_even| after 60 and 600 legs, largest over ``LEG_NUMBERS``, and where."""
    from twin.continuum import solve_legs

    depth = (np.arange(CELLS) + 0.5) / CELLS
    initial = np.full((LEG_NUMBERS.size, CELLS), 0.5)
    profiles = solve_legs(initial, LEG_NUMBERS, LEG_NUMBERS / peclet, legs=600, beta=0.2,
                          alpha=4.0, invert=True)
    s = (profiles * depth).sum(-1) / profiles.sum(-1) - 0.5
    gap60 = np.abs(s[:, 59] - s[:, 58])
    gap600 = np.abs(s[:, 599] - s[:, 598])
    k = int(np.argmax(gap60))
    return dict(peclet=peclet, leg_number=float(LEG_NUMBERS[k]), gap_60=float(gap60[k]),
                gap_600=float(gap600[k]), s_max=float(np.abs(s[:, -1]).max()))


def verdicts(scale: float, lengths_cm) -> list[dict]:
    """rockrotate's verdict and the rock_rotate left/right plateaus (last 10 steps) per
    length for 3/5 mm with Eq. 7's constants times ``scale``."""
    from rockrotate.classify import classify_series
    from twin.continuum import ContinuumConfig, series_table, simulate
    from twin.sweep import CONTINUUM_ROCKS, sweep_specs

    config = ContinuumConfig(beta=0.2 * scale, alpha=4.0 * scale)
    lengths_cm = list(lengths_cm)
    cases = [spec.case() for spec in sweep_specs([(3.0, 5.0)], lengths_cm)]
    profiles, intensity = simulate(cases, rocks=CONTINUUM_ROCKS, config=config)
    rows = []
    for k, case in enumerate(cases):
        table = series_table(case, profiles[k], intensity[k], config=config)
        rr = table[table.trial == "rock_rotate"]
        plateau = {side: float(rr[rr.side == side].intensity_of_segregation.iloc[-10:].mean())
                   for side in ("left", "right")}
        rows.append(dict(length_cm=lengths_cm[k], verdict=classify_series(table).verdict,
                         **plateau))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    figures = dict(leg_map=[leg_map(pe) for pe in PECLET],
                   verdicts={scale: verdicts(scale, lengths) for scale, lengths in SCALES.items()})
    figures["seconds"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print("leg map, start mixed: largest |s_odd - s_even| over the leg number a")
    print(f"{'Pe/(b+a)':>9} {'at a':>7} {'after 60':>9} {'after 600':>10} {'max |s|':>8}")
    for row in figures["leg_map"]:
        print(f"{row['peclet']:9.1f} {row['leg_number']:7.3f} {row['gap_60']:9.4f} "
              f"{row['gap_600']:10.4f} {row['s_max']:8.3f}")
    print("\n3/5 mm verdicts (rock_rotate left/right plateaus) with beta, alpha x scale")
    for scale, rows in figures["verdicts"].items():
        marks = [f"{r['length_cm']}:{r['verdict'][:3]}" for r in rows]
        boundary = [f"{r['length_cm']} cm ({r['left']:.2f}/{r['right']:.2f})" for r in rows
                    if r["verdict"] == "boundary"]
        print(f"x{scale}: " + " ".join(marks))
        print(f"     boundary at: {', '.join(boundary) if boundary else 'none'}")
    print(f"\n{figures['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

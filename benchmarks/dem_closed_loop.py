"""Closed loop on the DEM rungs: finished periodic and tube runs measured against their truth.

    python benchmarks/dem_closed_loop.py DIR [DIR ...] --out OUT [--workers N]

Each DIR is a finished DEM run (``twin experiment --fidelity periodic|tube``) or a sweep
folder whose ``runs/*`` are. A periodic run is photographed again from its checkpoints by the
current renderer (``twin.periodic.rephotograph``: no re-simulation, the run's camera, the
same label images); a tube run is measured as it was photographed (the tube rung has no
rephotograph yet). Each is measured by ``rockrotate analyze`` (``analyze_experiment``, with
the photographed fill as the mixed level) and compared per photograph with its exact I_s
(``closed_loop.compare``); the truth verdict uses the fill's exact I_s as the mixed level.
Issue 5: every photograph within 0.02, the verdicts the truth series gives. Prints one row
per run and writes ``OUT/dem_closed_loop.csv`` (one row per photograph) and
``OUT/dem_closed_loop_runs.csv``. Runs already photographed under OUT are reused.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from closed_loop import TOLERANCE, compare  # noqa: E402


RUNG_TABLES = ("[periodic_rung]", "[tube_rung]")


def rung_of(run: Path) -> str | None:
    """``"periodic"`` or ``"tube"`` from a finished run's twin.toml; None for other folders."""
    toml = run / "twin.toml"
    text = toml.read_text(encoding="utf-8") if toml.is_file() else ""
    return next((table[1:-6] for table in RUNG_TABLES if table in text), None)


def runs_of(paths) -> list[Path]:
    """Finished DEM runs: each path itself, or its ``runs/*``."""
    found = []
    for path in map(Path, paths):
        candidates = [path] if (path / "checkpoints").is_dir() else sorted(path.glob("runs/*"))
        found += [run for run in candidates if rung_of(run) is not None]
    return found


def check_run(run: Path, out: Path, *, workers: int | None) -> tuple[dict, pd.DataFrame]:
    """Photograph one run again (periodic), analyse it and compare; (summary, per-photograph
    table)."""
    import cv2
    from rockrotate.config import AnalysisConfig, VerdictRules
    from rockrotate.grid import cell_counts
    from rockrotate.mixing import intensity_of_segregation
    from rockrotate.pipeline import analyze_experiment
    from twin.periodic import rephotograph

    rung = rung_of(run)
    name = f"{run.parent.parent.name}_{run.name}"
    folder = run if rung == "tube" else out / name
    start = time.perf_counter()
    if rung == "periodic" and not (folder / "truth.csv").is_file():
        rephotograph(run, folder)
    photographed = time.perf_counter() - start
    start = time.perf_counter()
    options = {"progress": False} if workers is None else {"progress": False, "workers": workers}
    result = analyze_experiment(folder, AnalysisConfig(**options), out=out / f"{name}-analysis")
    analysed = time.perf_counter() - start
    fill = cv2.imread(str(folder / "truth" / "labels" / "fill" / "fill.png"),
                      cv2.IMREAD_UNCHANGED)
    level = float(intensity_of_segregation(*cell_counts(fill, (4, 20))))
    summary, table = compare(folder, result, truth_rules=VerdictRules(mixed_level=level))
    experiment = result.experiment
    summary = {"run": folder.name, "rung": rung,
               "pair_mm": f"{experiment.small * 1e3:g}/{experiment.large * 1e3:g}",
               "length_cm": round(experiment.length * 1e2, 6), **summary, "fill_true": level,
               "fill_measured": (result.fill or {}).get("mixed_level"),
               "photograph_s": photographed, "analyze_s": analysed}
    return summary, table.assign(run=folder.name)


def main(argv=None) -> int:
    from rockrotate.io.write import write_csv

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dirs", nargs="+", help="periodic or tube runs, or sweep folders")
    parser.add_argument("--out", required=True, help="folder for the new photographs")
    parser.add_argument("--workers", type=int, default=None,
                        help="analysis worker processes (default: all cores)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    runs = runs_of(args.dirs)
    if not runs:
        print(f"no finished periodic or tube run under {' '.join(args.dirs)}", file=sys.stderr)
        return 2
    load = os.getloadavg()[0]
    rows, tables = [], []
    print(f"  {'run':34s} {'rung':>8s} {'pair':>5s} {'L cm':>5s} {'photos':>6s} "
          f"{'max|dI_s|':>9s} {'mean|dI_s|':>10s} {'fill dI_s':>9s} {'verdict':>12s} "
          f"{'truth':>12s}")
    for run in runs:
        summary, table = check_run(run, out, workers=args.workers)
        rows.append(summary)
        tables.append(table)
        fill_d = (summary["fill_measured"] - summary["fill_true"]
                  if summary["fill_measured"] is not None else float("nan"))
        print(f"  {summary['run']:34s} {summary['rung']:>8s} {summary['pair_mm']:>5s} "
              f"{summary['length_cm']:5g} {summary['measured']:3d}/{summary['photographs']:<2d} "
              f"{summary['max_abs_dIs']:9.4f} {summary['mean_abs_dIs']:10.4f} {fill_d:9.4f} "
              f"{summary['verdict']:>12s} {summary['truth_verdict']:>12s}", flush=True)
    write_csv(out / "dem_closed_loop.csv", pd.concat(tables, ignore_index=True))
    write_csv(out / "dem_closed_loop_runs.csv", pd.DataFrame(rows))
    within = sum(r["max_abs_dIs"] <= TOLERANCE for r in rows)
    agree = sum(r["verdict"] == r["truth_verdict"] for r in rows)
    worst = max(r["max_abs_dIs"] for r in rows)
    print(f"  {len(rows)} runs (load {load:.2f} before, {os.getloadavg()[0]:.2f} after): "
          f"{within} with every photograph within {TOLERANCE} (worst {worst:.4f}), "
          f"{agree} verdicts as the truth's")
    ok = within == len(rows) and agree == len(rows) and all(
        r["measured"] == r["photographs"] for r in rows)
    return 0 if ok else 3


if __name__ == "__main__":
    sys.exit(main())

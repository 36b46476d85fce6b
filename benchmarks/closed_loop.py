"""Closed loop: `rockrotate analyze` on twin experiment folders against their exact truth.

    python benchmarks/closed_loop.py --out out/closed-loop          # table + closed_loop.png
    python benchmarks/closed_loop.py --out out/closed-loop --json
    python benchmarks/closed_loop.py --out out/closed-loop --cases mixed segregated

For each case, writes a continuum-rung experiment folder with photographs
(``twin.experiments.write_continuum_experiment``, the code behind ``twin experiment
--photographs``), runs rockrotate's own pipeline on it (``analyze_experiment``, as `rockrotate
analyze` does) and compares, per photograph, the measured I_s with the exact I_s of its label
image (truth.csv), and the verdict with rockrotate's verdict on the truth series. Issue 5:
every photograph within 0.02, the verdicts the truth series gives.

Cases (3 mm / 5 mm beads, 18 mm flow height, seed 1):

- ``mixed``: 46 cm, 40 rocks, the paper's beta and alpha, 3 px/mm, JPEG 90, noise 2 (the
  settings of sample_data/twin-3-5mm-46cm);
- ``mixed-5px-tilted``: the same run photographed at 5 px/mm, JPEG 85, noise 4, 15 % fall-off,
  the tube rocked in the image;
- ``segregated``: 246 cm, 16 rocks, alpha = 40 (ten times the paper's fit, so that both trials
  segregate), 3 px/mm, JPEG 90, noise 2.

Writes ``OUT/<case>/`` (the folders), ``OUT/<case>-analysis/``, ``OUT/closed_loop.csv`` (one
row per photograph) and ``OUT/closed_loop.png`` (measured against true I_s, and the error).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import pandas as pd

KEYS = ["trial", "side", "step"]
TOLERANCE = 0.02  # issue 5: |dI_s| per photograph


def cases() -> dict:
    """name -> (ExperimentSpec, ContinuumConfig, Camera)."""
    from twin.continuum import ContinuumConfig
    from twin.experiments import ExperimentSpec
    from twin.render import Camera

    sample_camera = Camera(px_per_mm=3.0, jpeg_quality=90, noise_sigma=2.0, seed=1)
    short = ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, rocks=40, seed=1)
    return {
        "mixed": (short, ContinuumConfig(), sample_camera),
        "mixed-5px-tilted": (short, ContinuumConfig(),
                             Camera(px_per_mm=5.0, jpeg_quality=85, noise_sigma=4.0,
                                    falloff=0.15, tilt_in_image=True, seed=1)),
        "segregated": (ExperimentSpec(small_mm=3, large_mm=5, length_cm=246, rocks=16, seed=1),
                       ContinuumConfig(alpha=40.0), sample_camera),
    }


def run_case(name: str, out: Path, *, workers: int | None = None) -> dict:
    """Write, analyse and compare one case; returns its summary and per-photograph table."""
    from rockrotate.config import AnalysisConfig
    from rockrotate.pipeline import analyze_experiment
    from twin.experiments import write_continuum_experiment

    spec, config, camera = cases()[name]
    folder = out / name
    start = time.perf_counter()
    write_continuum_experiment(spec, folder, config=config, photographs=True, camera=camera)
    made = time.perf_counter() - start
    start = time.perf_counter()
    options = {"progress": False} if workers is None else {"progress": False, "workers": workers}
    result = analyze_experiment(folder, AnalysisConfig(**options), out=out / f"{name}-analysis")
    analysed = time.perf_counter() - start
    summary, table = compare(folder, result)
    table = table.assign(case=name)
    summary = {"case": name, **summary,
               "px_per_mm": camera.px_per_mm, "jpeg_quality": camera.jpeg_quality,
               "length_cm": spec.length_cm, "rocks": spec.rocks,
               "write_s": made, "analyze_s": analysed}
    return {"summary": summary, "table": table}


def compare(folder: Path, result, *, truth_rules=None) -> tuple[dict, pd.DataFrame]:
    """Per photograph, measured against true I_s (``folder/truth.csv``); the summary: counts,
    max / mean |dI_s|, mean dI_s, the measured verdict and the truth series' verdict (under
    ``truth_rules``, default rockrotate's)."""
    from rockrotate.classify import classify_series

    truth = pd.read_csv(folder / "truth.csv")
    table = result.measurements.merge(truth[KEYS + ["intensity_of_segregation"]], on=KEYS,
                                      suffixes=("", "_truth"), validate="one_to_one")
    table["dIs"] = table["intensity_of_segregation"] - table["intensity_of_segregation_truth"]
    summary = {"photographs": int(len(table)),
               "measured": int((table["error"].isna()
                                & table["intensity_of_segregation"].notna()).sum()),
               "max_abs_dIs": float(table["dIs"].abs().max()),
               "mean_abs_dIs": float(table["dIs"].abs().mean()),
               "mean_dIs": float(table["dIs"].mean()),
               "verdict": result.verdict.verdict,
               "truth_verdict": classify_series(truth, rules=truth_rules).verdict}
    return summary, table


def figure(tables: pd.DataFrame):
    """Measured against true I_s per case, and the error per photograph."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    for name, group in tables.groupby("case", sort=False):
        left.plot(group["intensity_of_segregation_truth"], group["intensity_of_segregation"],
                  ".", label=name)
        right.plot(group["intensity_of_segregation_truth"], group["dIs"], ".", label=name)
    top = max(tables["intensity_of_segregation_truth"].max(),
              tables["intensity_of_segregation"].max()) * 1.05
    left.plot([0, top], [0, top], "k-", lw=0.8)
    left.set(xlabel="true I_s (label image)", ylabel="measured I_s (rockrotate analyze)",
             xlim=(0, top), ylim=(0, top), title="Closed loop: twin -> rockrotate")
    for bound in (-TOLERANCE, TOLERANCE):
        right.axhline(bound, color="k", ls="--", lw=0.8)
    right.axhline(0, color="k", lw=0.5)
    right.set(xlabel="true I_s (label image)", ylabel="measured - true I_s",
              title=f"Per-photograph error (issue 5: within {TOLERANCE})")
    left.legend(fontsize=8)
    return fig


def main(argv=None) -> int:
    from rockrotate.io.write import write_csv, write_figure

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="folder for the experiments and results")
    parser.add_argument("--cases", nargs="+", choices=sorted(cases()), default=list(cases()))
    parser.add_argument("--workers", type=int, default=None,
                        help="analysis worker processes (default: all cores)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    out = Path(args.out)
    load = os.getloadavg()[0]
    runs = [run_case(name, out, workers=args.workers) for name in args.cases]
    summaries = [run["summary"] for run in runs]
    tables = pd.concat([run["table"] for run in runs], ignore_index=True)
    write_csv(out / "closed_loop.csv", tables)
    write_figure(out / "closed_loop.png", figure(tables), dpi=120)
    if args.json:
        json.dump({"load_before": load, "load_after": os.getloadavg()[0], "cases": summaries},
                  sys.stdout, indent=2)
        print()
        return 0
    print(f"Closed loop (load {load:.2f} before, {os.getloadavg()[0]:.2f} after); "
          f"figure: {out / 'closed_loop.png'}")
    print(f"  {'case':18s} {'L cm':>5s} {'rocks':>5s} {'px/mm':>5s} {'JPEG':>4s} {'photos':>6s} "
          f"{'max|dI_s|':>9s} {'mean|dI_s|':>10s} {'verdict':>12s} {'truth':>12s} "
          f"{'write s':>7s} {'analyze s':>9s}")
    for s in summaries:
        print(f"  {s['case']:18s} {s['length_cm']:5g} {s['rocks']:5d} {s['px_per_mm']:5g} "
              f"{s['jpeg_quality']:4d} {s['measured']:3d}/{s['photographs']:<2d} "
              f"{s['max_abs_dIs']:9.4f} {s['mean_abs_dIs']:10.4f} {s['verdict']:>12s} "
              f"{s['truth_verdict']:>12s} {s['write_s']:7.1f} {s['analyze_s']:9.1f}")
    print(f"  target (issue 5): every |dI_s| <= {TOLERANCE}; verdict = truth verdict")
    ok = all(s["max_abs_dIs"] <= TOLERANCE and s["verdict"] == s["truth_verdict"]
             and s["measured"] == s["photographs"] for s in summaries)
    return 0 if ok else 3


if __name__ == "__main__":
    sys.exit(main())

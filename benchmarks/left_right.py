"""Left against right: the paper's boundary signature (Fig. 4b), run by run and pooled.

    python benchmarks/left_right.py RUN [RUN ...] [--confidence 0.99] [--out TABLE.csv]

Near the mixing/segregation boundary (t_s ~ t_f) the paper's rock_rotate trial segregates
somewhat on each right-leaning rock (the first of which starts from the mixed fill) and the
left-leaning rock only undoes it, so rock_rotate's right-leaning I_s lies above its
left-leaning one while the control's two sides agree. rockrotate's verdict calls a run
"boundary" when rock_rotate's left - right is significant and at least ``boundary_margin`` (25 %)
of the control level: a smaller split is invisible run by run.

Per finished twin run (RUN is a run folder with truth.csv and verdict.json, or a sweep folder
whose ``runs/*`` are) and per series source, the label images' I_s ("photographs") and the bed's
bulk depth profile ("bed", ``twin_phase_diagram.profile_intensity``), the script takes
rockrotate's plateaus (``classify_series``, with the run's mixed level for the photographs) and
reports left - right of rock_rotate and of the control in units of the control level (the
verdict's reference). It then pools each column over the runs: mean, Student-t interval at
``--confidence`` over the runs' spread, and the runs of each sign with a two-sided sign test. A
split below the margin shows in the pool as rock_rotate's interval excluding 0 while the
control's does not.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

KEY = ["trial", "side", "step"]
SOURCES = ("photographs", "bed")


def runs_of(paths) -> list[Path]:
    """Finished runs: each path itself, or its ``runs/*`` (those with truth.csv, verdict.json
    and twin.toml)."""
    found = []
    for path in map(Path, paths):
        candidates = [path] if (path / "truth.csv").is_file() else sorted(path.glob("runs/*"))
        found += [run for run in candidates if all(
            (run / name).is_file() for name in ("truth.csv", "verdict.json", "twin.toml"))]
    return found


def side_splits(run: Path) -> dict:
    """One run's left - right of rock_rotate and control per source, in units of the control
    level [-], with its pair, length and fidelity."""
    from rockrotate.classify import classify_series
    from rockrotate.config import VerdictRules
    from twin_phase_diagram import profile_intensity

    truth = pd.read_csv(run / "truth.csv")
    record = json.loads((run / "verdict.json").read_text())
    experiment = tomllib.loads((run / "twin.toml").read_text(encoding="utf-8"))["experiment"]
    row = {"run": run.name, "pair": f"{experiment['small_mm']:g}/{experiment['large_mm']:g}",
           "length_cm": f"{experiment['length_cm']:g}", "seed": experiment["seed"],
           "rocks": experiment["rocks"], "fidelity": experiment["fidelity"],
           "verdict": record["verdict"]}
    series = {"photographs": truth["intensity_of_segregation"].to_numpy(),
              "bed": profile_intensity(truth)}
    for source in SOURCES:
        level = record.get("mixed_level") if source == "photographs" else None
        table = truth[KEY].assign(intensity_of_segregation=series[source])
        verdict = classify_series(table, rules=VerdictRules(mixed_level=level))
        means = {trial: {side: p.mean for side, p in sides.items()}
                 for trial, sides in verdict.plateaus.items()}
        reference = verdict.reference
        for trial in ("rock_rotate", "control"):
            sides = means.get(trial, {})
            split = (sides["left"] - sides["right"]) / reference if (
                reference and len(sides) == 2) else float("nan")
            row[f"{source}_{trial}_left_minus_right"] = split
    return row


def sign_test(negative: int, positive: int) -> float:
    """Two-sided exact sign test: P(a split at least this lopsided | each sign 1/2) [-]."""
    n = negative + positive
    if n == 0:
        return float("nan")
    tail = sum(math.comb(n, k) for k in range(min(negative, positive) + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def pooled(values, confidence: float) -> dict:
    """Mean, Student-t interval over the runs' spread, and a two-sided sign test of values."""
    from rockrotate.series import t_quantile

    x = np.asarray([v for v in values if np.isfinite(v)], float)
    n = x.size
    out = {"runs": n, "mean": float(x.mean()) if n else float("nan"),
           "negative": int((x < 0).sum()), "positive": int((x > 0).sum())}
    if n >= 2:
        half = t_quantile(0.5 + 0.5 * confidence, n - 1) * x.std(ddof=1) / math.sqrt(n)
        out.update(low=out["mean"] - half, high=out["mean"] + half)
    else:
        out.update(low=float("nan"), high=float("nan"))
    out["sign_test_p"] = sign_test(out["negative"], out["positive"])
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", help="finished twin runs or sweep folders")
    parser.add_argument("--confidence", type=float, default=0.99)
    parser.add_argument("--out", help="write the per-run table here (CSV)")
    args = parser.parse_args(argv)
    runs = runs_of(args.runs)
    if not runs:
        print(f"no finished run under {' '.join(args.runs)}", file=sys.stderr)
        return 2
    table = pd.DataFrame([side_splits(run) for run in runs])
    columns = [c for c in table.columns if c.endswith("left_minus_right")]
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.rename(columns=lambda c: c.replace("_left_minus_right", " L-R"))
              .to_string(index=False, float_format=lambda v: f"{v:+.3f}"))
    print(f"\npooled over the runs ({100 * args.confidence:g} % t interval; sign test "
          "two-sided):")
    for column in columns:
        p = pooled(table[column], args.confidence)
        print(f"  {column.replace('_left_minus_right', ''):24s} L-R mean {p['mean']:+.3f} "
              f"[{p['low']:+.3f}, {p['high']:+.3f}]  {p['negative']} negative / "
              f"{p['positive']} positive of {p['runs']}, sign test p = {p['sign_test_p']:.3g}")
    if args.out:
        from rockrotate.io.write import write_csv

        write_csv(Path(args.out), table)
    return 0


if __name__ == "__main__":
    sys.exit(main())

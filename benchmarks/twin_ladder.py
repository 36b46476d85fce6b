"""The twin's fidelity ladder: wall time against I_s-series error, and what softening E costs.

Runs one case (default 3/5 mm beads, 46 cm tube, 12 rocks per trial) at every rung with
``twin experiment`` in a subprocess (one engine thread, ``NUMBA_NUM_THREADS=1``), timed, into
``RUNS/<label>/`` with ``RUNS/<label>/wall.json`` (wall and CPU seconds, load average before and
after). A run already finished there (``verdict.json`` and ``wall.json``) is reused, so the long
runs can be made one at a time in the background and the tables printed afterwards.

Series error of a run against a reference run: the photographs of both are joined on (trial,
side, step) (a run with fewer rocks is compared on its own photographs) and ``rms`` / ``max``
are the RMS and largest |dI_s| over them; ``plateau`` is the largest |d| of the mean of the
last ``--plateau`` common steps of each of the four (trial, side) series. The same numbers between two seeds of one run give the run-to-run noise they are to be
read against.

Table 1 (ladder): continuum, periodic (``--periodic-mpa``) and tube (``--tube-mpa``) against the
tube run. Table 2 (softening): the periodic rung at each ``--softening`` E against the first
(the stiffest, Table II's 30 MPa by default), and the second seed for scale.

It also draws the series of Table 1's and Table 2's runs into ``RUNS/ladder_series.png`` and
``RUNS/softening_series.png``.

Usage::

    python benchmarks/twin_ladder.py [--runs /tmp/twin-ladder] [--quick] [--json]

Timings on a shared or busy machine are noise (the load averages are printed beside them).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

KEY = ["trial", "side", "step"]


def run_label(fidelity: str, youngs_mpa: float | None, seed: int) -> str:
    """Folder name of one run, e.g. ``periodic_E3_s1`` (``continuum_s1``)."""
    return fidelity + ("" if youngs_mpa is None else f"_E{youngs_mpa:g}") + f"_s{seed}"


def timed_run(out: Path, argv: list[str]) -> dict:
    """Run ``argv`` (a ``twin experiment`` command) unless ``out`` holds a finished timed run;
    returns the timing record of ``out/wall.json``."""
    record_path = out / "wall.json"
    if record_path.exists() and (out / "verdict.json").exists():
        return json.loads(record_path.read_text())
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    load_start = os.getloadavg()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(argv, check=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    record = {"wall_s": wall,
              "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
              "load_start": list(load_start), "load_end": list(os.getloadavg()),
              "command": argv}
    from rockrotate.io.write import write_json

    write_json(record_path, record)
    return record


def experiment_argv(case: dict, *, fidelity: str, youngs_mpa: float | None, seed: int,
                    out: Path, slice_cm: float) -> list[str]:
    argv = [sys.executable, "-m", "twin", "experiment", "--small-mm", f"{case['small_mm']:g}",
            "--large-mm", f"{case['large_mm']:g}", "--length-cm", f"{case['length_cm']:g}",
            "--rocks", str(case["rocks"]), "--fidelity", fidelity, "--seed", str(seed),
            "--no-progress", "--out", str(out)]
    if fidelity != "continuum":
        argv += ["--youngs-mpa", f"{youngs_mpa:g}", "--threads", "1"]
    if fidelity == "periodic":
        argv += ["--slice-cm", f"{slice_cm:g}"]
    return argv


def truth_series(folder: Path) -> pd.DataFrame:
    """(trial, side, step, I_s) of a run's truth.csv (the model's own series at the continuum
    rung, the label images' elsewhere)."""
    table = pd.read_csv(folder / "truth.csv")
    column = ("model_intensity_of_segregation" if "model_intensity_of_segregation" in table
              else "intensity_of_segregation")
    return table[KEY + [column]].rename(columns={column: "I_s"})


def series_error(run: pd.DataFrame, reference: pd.DataFrame, *, plateau: int) -> dict:
    """RMS, max and plateau |dI_s| of ``run`` against ``reference`` (module notes) [-]."""
    joined = run.merge(reference, on=KEY, suffixes=("", "_ref"), validate="one_to_one")
    if len(joined) != min(len(run), len(reference)):
        raise ValueError(f"series do not match: {len(joined)} common photographs of "
                         f"{len(run)} and {len(reference)}")
    d = (joined["I_s"] - joined["I_s_ref"]).to_numpy()
    plateaus = []
    for _, group in joined.sort_values(KEY).groupby(["trial", "side"]):
        tail = group.tail(plateau)
        plateaus.append(abs(tail["I_s"].mean() - tail["I_s_ref"].mean()))
    return {"photos": int(len(joined)), "rms": float(np.sqrt(np.mean(d ** 2))),
            "max": float(np.max(np.abs(d))), "plateau": float(max(plateaus))}


def plateau_levels(series: pd.DataFrame, *, plateau: int) -> dict:
    """Mean I_s of the last ``plateau`` steps of each trial, left and right together [-]."""
    out = {}
    for trial, group in series.sort_values(KEY).groupby("trial"):
        tails = [g.tail(plateau)["I_s"].mean() for _, g in group.groupby("side")]
        out[f"Is_{trial}"] = float(np.mean(tails))
    return out


def measure(args) -> dict:
    runs = Path(args.runs)
    case = dict(small_mm=args.small_mm, large_mm=args.large_mm, length_cm=args.length_cm,
                rocks=args.rocks)
    plan = [("continuum", None, 1), ("periodic", args.periodic_mpa, 1),
            ("tube", args.tube_mpa, 1)]
    soft = args.softening_rocks or args.rocks
    plan = [(f, e, seed, args.rocks) for f, e, seed in plan]
    plan += [("periodic", e, 1, soft) for e in args.softening]
    plan += [("periodic", args.periodic_mpa, 2, soft)]
    records = {}
    for fidelity, e, seed, rocks in plan:
        if run_label(fidelity, e, seed) in records:
            continue
        label = run_label(fidelity, e, seed)
        done = (runs / label / "wall.json").exists() and (runs / label / "verdict.json").exists()
        if args.only_finished and not done:
            print(f"{label}: not run yet, left out", file=sys.stderr)
            continue
        print(f"[{time.strftime('%H:%M:%S')}] {label} ...", file=sys.stderr, flush=True)
        timing = timed_run(runs / label, experiment_argv({**case, "rocks": rocks},
                                                         fidelity=fidelity, youngs_mpa=e,
                                                         seed=seed, out=runs / label,
                                                         slice_cm=args.slice_cm))
        verdict = json.loads((runs / label / "verdict.json").read_text())["verdict"]
        records[label] = dict(label=label, fidelity=fidelity, youngs_mpa=e, seed=seed,
                              verdict=verdict, series=truth_series(runs / label), **timing)

    def row(label, reference):
        if label not in records or reference not in records:
            return None
        r = records[label]
        err = series_error(r["series"], records[reference]["series"], plateau=args.plateau)
        return {"run": label, "E_MPa": r["youngs_mpa"], "rocks": len(r["series"]) // 2,
                "wall_s": r["wall_s"],
                "cpu_s": r["cpu_s"], "load": r["load_start"][0], "verdict": r["verdict"],
                "vs": reference, **{f"dIs_{k}": v for k, v in err.items()},
                **plateau_levels(r["series"], plateau=args.plateau)}

    tube = run_label("tube", args.tube_mpa, 1)
    periodic = run_label("periodic", args.periodic_mpa, 1)
    noise = run_label("periodic", args.periodic_mpa, 2)
    ladder = [row(run_label("continuum", None, 1), tube), row(periodic, tube), row(tube, tube),
              row(noise, periodic)]
    stiff = run_label("periodic", args.softening[0], 1)
    softening = [row(run_label("periodic", e, 1), stiff) for e in args.softening]
    softening.append(row(noise, periodic))
    plot_series(runs / "ladder_series.png", records,
                [run_label("continuum", None, 1), periodic, tube])
    plot_series(runs / "softening_series.png", records,
                [run_label("periodic", e, 1) for e in args.softening] + [noise])
    return {"case": case, "ladder": [r for r in ladder if r],
            "softening": [r for r in softening if r]}


def plot_series(path: Path, records: dict, labels: list[str]) -> None:
    """I_s against step of the given runs, one panel per (trial, side), into ``path`` (PNG)."""
    from matplotlib.figure import Figure
    from rockrotate.io.write import write_figure

    figure = Figure(figsize=(11.0, 3.2), dpi=110, layout="constrained")
    axes = figure.subplots(1, 4, sharey=True)
    panels = [("rock_rotate", "right"), ("rock_rotate", "left"), ("control", "right"),
              ("control", "left")]
    for axis, (trial, side) in zip(axes, panels):
        for label in labels:
            if label not in records:
                continue
            series = records[label]["series"]
            rows = series[(series.trial == trial) & (series.side == side)].sort_values("step")
            axis.plot(rows["step"], rows["I_s"], "o-", ms=3,
                      label=f"{label} ({records[label]['verdict']})")
        axis.set_title(f"{trial} {side}", fontsize=9)
        axis.set_xlabel("step")
    axes[0].set_ylabel("$I_s$")
    axes[0].legend(fontsize=7)
    write_figure(path, figure)


def print_table(title: str, rows: list[dict]) -> None:
    if not rows:
        print(f"\n{title}: no finished runs")
        return
    frame = pd.DataFrame(rows)
    print(f"\n{title}")
    print(frame.to_string(index=False, float_format=lambda v: f"{v:.4g}"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", default="/tmp/twin-ladder", help="folder of the runs")
    parser.add_argument("--small-mm", type=float, default=3.0)
    parser.add_argument("--large-mm", type=float, default=5.0)
    parser.add_argument("--length-cm", type=float, default=46.0)
    parser.add_argument("--rocks", type=int, default=12)
    parser.add_argument("--tube-mpa", type=float, default=3.0,
                        help="E of the tube reference [MPa] (3: 30 takes ~3x as long)")
    parser.add_argument("--periodic-mpa", type=float, default=3.0,
                        help="E of the periodic rung in the ladder [MPa]")
    parser.add_argument("--softening", type=float, nargs="+", default=[30.0, 3.0, 0.3],
                        help="E values of the softening table, reference first [MPa]")
    parser.add_argument("--softening-rocks", type=int, default=None,
                        help="rocks per trial of the softening runs and the second seed (as "
                        "--rocks); a run with fewer rocks is compared on its photographs")
    parser.add_argument("--slice-cm", type=float, default=6.0, help="periodic slice [cm]")
    parser.add_argument("--plateau", type=int, default=4, help="steps of a plateau mean")
    parser.add_argument("--quick", action="store_true",
                        help="a 10 cm tube, 2 rocks, E 3 and 0.3 MPa, 4 cm slice: checks "
                        "that the script works (minutes), measures nothing")
    parser.add_argument("--only-finished", action="store_true",
                        help="run nothing: tabulate the runs already finished in --runs")
    parser.add_argument("--json", action="store_true", help="also print the tables as JSON")
    args = parser.parse_args(argv)
    if args.quick:
        args.length_cm, args.rocks, args.softening = 10.0, 2, [3.0, 0.3]
        args.tube_mpa = args.periodic_mpa = 0.3
        args.slice_cm, args.plateau = 4.0, 1
        if args.runs == parser.get_default("runs"):
            args.runs = "/tmp/twin-ladder-quick"
    result = measure(args)
    case = result["case"]
    print(f"case {case['small_mm']:g}/{case['large_mm']:g} mm, L = {case['length_cm']:g} cm, "
          f"{case['rocks']} rocks per trial; runs in {args.runs}")
    print_table("Table 1: rungs against the tube rung (last row: periodic seed 2 against "
                "seed 1, the run-to-run noise)", result["ladder"])
    print_table(f"Table 2: softening E at the periodic rung against {args.softening[0]:g} MPa "
                "(last row: seed 2 against seed 1, the noise)", result["softening"])
    if args.json:
        print(json.dumps(result, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

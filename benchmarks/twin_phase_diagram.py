"""Fig. 5a from the twin: the phase diagram over Table I, K fitted at d_bar = 0.6 only.

Continuum rung, dense: every Table I size pair at ``--lengths`` log-spaced tube lengths from
``--min-cm`` to ``--max-cm`` (one :func:`twin.sweep.run_sweep`, timed), and the plain Table I
sweep (5 pairs x 5 lengths) timed on its own, best of ``--repeats`` into fresh folders: the
issue's "Table I in under a second".

Periodic rung, coarse: the finished runs of a periodic sweep folder (``--periodic-dir``, made
by ``twin sweep --fidelity periodic --out DIR``; minutes per run, so they are run beforehand,
one at a time) over Table I pairs and the lengths found there; ``--run-periodic`` runs the
missing ones of ``--periodic-lengths`` first.

Each periodic run is classified twice: on its photographs (the label images' I_s series in
truth.csv, the run's own verdict) and on its bed's depth profile (:func:`profile_intensity`
over truth.csv's ``bulk_c_r*``, every bead of the slice), both by rockrotate's verdict rules;
``--periodic-seed-dir`` compares a second seed's runs with the first's, run by run.

For each rung: K fitted (:func:`rockrotate.fit.fit_k`) on the d_bar = 0.6 runs only, as the
paper did; then Eq. 16 with that K classifies every run and the misclassified count is given
per size ratio (boundary and inconclusive runs are not counted either way). Also: whether each
size ratio's verdict only ever moves from mixed to segregated as the tube lengthens (sorted by
length, ignoring boundary/inconclusive runs), the verdicts at 46 and 246 cm (paper Fig. 2: all
mix; Fig. 3: all segregate), and for d_bar = 0.6 the I_s series of a mixed, the most
left/right-discordant (Fig. 4's boundary) and a segregated run. Last, the continuum with the
paper's beta, alpha times ``--scales``: how large Eq. 7's constants must be for Figs. 2 and 3.

Writes ``OUT/phase_diagram.png`` (a panel per rung and verdict), ``OUT/fig4_d0.6_<rung>.png``,
``OUT/results.json`` (with the per-run tables),
``OUT/continuum/summary.csv`` and prints the tables.

Usage::

    python benchmarks/twin_phase_diagram.py [--out /tmp/twin-phase-diagram]
        [--periodic-dir /tmp/s4/periodic_sweep] [--periodic-seed-dir DIR] [--quick]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

D_BAR_FIT = 0.6
ORDER = {"mixed": 0, "boundary": 0.5, "segregated": 1}


def time_table_one(repeats: int) -> dict:
    """Wall and CPU time [s] of the continuum Table I sweep (25 runs, files written), best
    of ``repeats`` (the first call, which loads the compiled kernels, is not counted)."""
    from twin.sweep import run_sweep, sweep_specs

    walls, cpus = [], []
    for k in range(repeats + 1):
        with tempfile.TemporaryDirectory() as folder:
            wall, cpu = time.perf_counter(), time.process_time()
            run_sweep(sweep_specs(), folder)
            if k:
                walls.append(time.perf_counter() - wall)
                cpus.append(time.process_time() - cpu)
    import os

    return {"wall_s": min(walls), "cpu_s": min(cpus), "load": list(os.getloadavg())}


def continuum_summary(out: Path, lengths_cm) -> tuple[pd.DataFrame, float]:
    from twin.sweep import TABLE_ONE_PAIRS, run_sweep, sweep_specs

    start = time.perf_counter()
    summary = run_sweep(sweep_specs(TABLE_ONE_PAIRS, lengths_cm), out)
    return summary, time.perf_counter() - start


def periodic_summary(folder: Path, *, run_lengths=None, rocks: int = 8) -> pd.DataFrame:
    """Summary rows of every finished periodic run under ``folder/runs`` (any pair, length
    or number of rocks; written to ``folder/summary_all.csv``); with ``run_lengths`` the
    missing Table I runs at those lengths are run first (minutes each)."""
    from rockrotate.io.write import write_csv
    from rockrotate.pipeline import SUMMARY_COLUMNS
    from twin.sweep import TABLE_ONE_PAIRS, run_sweep, summary_row, sweep_specs

    if run_lengths:
        run_sweep(sweep_specs(TABLE_ONE_PAIRS, run_lengths, fidelity="periodic", rocks=rocks),
                  folder)
    rows = []
    for verdict in sorted(folder.glob("runs/*/verdict.json")):
        record = json.loads(verdict.read_text())
        images = len(pd.read_csv(verdict.parent / "truth.csv"))
        rows.append(summary_row(record, verdict.parent, images=images, fidelity="periodic"))
    if not rows:
        return pd.DataFrame()
    summary = pd.DataFrame(rows).reindex(columns=list(SUMMARY_COLUMNS) + ["fidelity",
                                                                          "source"])
    write_csv(folder / "summary_all.csv", summary)
    return summary


def run_table(summary: pd.DataFrame, verdicts=None) -> pd.DataFrame:
    """One row per run of a DEM sweep: pair, length, rocks per trial, verdict, the four
    plateaus, and rockrotate's two statistics in units of the control level with their
    intervals: (control - rock_rotate) (mixed at >= 20 %, segregated within +-20 %) and
    rock_rotate (left - right) (boundary at >= 25 %), from each run's verdict.json (or from
    ``verdicts``, one verdict dictionary per row)."""
    rows = []
    for k, row in enumerate(summary.itertuples()):
        record = (json.loads((Path(row.folder) / "verdict.json").read_text())
                  if verdicts is None else verdicts[k])
        decisions = {d["name"]: d for d in record.get("decisions", [])}
        out = {"pair": f"{row.small_mm:g}/{row.large_mm:g}", "size_ratio": row.size_ratio,
               "length_cm": row.length_cm, "rocks": int(row.images) // 2,
               "verdict": row.verdict}
        for trial in ("rock_rotate", "control"):
            for side in ("left", "right"):
                out[f"{'rr' if trial == 'rock_rotate' else 'ctl'}_{side}"] = getattr(
                    row, f"plateau_{trial}_{side}")
        for name, key in (("mixed", "ctl_minus_rr"), ("boundary", "left_minus_right")):
            d = decisions.get(name)
            out[key] = None if d is None else d["statistic"]
            out[f"{key}_lo"], out[f"{key}_hi"] = ((None, None) if d is None
                                                  else d["statistic_interval"])
        rows.append(out)
    if not rows:
        return pd.DataFrame()
    return pd.DataFrame(rows).sort_values(["size_ratio", "length_cm"]).reset_index(drop=True)


def profile_intensity(truth: pd.DataFrame) -> np.ndarray:
    """Per photograph, the intensity of segregation of the bed's depth profile [-]: the
    bead-volume small fraction c_i of the photograph's row bands (truth.csv ``bulk_c_r*``,
    every bead of the slice, not only those against the wall), sqrt(mean (c_i - c)^2) /
    sqrt(c (1 - c)) with c the mean over the bands holding beads: 0 for the same mixture
    in every band, 1 for bands of one species each."""
    bands = truth[sorted(c for c in truth.columns if c.startswith("bulk_c_r"))]
    c = bands.to_numpy(dtype=float)
    filled = np.isfinite(c).sum(axis=1)
    if c.shape[1] < 2 or filled.min() < 2:
        raise ValueError("truth.csv: the bulk profile needs >= 2 row bands holding beads "
                         f"per photograph, got {int(filled.min()) if len(c) else 0}")
    mean = np.nanmean(c, axis=1)
    spread = np.sqrt(np.nanmean((c - mean[:, None]) ** 2, axis=1))
    return spread / np.sqrt(mean * (1.0 - mean))


def profile_verdicts(summary: pd.DataFrame) -> tuple[pd.DataFrame, list[dict]]:
    """Every DEM run classified by rockrotate's verdict rules on its bed's depth-profile
    series (:func:`profile_intensity`) instead of the photographs' I_s: what the bed does,
    which the photographs' cells may not resolve. Returns summary rows and verdicts."""
    from rockrotate.classify import classify_series
    from twin.sweep import summary_row

    rows, verdicts = [], []
    for row in summary.itertuples():
        folder = Path(row.folder)
        truth = pd.read_csv(folder / "truth.csv")
        table = truth[["trial", "side", "step"]].assign(
            intensity_of_segregation=profile_intensity(truth))
        experiment = json.loads((folder / "verdict.json").read_text())["experiment"]
        record = {**classify_series(table).to_dict(), "experiment": experiment,
                  "source": "bulk depth profile (truth.csv bulk_c_r*)"}
        verdicts.append(record)
        rows.append(summary_row(record, folder, images=len(table), fidelity=row.fidelity))
    return pd.DataFrame(rows).reindex(columns=summary.columns), verdicts


def records(frame: pd.DataFrame) -> list[dict]:
    """A frame's rows for results.json (missing values as null: JSON has no NaN)."""
    return frame.astype(object).where(frame.notna(), None).to_dict(orient="records")


def seed_comparison(first: pd.DataFrame, second: pd.DataFrame) -> pd.DataFrame:
    """The runs of two seeds side by side (joined on pair and length; :func:`run_table`
    frames): verdicts and both statistics, to read one seed's figures against the other's."""
    if first.empty or second.empty:
        raise ValueError("--periodic-seed-dir: no finished run there or in --periodic-dir")
    keep = ["pair", "length_cm", "rocks", "verdict", "ctl_minus_rr", "left_minus_right"]
    joined = first[keep].merge(second[keep], on=["pair", "length_cm"],
                               suffixes=("_seed1", "_seed2"))
    if joined.empty:
        raise ValueError("--periodic-seed-dir: no run there matches a run of --periodic-dir "
                         "(same pair and length)")
    return joined


def separation(frame: pd.DataFrame, k: float) -> list[dict]:
    """Per size ratio: runs, decided (mixed or segregated) runs, and how many of those Eq. 16
    with constant ``k`` (and with the paper's K = 2.2) puts on the wrong side."""
    from rockrotate import theory

    k_paper = float(theory.model_constant(theory.PAPER_BETA, theory.PAPER_ALPHA, 0.5))
    rows = []
    for ratio, group in frame.groupby("size_ratio"):
        decided = group[group["verdict"].isin(["mixed", "segregated"])]
        predicted = np.where(decided["x"] / k > 1.0, "mixed", "segregated")
        paper = np.where(decided["x"] / k_paper > 1.0, "mixed", "segregated")
        rows.append({"size_ratio": round(float(ratio), 3), "runs": int(len(group)),
                     "decided": int(len(decided)),
                     "misclassified": int(np.sum(predicted != decided["verdict"])),
                     "misclassified_paper_K": int(np.sum(paper != decided["verdict"])),
                     "boundary": int((group["verdict"] == "boundary").sum()),
                     "inconclusive": int((group["verdict"] == "inconclusive").sum())})
    return rows


def fit_and_separation(summary: pd.DataFrame) -> dict:
    """K fitted on the d_bar = 0.6 runs; Eq. 16 with it on every run, per size ratio."""
    from rockrotate.fit import check_summary, fit_k

    frame = check_summary(summary)
    at = np.isclose(frame["size_ratio"], D_BAR_FIT, atol=0.005)
    used = frame[at & frame["verdict"].isin(["mixed", "segregated", "boundary"])]
    out: dict = {"fit_runs": int(len(used))}
    try:
        fit = fit_k(used["x"].to_numpy(), used["verdict"].to_numpy(), concentration=0.5)
    except ValueError as error:  # RockrotateError: the 0.6 runs do not bound K
        out["error"] = str(error)
        segregated = used.loc[used["verdict"] == "segregated", "x"]
        mixed = used.loc[used["verdict"] == "mixed", "x"]
        if len(segregated):  # each segregated run says K > x
            out["K_lower_bound"] = float(segregated.max())
            out["L_boundary_cm_d0.6_below"] = float(used.loc[segregated.idxmax(), "length_cm"])
        if len(mixed):  # each mixed run says K < x
            out["K_upper_bound"] = float(mixed.min())
        if "K_lower_bound" in out:  # the smallest K the 0.6 runs allow, most in favour of mixed
            out["by_size_ratio"] = separation(frame, out["K_lower_bound"])
        return out
    out.update(K=fit.K, K_interval=list(fit.K_interval), fit_misclassified=fit.misclassified_count)
    out["by_size_ratio"] = separation(frame, fit.K)
    out["L_boundary_cm_d0.6"] = float(100 * 1.8 / (fit.K * 0.5 * (1 - D_BAR_FIT)))
    return out


def monotone(summary: pd.DataFrame) -> list[dict]:
    """Per size ratio: the verdicts by length and whether they never go back to mixed."""
    rows = []
    for ratio, group in summary.groupby("size_ratio"):
        group = group.sort_values("length_cm")
        decided = [ORDER[v] for v in group["verdict"] if v in ORDER]
        first_segregated = next((float(length) for length, v in
                                 zip(group["length_cm"], group["verdict"])
                                 if v == "segregated"), None)
        last_mixed = max((float(length) for length, v in
                          zip(group["length_cm"], group["verdict"]) if v == "mixed"),
                         default=None)
        row = {"size_ratio": round(float(ratio), 3), "lengths": int(len(group)),
               "never_back": bool(np.all(np.diff(decided) >= 0)) if decided else None,
               "last_mixed_cm": last_mixed, "first_segregated_cm": first_segregated}
        if len(group) <= 8:
            row["verdicts"] = " ".join(f"{length:g}:{v[:3]}" for length, v in
                                       zip(group["length_cm"], group["verdict"]))
        else:
            other = group[~group["verdict"].isin(["mixed", "segregated"])]
            row["verdicts"] = " ".join(f"{length:g}:{v[:3]}" for length, v in
                                       zip(other["length_cm"], other["verdict"])) or "-"
        rows.append(row)
    return rows


def verdicts_at(summary: pd.DataFrame, length_cm: float) -> dict:
    rows = summary[np.isclose(summary["length_cm"], length_cm)]
    return {f"{r.small_mm:g}/{r.large_mm:g}": r.verdict for r in rows.itertuples()}


def figure_four(out: Path, summary: pd.DataFrame, rung: str, intensity=None) -> dict:
    """I_s series of three d_bar = 0.6 runs of a rung: mixed, boundary-like, segregated, into
    ``OUT/fig4_d0.6_<rung>.png``; ``intensity`` (truth table -> series, e.g.
    :func:`profile_intensity`) replaces truth.csv's photograph I_s."""
    def read(folder):
        table = pd.read_csv(Path(folder) / "truth.csv")
        if intensity is None:
            return table
        return table.assign(intensity_of_segregation=intensity(table))

    from matplotlib.figure import Figure
    from rockrotate.io.write import write_figure

    rows = summary[np.isclose(summary["size_ratio"], D_BAR_FIT)].sort_values("length_cm")
    discord = []
    for row in rows.itertuples():
        table = read(row.folder)
        rr = table[table.trial == "rock_rotate"]
        left = rr[rr.side == "left"]["intensity_of_segregation"].to_numpy()
        right = rr[rr.side == "right"]["intensity_of_segregation"].to_numpy()
        n = min(len(left), len(right), 6)
        discord.append(float(np.mean(np.abs(left[:n] - right[:n]))))
    rows = rows.assign(discord=discord)
    mixed = rows[rows.verdict == "mixed"]
    segregated = rows[rows.verdict == "segregated"]
    at46 = mixed[np.isclose(mixed["length_cm"], 46.0)]
    picks = {"mixed": (at46 if len(at46) else mixed).iloc[0] if len(mixed) else None,
             "boundary (most left/right discordant)": rows.loc[rows["discord"].idxmax()],
             "segregated": segregated.iloc[0] if len(segregated) else None}
    figure = Figure(figsize=(10.0, 3.4), dpi=110, layout="constrained")
    axes = figure.subplots(1, 3, sharey=True)
    chosen = {}
    for axis, (name, row) in zip(axes, picks.items()):
        if row is None:
            axis.set_title(f"{name}: none")
            continue
        table = read(row.folder)
        for (trial, side), group in table.groupby(["trial", "side"]):
            style = "-" if side == "left" else "--"
            colour = "#1f77b4" if trial == "rock_rotate" else "#d62728"
            axis.plot(group["step"], group["intensity_of_segregation"], style, color=colour,
                      label=f"{trial} {side}")
        axis.set_title(f"{name}\nL = {row.length_cm:g} cm, verdict {row.verdict}", fontsize=8)
        axis.set_xlabel("step (photographs per side)")
        chosen[name] = {"length_cm": float(row.length_cm), "verdict": row.verdict,
                        "left_right_discord_first6": float(row.discord)}
    axes[0].set_ylabel(f"$I_s$ ({rung} rung)")
    for axis in axes:
        if axis.lines:
            axis.legend(fontsize=7)
            break
    write_figure(out / f"fig4_d0.6_{rung}.png", figure)
    return chosen


def constant_scan(scales, lengths_cm) -> list[dict]:
    """The continuum with the paper's beta, alpha times each scale: where d_bar = 0.6 (3/5 mm)
    first segregates, and the Table I verdicts at 46 and 246 cm (Figs. 2 and 3)."""
    from rockrotate.classify import classify_series
    from twin.continuum import ContinuumConfig, series_table, simulate
    from twin.sweep import CONTINUUM_ROCKS, TABLE_ONE_PAIRS, sweep_specs

    rows = []
    for scale in scales:
        config = ContinuumConfig(beta=0.2 * scale, alpha=4.0 * scale)
        specs = (sweep_specs([(3.0, 5.0)], lengths_cm)
                 + sweep_specs(TABLE_ONE_PAIRS, [46.0, 246.0]))
        cases = [spec.case() for spec in specs]
        profiles, intensity = simulate(cases, rocks=CONTINUUM_ROCKS, config=config)
        verdict = [classify_series(series_table(case, profiles[k], intensity[k],
                                                config=config)).verdict
                   for k, case in enumerate(cases)]
        dense = verdict[:len(lengths_cm)]
        first = next((float(length) for length, v in zip(lengths_cm, dense)
                      if v == "segregated"), None)
        table = verdict[len(lengths_cm):]
        rows.append({"scale": scale, "beta": 0.2 * scale, "alpha": 4.0 * scale,
                     "d0.6_first_segregated_cm": first,
                     "at_46cm": " ".join(v[:3] for v in table[0::2]),
                     "at_246cm": " ".join(v[:3] for v in table[1::2])})
    return rows


def plot(out: Path, panels: list[tuple[str, pd.DataFrame, dict]]) -> None:
    from matplotlib.figure import Figure
    from rockrotate.io.write import write_figure
    from rockrotate.report import plot_phase_diagram

    figure = Figure(figsize=(6.5 * len(panels), 4.8), dpi=110, layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, len(panels)))
    for axis, (name, summary, fitted) in zip(axes, panels):
        plot_phase_diagram(summary, ax=axis)
        if "K" in fitted:
            d = np.linspace(0.3, 0.95, 200)
            curve = 100.0 / (fitted["K"] * 0.5 * (1 - d))
            axis.plot(d, curve, "--", color="#2ca02c",
                      label=f"K fitted at d=0.6: {fitted['K']:.3g}")
            lo, hi = fitted["K_interval"]
            if lo is not None and hi is not None:
                axis.fill_between(d, 100.0 / (hi * 0.5 * (1 - d)), 100.0 / (lo * 0.5 * (1 - d)),
                                  color="#2ca02c", alpha=0.12,
                                  label=f"K interval [{lo:.3g}, {hi:.3g}]")
            axis.legend(fontsize=7, loc="upper left")
        elif "K_lower_bound" in fitted:
            d = np.linspace(0.3, 0.95, 200)
            axis.plot(d, 100.0 / (fitted["K_lower_bound"] * 0.5 * (1 - d)), ":",
                      color="#2ca02c", label=f"K > {fitted['K_lower_bound']:.3g} (d=0.6 runs "
                      "all segregated): boundary below this curve")
            axis.legend(fontsize=7, loc="upper left")
        aspect = summary["length_cm"] / summary["height_cm"]
        axis.set_yscale("log")
        axis.set_ylim(0.7 * float(aspect.min()), 3.0 * float(aspect.max()))
        axis.set_title(f"{name} rung ({len(summary)} runs); mixes below a curve", fontsize=9)
    write_figure(out / "phase_diagram.png", figure)


def report(name: str, summary: pd.DataFrame, fitted: dict) -> dict:
    print(f"\n== {name} rung: {len(summary)} runs, verdicts "
          f"{summary['verdict'].value_counts().to_dict()}")
    if "K" in fitted:
        lo, hi = fitted["K_interval"]
        print(f"K fitted at d_bar = 0.6 ({fitted['fit_runs']} runs): {fitted['K']:.4g}, interval "
              f"[{lo}, {hi}], {fitted['fit_misclassified']} of those misclassified; boundary "
              f"for d_bar = 0.6 at L = {fitted['L_boundary_cm_d0.6']:.4g} cm (paper K = 2.2: "
              "409 cm)")
        print(pd.DataFrame(fitted["by_size_ratio"]).to_string(index=False))
    else:
        print(f"K at d_bar = 0.6 not fitted: {fitted.get('error')}")
        if "K_lower_bound" in fitted:
            print(f"  the d_bar = 0.6 runs say K > {fitted['K_lower_bound']:.4g} (segregated "
                  f"down to L = {fitted['L_boundary_cm_d0.6_below']:g} cm; paper K = 2.2)")
        if "K_upper_bound" in fitted:
            print(f"  the d_bar = 0.6 runs say K < {fitted['K_upper_bound']:.4g}")
        if "by_size_ratio" in fitted:
            print(f"  Eq. 16 with K = {fitted['K_lower_bound']:.4g}, the smallest K they allow:")
            print(pd.DataFrame(fitted["by_size_ratio"]).to_string(index=False))
    steps = monotone(summary)
    print(pd.DataFrame(steps).to_string(index=False))
    at46, at246 = verdicts_at(summary, 46.0), verdicts_at(summary, 246.0)
    print(f"46 cm (paper Fig. 2: all mixed): {at46 or 'not run'}")
    print(f"246 cm (paper Fig. 3: all segregated): {at246 or 'not run'}")
    return {"runs": len(summary), "fit": fitted, "monotone": steps, "at_46cm": at46,
            "at_246cm": at246}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="/tmp/twin-phase-diagram", help="output folder")
    parser.add_argument("--lengths", type=int, default=30, help="continuum lengths (30)")
    parser.add_argument("--min-cm", type=float, default=20.0)
    parser.add_argument("--max-cm", type=float, default=2000.0)
    parser.add_argument("--repeats", type=int, default=3, help="Table I timing repeats")
    parser.add_argument("--periodic-dir", default=None,
                        help="periodic sweep folder (twin sweep --fidelity periodic --out DIR)")
    parser.add_argument("--periodic-seed-dir", default=None,
                        help="a second periodic sweep folder of the same runs at another "
                        "seed (twin sweep --seed 2): compared run by run, not in the fit")
    parser.add_argument("--run-periodic", action="store_true",
                        help="run the missing periodic runs at --periodic-lengths first")
    parser.add_argument("--periodic-lengths", type=float, nargs="+", default=[20.0, 46.0])
    parser.add_argument("--periodic-rocks", type=int, default=8)
    parser.add_argument("--scales", type=float, nargs="+", default=[1, 2, 4, 8, 12, 16],
                        help="factors on the paper's beta, alpha for the continuum scan")
    parser.add_argument("--quick", action="store_true",
                        help="8 continuum lengths, 1 timing repeat, scales 1 and 12, no "
                        "periodic runs")
    args = parser.parse_args(argv)
    if args.quick:
        args.lengths, args.repeats, args.run_periodic = 8, 1, False
        args.scales = [1, 12]
    out = Path(args.out)
    timing = time_table_one(args.repeats)
    print(f"continuum Table I sweep (25 runs, verdicts and files): {timing['wall_s']:.3f} s wall, "
          f"{timing['cpu_s']:.3f} s CPU, best of {args.repeats} (load {timing['load'][0]:.2f})")
    lengths = np.round(np.geomspace(args.min_cm, args.max_cm, args.lengths), 1)
    for fixed in (46.0, 246.0):  # the paper's Fig. 2 and Fig. 3 lengths, always present
        lengths = np.unique(np.r_[lengths, fixed])
    continuum, dense_s = continuum_summary(out / "continuum", lengths)
    print(f"continuum dense sweep: {len(continuum)} runs in {dense_s:.2f} s")
    results = {"table_one_timing": timing, "dense_runs": len(continuum), "dense_wall_s": dense_s}
    panels = []
    fitted = fit_and_separation(continuum)
    results["continuum"] = report("continuum", continuum, fitted)
    panels.append(("continuum", continuum, fitted))
    results["continuum"]["fig4"] = figure_four(out, continuum, "continuum")
    print(f"d_bar = 0.6 series ({out / 'fig4_d0.6_continuum.png'}): "
          f"{results['continuum']['fig4']}")
    scan = constant_scan(args.scales, lengths)
    print("\n== continuum with the paper's beta, alpha scaled (Table I pairs in the order "
          "2/5 2/4 3/5 2/3 3/4; paper: all mix at 46 cm, all segregate at 246 cm)")
    print(pd.DataFrame(scan).to_string(index=False))
    results["continuum_constant_scan"] = scan
    if args.periodic_dir:
        periodic = periodic_summary(Path(args.periodic_dir),
                                    run_lengths=args.periodic_lengths if args.run_periodic
                                    else None, rocks=args.periodic_rocks)
        if len(periodic):
            fitted = fit_and_separation(periodic)
            results["periodic"] = report("periodic", periodic, fitted)
            runs = run_table(periodic)
            with pd.option_context("display.width", 200, "display.precision", 3):
                print(runs.to_string(index=False))
            results["periodic"]["runs_table"] = records(runs)
            profile, verdicts = profile_verdicts(periodic)
            fitted_profile = fit_and_separation(profile)
            name = "periodic (bed profile)"
            results["periodic_profile"] = report(name, profile, fitted_profile)
            profile_runs = run_table(profile, verdicts)
            with pd.option_context("display.width", 200, "display.precision", 3):
                print(profile_runs.to_string(index=False))
            results["periodic_profile"]["runs_table"] = records(profile_runs)
            panels.append((name, profile, fitted_profile))
            if np.isclose(profile["size_ratio"], D_BAR_FIT).sum() >= 2:
                results["periodic_profile"]["fig4"] = figure_four(
                    out, profile, "periodic_bed_profile", intensity=profile_intensity)
            if args.periodic_seed_dir:
                other = run_table(periodic_summary(Path(args.periodic_seed_dir)))
                pairs = seed_comparison(runs, other)
                print("\n== periodic rung, second seed against the first")
                with pd.option_context("display.width", 200, "display.precision", 3):
                    print(pairs.to_string(index=False))
                results["periodic"]["seed_comparison"] = records(pairs)
            panels.append(("periodic", periodic, fitted))
            if np.isclose(periodic["size_ratio"], D_BAR_FIT).sum() >= 2:
                results["periodic"]["fig4"] = figure_four(out, periodic, "periodic")
                print(f"d_bar = 0.6 series ({out / 'fig4_d0.6_periodic.png'}): "
                      f"{results['periodic']['fig4']}")
    plot(out, panels)
    from rockrotate.io.write import write_json

    write_json(out / "results.json", results)
    print(f"\nwrote {out / 'phase_diagram.png'}, {out / 'results.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

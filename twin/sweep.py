"""Sweeps of synthetic experiments (Table I by default) into a rockrotate-style summary.csv.

Each run lives in ``DIR/runs/<name>/`` (truth.csv, twin.toml, verdict.json, experiment.toml);
a run whose ``verdict.json`` exists beside a ``twin.toml`` with the same parameters is finished
and skipped on restart. ``DIR/summary.csv`` has the columns ``rockrotate analyze --batch`` writes
(:data:`rockrotate.pipeline.SUMMARY_COLUMNS`), then ``fidelity`` and ``source``, so that
``rockrotate fit`` and ``rockrotate diagram`` read it.

At the continuum rung all unfinished runs are simulated together in one vectorised call (Table I
takes a fraction of a second); classifying each run with rockrotate's verdict rules and writing
its files is then mapped over local worker processes (``workers``) or a dask.distributed cluster
(``scheduler``). At the tube rung each run is a :func:`twin.tube_rung.tube_experiment` (DEM,
hours for long tubes, resumable), mapped the same way; at the periodic rung each run is a
:func:`twin.periodic.periodic_experiment` (DEM in a short periodic slice, minutes, resumable).
"""
from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

from .errors import SimulationError
from .experiments import (DEFAULT_ROCK_DEG, ExperimentSpec, experiment_toml, protocol_parameters,
                          require_fidelity, twin_toml)

TABLE_ONE_PAIRS = ((2.0, 5.0), (2.0, 4.0), (3.0, 5.0), (2.0, 3.0), (3.0, 4.0))  # [mm]
TABLE_ONE_LENGTHS_CM = (46.0, 76.0, 130.0, 185.0, 246.0)
# The continuum control needs 40-60 legs to plateau in a 46 cm tube (the paper rocked "until
# the particle distribution no longer changes"); at 30, three Table I runs are inconclusive.
CONTINUUM_ROCKS = 60


def parse_size_ratios(tokens, *, large_mm: float = 5.0) -> list[tuple[float, float]]:
    """Bead pairs from ``SMALL/LARGE`` [mm] tokens (``"3/5"``) or size ratios (``"0.6"``).

    A bare ratio d_bar gives ``(d_bar * large_mm, large_mm)``.
    """
    pairs = []
    for token in tokens:
        text = str(token).strip()
        try:
            if "/" in text:
                small, large = (float(v) for v in text.split("/"))
            else:
                ratio = float(text)
                small, large = ratio * large_mm, large_mm
        except ValueError:
            raise SimulationError(f"--size-ratios entries must be SMALL/LARGE in mm (e.g. 3/5) "
                                  f"or a ratio (e.g. 0.6), got {text!r}") from None
        if not (0 < small < large):
            raise SimulationError(f"--size-ratios entry {text!r} must have 0 < small < large")
        pairs.append((small, large))
    return pairs


def sweep_specs(pairs=TABLE_ONE_PAIRS, lengths_cm=TABLE_ONE_LENGTHS_CM, *,
                height_cm: float = 1.8, concentration: float = 0.5, rocks: int | None = None,
                fidelity: str = "continuum", seed: int = 1,
                rock_deg: float = DEFAULT_ROCK_DEG) -> list[ExperimentSpec]:
    """Every (pair, length) combination as an :class:`ExperimentSpec` (rock angle [deg])."""
    if rocks is None:
        rocks = CONTINUUM_ROCKS if fidelity == "continuum" else 12
    return [ExperimentSpec(small_mm=s, large_mm=l, length_cm=float(length), height_cm=height_cm,
                           concentration=concentration, rocks=rocks, fidelity=fidelity,
                           seed=seed, rock_deg=rock_deg)
            for s, l in pairs for length in lengths_cm]


def _finished(run_dir: Path, toml: str) -> bool:
    try:
        return ((run_dir / "verdict.json").exists()
                and (run_dir / "twin.toml").read_text(encoding="utf-8") == toml)
    except OSError:
        return False


def _finish_continuum_run(job) -> dict:
    """Classify one simulated run, write its folder and return its summary row."""
    from rockrotate.classify import classify_series
    from rockrotate.io.write import write_csv, write_json, write_text

    from .continuum import ContinuumConfig, series_table

    spec_dict, config_dict, profiles, intensity, run_dir, toml = job
    spec = ExperimentSpec(**spec_dict)
    grid = tuple(config_dict.pop("grid"))
    config = ContinuumConfig(**config_dict, grid=grid)
    table = series_table(spec.case(), profiles, intensity, config=config)
    verdict = classify_series(table)
    run_dir = Path(run_dir)
    record = {**verdict.to_dict(), "experiment": spec.experiment_metadata(),
              "source": "continuum model I_s series (same cell definition as photographs)"}
    write_csv(run_dir / "truth.csv", table)
    write_text(run_dir / "experiment.toml", experiment_toml(spec))
    write_json(run_dir / "verdict.json", record)
    write_text(run_dir / "twin.toml", toml)  # last: marks the run finished
    return summary_row(record, run_dir, images=len(table), fidelity=spec.fidelity)


def summary_row(record: dict, run_dir: Path, *, images: int, fidelity: str) -> dict:
    """One summary.csv row from a verdict.json record (rockrotate's batch columns)."""
    from rockrotate.series import SIDES, TRIALS

    meta = record["experiment"]
    row = {k: meta.get(k) for k in ("name", "small_mm", "large_mm", "size_ratio", "length_cm",
                                    "height_cm", "concentration")}
    row["verdict"] = record["verdict"]
    for trial in TRIALS:
        for side in SIDES:
            p = record.get("plateaus", {}).get(trial, {}).get(side)
            row[f"plateau_{trial}_{side}"] = None if p is None else p["mean"]
            row[f"plateau_{trial}_{side}_uncertainty"] = None if p is None else p["uncertainty"]
    row.update(f_over_fc=meta.get("f_over_fc"), predicted=meta.get("predicted"),
               images=images, problems=0, folder=str(run_dir), error=None,
               fidelity=fidelity, source=record.get("source"))
    return row


def _map(function, jobs, *, workers: int, scheduler: str | None):
    if not jobs:
        return []
    if scheduler:
        from dask.distributed import Client

        with Client(scheduler) as client:
            return client.gather(client.map(function, jobs, pure=False))
    if workers <= 1 or len(jobs) == 1:
        return [function(job) for job in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(function, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


def run_sweep(specs, out, *, config=None, tube_config=None, periodic_config=None,
              workers: int = 1, scheduler: str | None = None, progress=None) -> pd.DataFrame:
    """Run (or resume) every spec; write ``out/runs/<name>/`` and ``out/summary.csv``.

    All specs share one fidelity: ``continuum`` (``config``: ContinuumConfig), ``periodic``
    (``periodic_config``: :class:`twin.periodic.PeriodicConfig`; each run is a
    :func:`twin.periodic.periodic_experiment`) or ``tube`` (``tube_config``:
    :class:`twin.tube_rung.TubeConfig`; each run is a
    :func:`twin.tube_rung.tube_experiment`); DEM runs are mapped over the workers or the
    cluster.
    Returns the summary table (one row per spec, in order).
    """
    from rockrotate.io.write import write_csv
    from rockrotate.pipeline import SUMMARY_COLUMNS

    from .continuum import ContinuumConfig, config_dict, simulate

    specs = list(specs)
    if not specs:
        raise SimulationError("the sweep has no runs (empty --size-ratios or --lengths-cm)")
    fidelities = {spec.fidelity for spec in specs}
    for fidelity in fidelities:
        require_fidelity(fidelity, available=("continuum", "periodic", "tube"))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise SimulationError("the sweep holds the same experiment twice; check --size-ratios "
                              "and --lengths-cm")
    out = Path(out)
    if fidelities == {"tube"}:
        return _tube_sweep(specs, out, tube_config=tube_config, workers=workers,
                           scheduler=scheduler, progress=progress)
    if fidelities == {"periodic"}:
        from dataclasses import asdict

        from .periodic import PeriodicConfig

        jobs = [(s.to_dict(), asdict(periodic_config or PeriodicConfig()),
                 str(out / "runs" / s.name)) for s in specs]
        return _dem_sweep(_periodic_run, jobs, out, workers=workers, scheduler=scheduler,
                          progress=progress)
    _check_one_fidelity(fidelities)
    config = config or ContinuumConfig()
    parameters = {"continuum": config_dict(config)}
    tomls = [twin_toml(s, {**parameters, "protocol": protocol_parameters(s)})
             for s in specs]
    rows: dict[int, dict] = {}
    todo = []
    for i, (spec, toml) in enumerate(zip(specs, tomls)):
        run_dir = out / "runs" / spec.name
        if _finished(run_dir, toml):
            record = json.loads((run_dir / "verdict.json").read_text(encoding="utf-8"))
            rows[i] = summary_row(record, run_dir, images=2 * spec.rocks,
                                  fidelity=spec.fidelity)
            if progress is not None:
                progress(1)
        else:
            todo.append(i)
    if todo:
        by_rocks: dict[int, list[int]] = {}
        for i in todo:
            by_rocks.setdefault(specs[i].rocks, []).append(i)
        jobs, order = [], []
        for rocks, members in by_rocks.items():
            profiles, intensity = simulate([specs[i].case() for i in members], rocks=rocks,
                                           config=config)
            for k, i in enumerate(members):
                jobs.append((specs[i].to_dict(), config_dict(config), profiles[k], intensity[k],
                             str(out / "runs" / specs[i].name), tomls[i]))
                order.append(i)
        for i, row in zip(order, _map(_finish_continuum_run, jobs, workers=workers,
                                      scheduler=scheduler)):
            rows[i] = row
            if progress is not None:
                progress(1)
    summary = pd.DataFrame([rows[i] for i in range(len(specs))])
    summary = summary.reindex(columns=list(SUMMARY_COLUMNS) + ["fidelity", "source"])
    write_csv(out / "summary.csv", summary)
    return summary


def phase_diagram(summary: pd.DataFrame) -> pd.DataFrame:
    """Verdicts as a (size_ratio x length_cm) table, for reports."""
    return summary.pivot_table(index="size_ratio", columns="length_cm", values="verdict",
                               aggfunc="first")


def _check_one_fidelity(fidelities) -> None:
    if len(fidelities) != 1:
        raise SimulationError(f"a sweep runs one fidelity, got {sorted(fidelities)}")


def _tube_run(job) -> dict:
    """One tube-rung run (resumes or skips what is done); returns its summary row."""
    from .tube_rung import TubeConfig, tube_experiment

    spec_dict, config_dict_, run_dir = job
    spec = ExperimentSpec(**spec_dict)
    record = tube_experiment(spec, run_dir, tube_config=TubeConfig(**config_dict_))
    return summary_row(record, Path(run_dir), images=2 * spec.rocks, fidelity="tube")


def _periodic_run(job) -> dict:
    """One periodic-rung run (resumes or skips what is done); returns its summary row."""
    from .periodic import PeriodicConfig, periodic_experiment

    spec_dict, config_dict_, run_dir = job
    spec = ExperimentSpec(**spec_dict)
    record = periodic_experiment(spec, run_dir, config=PeriodicConfig(**config_dict_))
    return summary_row(record, Path(run_dir), images=2 * spec.rocks, fidelity="periodic")


def _tube_sweep(specs, out: Path, *, tube_config, workers, scheduler, progress):
    from dataclasses import asdict

    from .tube_rung import TubeConfig

    tube_config = tube_config or TubeConfig()
    jobs = [(s.to_dict(), asdict(tube_config), str(out / "runs" / s.name)) for s in specs]
    return _dem_sweep(_tube_run, jobs, out, workers=workers, scheduler=scheduler,
                      progress=progress)


def _dem_sweep(function, jobs, out: Path, *, workers, scheduler, progress):
    """Map one DEM run per job; write and return summary.csv."""
    from rockrotate.io.write import write_csv
    from rockrotate.pipeline import SUMMARY_COLUMNS

    rows = []
    for row in _map(function, jobs, workers=workers, scheduler=scheduler):
        rows.append(row)
        if progress is not None:
            progress(1)
    summary = pd.DataFrame(rows).reindex(columns=list(SUMMARY_COLUMNS) + ["fidelity",
                                                                          "source"])
    write_csv(out / "summary.csv", summary)
    return summary

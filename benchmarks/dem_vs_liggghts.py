"""The twin against LIGGGHTS on the reference scene, side by side, in one run.

Throughput is particles x steps / seconds of the time-step loop, per phase:

* **settling**: the first ``--steps`` steps from the loose lattice (0.2 s at the default 20,000);
* **packed**: ``--extra`` more steps on the bed that the settling left (twin: the same run
  continued; LIGGGHTS: the ``EXTRA`` stage of ``in.bench_liggghts``). With ``--checkpoint``
  the twin times the packed phase from a saved settled bed (1 and 2 threads) and settles
  only once (2 threads) to write it; each code's packed phase is its own bed at t = 0.2 s.

It prints the twin (``twin.commands.bench.run_bench``, 1 and 2 threads) and LIGGGHTS
(``benchmarks/liggghts.py``, 1 and 2 MPI ranks) with the ratios twin/LIGGGHTS (the target is
twin 2 threads >= LIGGGHTS 2 ranks, in both phases), the bidisperse (size ratio 0.4, 1:1 by
volume) twin throughput per bead against the monodisperse one, and the twin throughput per
particle for N = 1e3, 1e4, 1e5 beds of the same depth (the lattice widened in x and y).

    python benchmarks/dem_vs_liggghts.py [--steps 20000] [--extra 5000] [--json]
    python benchmarks/dem_vs_liggghts.py --steps 2000 --extra 1000 --scaling-steps 500  # quick
    python benchmarks/dem_vs_liggghts.py --checkpoint /tmp/bed.npz --liggghts-dir /tmp/ligg \
        --extra 2000 --scaling-steps 0 --no-bidisperse      # packed phase, settles once

Time it on an otherwise idle machine: with 2 ranks or 2 threads on 2 cores, any other busy
process ruins the figure (the load average is printed with every measurement).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import liggghts  # noqa: E402  (benchmarks/liggghts.py)

SCALING_PARTICLES = (1000, 10000, 100000)


def _phase_summary(run: dict) -> dict:
    return {key: run[key] for key in ("steps", "seconds", "particles", "particle_steps_per_second",
                                      "h99_m", "phi_slab", "kinetic_energy_j", "rebuilds",
                                      "contacts", "time_s")}


def twin_phases(*, particles: int, steps: int, extra: int, threads: int,
                size_ratio: float = 1.0, save: Path | None = None) -> dict:
    """Twin throughput of the settling phase and, on the same run, the packed phase.

    ``save``: write the checkpoint of the settled bed (after ``steps`` steps) there.
    """
    from twin.commands.bench import bench_simulation, timed_run

    load = os.getloadavg()[0]
    sim = bench_simulation(particles=particles, threads=threads, size_ratio=size_ratio)
    phases = {"settling": timed_run(sim, steps)}
    if save is not None:
        sim.save_checkpoint(save)
    if extra:
        phases["packed"] = timed_run(sim, extra)
    return {"threads": threads, "size_ratio": size_ratio, "load_before": load,
            "load_after": os.getloadavg()[0],
            "phases": {name: _phase_summary(run) for name, run in phases.items()}}


def twin_packed(checkpoint: Path, *, extra: int, threads: int) -> dict:
    """Twin throughput of ``extra`` packed-phase steps from a settled-bed checkpoint."""
    from twin.commands.bench import bench_simulation, timed_run

    load = os.getloadavg()[0]
    run = timed_run(bench_simulation(threads=threads, checkpoint=checkpoint), extra)
    return {"threads": threads, "size_ratio": 1.0, "load_before": load,
            "load_after": os.getloadavg()[0], "checkpoint": str(checkpoint),
            "phases": {"packed": _phase_summary(run)}}


def liggghts_phases(*, particles: int, steps: int, extra: int, ranks: int,
                    workdir: Path | None = None, reuse: bool = False) -> dict:
    """LIGGGHTS throughput of the same two phases (``reuse``: read a finished run of the
    same steps in ``workdir`` instead of running it again)."""
    folder = None if workdir is None else Path(workdir) / f"settle_r{ranks}"
    tag = f"N{particles}_r{ranks}"
    if reuse and folder is not None and (folder / f"final2_{tag}.dump").exists():
        run = liggghts.collect_settle(folder, tag=tag, steps=steps)
        ran = [phase["steps"] for phase in run["phases"]]
        if ran != [steps, extra]:
            raise liggghts.LiggghtsError(f"{folder}: the kept run has steps {ran}, "
                                         f"not [{steps}, {extra}]")
        run.update({"load_before": float("nan"), "load_after": float("nan"), "reused": True})
    else:
        run = liggghts.run_settle(particles=particles, steps=steps, extra=extra, ranks=ranks,
                                  workdir=folder)
    states = list(run["states"].values())
    return {"ranks": ranks, "load_before": run["load_before"], "load_after": run["load_after"],
            "reused": run.get("reused", False),
            "phases": {phase["phase"]: {**phase, "h99_m": state["h99_m"],
                                        "phi_slab": state.get("phi_slab")}
                       for phase, state in zip(run["phases"], states)}}


def wide_lattice_scene(particles: int, *, threads: int):
    """The reference recipe on a wider periodic base, so the bed depth stays that of N = 20,000.

    Same spacing s = 3.3333 mm, same Random(20240601) velocity stream and order; the number of
    sites per side is ``round(18 sqrt(N / 20000))`` (4, 13, 40 for N = 1e3, 1e4, 1e5).
    """
    from twin.config import Box, Integration, Wall
    from twin.scenes import REFERENCE_MATERIAL, Scene

    spacing = 0.06 / 18
    sites = max(3, round(18 * math.sqrt(particles / 20000)))
    side = sites * spacing
    rng = random.Random(20240601)
    positions = np.zeros((particles, 3))
    velocities = np.zeros((particles, 3))
    for n in range(particles):
        k, r = divmod(n, sites * sites)
        j, i = divmod(r, sites)
        positions[n] = ((i + 0.5) * spacing, (j + 0.5) * spacing, (k + 0.5) * spacing)
        velocities[n] = [rng.uniform(-0.05, 0.05) for _ in range(3)]
    height = max(0.24, positions[:, 2].max() + 0.01)
    box = Box(lo=(0.0, 0.0, 0.0), hi=(side, side, height), periodic=(True, True, False),
              walls=(Wall(axis=2, position=0.0, side=1, material=REFERENCE_MATERIAL),))
    return Scene(positions=positions, radii=np.full(particles, 0.0015), velocities=velocities,
                 materials=[REFERENCE_MATERIAL], box=box,
                 integration=Integration(dt=1e-5, skin=0.0003, threads=threads))


def twin_scaling(*, steps: int, threads: int, particles=SCALING_PARTICLES) -> list[dict]:
    """Twin particle-steps/s for the first ``steps`` settling steps of each N."""
    rows = []
    for n in particles:
        sim = wide_lattice_scene(n, threads=threads).simulation()
        sim.run(1)  # first neighbour list and compilation, untimed
        load = os.getloadavg()[0]
        start = time.perf_counter()
        sim.run(steps)
        seconds = time.perf_counter() - start
        rows.append({"particles": n, "steps": steps, "threads": threads, "seconds": seconds,
                     "particle_steps_per_second": n * steps / seconds, "load_before": load})
    return rows


def compare(*, particles: int, steps: int, extra: int, scaling_steps: int,
            size_ratio: float = 0.4, checkpoint: Path | None = None,
            liggghts_dir: Path | None = None, reuse_liggghts: bool = False,
            bidisperse: bool = True) -> dict:
    """Run everything, one measurement after another; returns the whole report.

    ``checkpoint``: the packed phase of the twin from this settled bed (written by a
    2-thread settle first when missing; the 1-thread run then times the packed phase only).
    """
    report = {"particles": particles, "steps": steps, "extra": extra,
              "liggghts": [liggghts_phases(particles=particles, steps=steps, extra=extra,
                                           ranks=ranks, workdir=liggghts_dir,
                                           reuse=reuse_liggghts) for ranks in (1, 2)]}
    if checkpoint is None:
        report["twin"] = [twin_phases(particles=particles, steps=steps, extra=extra,
                                      threads=threads) for threads in (1, 2)]
    else:
        checkpoint = Path(checkpoint)
        two = (twin_packed(checkpoint, extra=extra, threads=2) if checkpoint.exists() else
               twin_phases(particles=particles, steps=steps, extra=extra, threads=2,
                           save=checkpoint))
        report["twin"] = [twin_packed(checkpoint, extra=extra, threads=1), two]
    if bidisperse:
        report["bidisperse"] = twin_phases(particles=particles, steps=steps, extra=extra,
                                           threads=2, size_ratio=size_ratio)
    report["scaling"] = twin_scaling(steps=scaling_steps, threads=2) if scaling_steps else []
    ratios = {}
    for phase in ("settling", "packed"):
        for twin_run, ligg_run in zip(report["twin"], report["liggghts"]):
            if phase in twin_run["phases"] and phase in ligg_run["phases"]:
                key = (f"{phase}: twin {twin_run['threads']} thr / LIGGGHTS "
                       f"{ligg_run['ranks']} ranks")
                ratios[key] = (twin_run["phases"][phase]["particle_steps_per_second"]
                               / ligg_run["phases"][phase]["particle_steps_per_second"])
        mono = report["twin"][1]["phases"].get(phase)
        if bidisperse and mono is not None and phase in report["bidisperse"]["phases"]:
            ratios[f"{phase}: bidisperse {size_ratio} / monodisperse, per bead, 2 thr"] = (
                report["bidisperse"]["phases"][phase]["particle_steps_per_second"]
                / mono["particle_steps_per_second"])
    report["ratios"] = ratios
    return report


def _print(report: dict) -> None:
    print(f"reference scene N={report['particles']}, settling {report['steps']} steps, "
          f"packed {report['extra']} steps; particle-steps/s (load average before/after)")
    for run in report["liggghts"]:
        for name, phase in run["phases"].items():
            print(f"  LIGGGHTS {run['ranks']} rank(s)  {name:9s} "
                  f"{phase['particle_steps_per_second']:10.4g}  H_99={phase['h99_m']:.6f} m  "
                  + ("(kept run)" if run["reused"] else
                     f"(load {run['load_before']:.2f}/{run['load_after']:.2f})"))
    for run in report["twin"] + ([report["bidisperse"]] if "bidisperse" in report else []):
        label = f"twin {run['threads']} thread(s)" + (
            f" bidisperse {run['size_ratio']}" if run["size_ratio"] < 1.0 else "")
        for name, phase in run["phases"].items():
            print(f"  {label:25s} {name:9s} {phase['particle_steps_per_second']:10.4g}  "
                  f"N={phase['particles']} H_99={phase['h99_m']:.6f} m  "
                  f"(load {run['load_before']:.2f}/{run['load_after']:.2f})")
    for row in report["scaling"]:
        print(f"  scaling N={row['particles']:6d}, {row['threads']} threads, {row['steps']} steps: "
              f"{row['particle_steps_per_second']:.4g} particle-steps/s "
              f"(load {row['load_before']:.2f})")
    print("ratios (> 1: the twin is faster)")
    for key, value in report["ratios"].items():
        print(f"  {key}: {value:.3f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=20000)
    parser.add_argument("--steps", type=int, default=20000, help="settling steps (both codes)")
    parser.add_argument("--extra", type=int, default=5000, help="packed-phase steps")
    parser.add_argument("--scaling-steps", type=int, default=2000,
                        help="settling steps per N of the scaling test (0: skip it)")
    parser.add_argument("--size-ratio", type=float, default=0.4, help="bidisperse run")
    parser.add_argument("--no-bidisperse", action="store_true", help="skip the bidisperse run")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="twin packed phase from this settled bed (.npz; written by a "
                        "2-thread settle when missing): no second twin settle")
    parser.add_argument("--liggghts-dir", type=Path, default=None,
                        help="keep the LIGGGHTS runs here (settle_r1, settle_r2)")
    parser.add_argument("--reuse-liggghts", action="store_true",
                        help="read the kept LIGGGHTS runs of --liggghts-dir instead of "
                        "running them again (same --steps and --extra)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    try:
        liggghts.find_liggghts()
        report = compare(particles=args.particles, steps=args.steps, extra=args.extra,
                         scaling_steps=args.scaling_steps, size_ratio=args.size_ratio,
                         checkpoint=args.checkpoint, liggghts_dir=args.liggghts_dir,
                         reuse_liggghts=args.reuse_liggghts, bidisperse=not args.no_bidisperse)
    except (liggghts.LiggghtsError, ValueError) as error:
        print(f"dem_vs_liggghts: error: {error}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report, indent=2, default=lambda v: None))
    else:
        _print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`twin bench`: run the reference DEM scene (bench README) and time the step loop.

The scene is built exactly as ``/work/shared/bench/gen_init.py`` writes it. ``seconds``
covers the time-step loop only (scene set-up, the first neighbour list and Numba
compilation excluded); ``--warmup`` untimed steps first give the packed-phase figure.
``--save PATH`` writes a checkpoint after the run and ``--checkpoint PATH`` times
``--steps`` steps from one (e.g. the bed settled for 20,000 steps: the packed phase
without settling again; any thread count).
"""
from __future__ import annotations

import json
import sys


def add_parser(subparsers):
    parser = subparsers.add_parser("bench", help="time the reference DEM scene (vs LIGGGHTS)")
    parser.add_argument("--particles", type=int, default=20000, help="number of beads")
    parser.add_argument("--steps", type=int, default=20000, help="timed steps")
    parser.add_argument("--threads", type=int, default=1, help="Numba threads")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step [s] (default 1e-5 x size ratio: 21 %% of the Rayleigh "
                        "time of the smallest bead, as in the reference scene)")
    parser.add_argument("--warmup", type=int, default=0,
                        help="untimed steps before the timed loop (packed phase)")
    parser.add_argument("--size-ratio", type=float, default=1.0,
                        help="< 1: bidisperse variant (1:1 by volume, small/large diameter)")
    parser.add_argument("--sites", type=int, default=18,
                        help="lattice sites per box side (18 = the reference scene; more "
                        "widens the box for N up to 1e5 and beyond)")
    parser.add_argument("--checkpoint", default=None,
                        help="start from this checkpoint instead of the lattice")
    parser.add_argument("--save", default=None, help="write a checkpoint after the run")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=run)
    return parser


def bed_measures(sim) -> tuple[float, float]:
    """(H_99 [m], phi_slab [-]) with the bench README definitions (``twin.analysis``);
    phi_slab is NaN for a bed too shallow for its window."""
    from ..analysis import h99, phi_slab
    from ..errors import SimulationError
    x = sim.positions
    r = sim.radii
    try:
        phi = phi_slab(x, r, sim.box.lengths, floor=sim.box.lo[2])
    except SimulationError:
        phi = float("nan")
    return h99(x[:, 2], r), phi


def _check_arguments(particles, steps, threads, warmup, size_ratio):
    import numba

    from ..errors import SimulationError

    for name, value, low in (("--particles", particles, 1), ("--steps", steps, 0),
                             ("--threads", threads, 1), ("--warmup", warmup, 0)):
        if value < low:
            raise SimulationError(f"{name} must be >= {low}, got {value}")
    if threads > numba.config.NUMBA_NUM_THREADS:
        raise SimulationError(f"--threads {threads} exceeds the {numba.config.NUMBA_NUM_THREADS}"
                              " Numba threads available")
    if not 0.0 < size_ratio <= 1.0:
        raise SimulationError(f"--size-ratio must be in (0, 1], got {size_ratio!r}")


def bench_simulation(*, particles: int = 20000, threads: int = 1, dt: float | None = None,
                     size_ratio: float = 1.0, sites: int = 18, checkpoint=None):
    """The compiled Simulation of the (bidisperse) reference scene, or of a checkpoint."""
    from ..engine import Simulation
    from ..scenes import bidisperse_reference_scene, reference_scene

    _check_arguments(particles, 0, threads, 0, size_ratio)
    if checkpoint is not None:
        return Simulation.load_checkpoint(checkpoint, threads=threads).compile()
    if dt is None:
        dt = 1e-5 * size_ratio
    if size_ratio < 1.0:
        scene = bidisperse_reference_scene(particles, size_ratio=size_ratio, dt=dt)
    else:
        scene = reference_scene(particles, dt=dt, sites=sites)
    return scene.simulation(threads=threads).compile()


def timed_run(sim, steps: int) -> dict:
    """Run ``steps`` steps of ``sim`` and time them; returns the JSON keys of one phase."""
    import time

    rebuilds = sim.n_rebuilds
    start = time.perf_counter()
    sim.run(steps)
    seconds = time.perf_counter() - start
    h, phi = bed_measures(sim)
    et, er = sim.kinetic_energy()
    return {
        "particles": sim.n, "steps": steps, "threads": sim.integration.threads,
        "dt": sim.integration.dt, "seconds": seconds,
        "particle_steps_per_second": sim.n * steps / seconds if seconds > 0 else 0.0,
        "time_s": sim.time, "h99_m": h, "phi_slab": phi,
        "kinetic_energy_j": et, "rotational_energy_j": er,
        "rebuilds": sim.n_rebuilds - rebuilds,
        "contacts": int(len(sim.contact_pairs())),
    }


def run_bench(*, particles: int = 20000, steps: int = 20000, threads: int = 1,
              dt: float | None = None, warmup: int = 0, size_ratio: float = 1.0,
              sites: int = 18, checkpoint=None, save=None) -> dict:
    """Build the scene (or load ``checkpoint``), run ``warmup`` + ``steps`` steps, time the
    latter, optionally save a checkpoint to ``save``; returns the JSON."""
    _check_arguments(particles, steps, threads, warmup, size_ratio)
    sim = bench_simulation(particles=particles, threads=threads, dt=dt, size_ratio=size_ratio,
                           sites=sites, checkpoint=checkpoint)
    sim.run(warmup)
    result = timed_run(sim, steps)
    if save is not None:
        sim.save_checkpoint(save)
    result.update({"warmup": warmup, "size_ratio": size_ratio, "sites": sites,
                   "checkpoint": None if checkpoint is None else str(checkpoint)})
    return result


def run(args) -> int:
    result = run_bench(particles=args.particles, steps=args.steps, threads=args.threads,
                       dt=args.dt, warmup=args.warmup, size_ratio=args.size_ratio,
                       sites=args.sites, checkpoint=args.checkpoint, save=args.save)
    if args.json:
        print(json.dumps({k: (None if isinstance(v, float) and v != v else v)
                          for k, v in result.items()}))
    else:
        for key, value in result.items():
            print(f"{key:26s} {value:.6g}" if isinstance(value, float)
                  else f"{key:26s} {value}")
    sys.stdout.flush()
    return 0

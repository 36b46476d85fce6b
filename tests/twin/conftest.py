"""Session-scoped tiny-scene factories for the DEM engine tests (compilation happens once:
every kernel is compiled by the first scene and cached with ``cache=True``)."""
import numpy as np
import pytest

from twin.config import Box, Integration, Material, Wall
from twin.engine import Simulation
from twin.scenes import REFERENCE_MATERIAL


@pytest.fixture(scope="session")
def benchmark_script():
    """benchmark_script(name) -> the module ``benchmarks/<name>.py`` (a script, not a
    package: loaded by path), loaded once per session."""
    import importlib.util
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "benchmarks"
    cache = {}

    def load(name):
        if name not in cache:
            spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            cache[name] = module
        return cache[name]
    return load


@pytest.fixture(scope="session")
def collision():
    """collision(case, dt=..., speed=..., restitution=...) -> result dict, memoised."""
    from twin.commands.collide import run_collision
    cache = {}

    def run(case, **kwargs):
        key = (case, tuple(sorted(kwargs.items())))
        if key not in cache:
            cache[key] = run_collision(case, **kwargs)
        return cache[key]
    return run


def gas(n=64, *, restitution=1.0, speed=0.5, box_side=0.03, seed=7, threads=1, dt=1e-6,
        friction=0.3, periodic=True):
    """A dilute gas of 3 mm beads on a jittered lattice in a periodic (or walled) cube."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(n ** (1 / 3)))
    pitch = box_side / side
    grid = (np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
            + 0.5) * pitch
    x = grid + rng.uniform(-0.2, 0.2, grid.shape) * (pitch - 0.003)
    v = rng.normal(0.0, speed, (n, 3))
    v -= v.mean(axis=0)
    w = rng.normal(0.0, 50.0, (n, 3))
    mat = Material(restitution=restitution, youngs_modulus=3e7, friction=friction)
    if periodic:
        box = Box(lo=(0, 0, 0), hi=(box_side,) * 3, periodic=(True, True, True))
    else:
        box = Box(lo=(0, 0, 0), hi=(box_side,) * 3, walls=tuple(
            Wall(axis=a, position=p, side=s, material=mat)
            for a in range(3) for p, s in ((0.0, 1), (box_side, -1))))
    return Simulation(x, np.full(n, 0.0015), materials=[mat], box=box, velocities=v,
                      angular_velocities=w, gravity=(0.0, 0.0, 0.0),
                      integration=Integration(dt=dt, threads=threads, max_speed=4 * speed))


@pytest.fixture(scope="session")
def make_gas():
    """Factory of small periodic elastic gases (see :func:`gas`)."""
    return gas


def pile(n=200, *, threads=1, seed=3, tube=None, dt=1e-5, restitution=0.5):
    """n reference beads settled under -z gravity in a small closed tube (not yet run)."""
    from twin.config import Tube
    from twin.scenes import random_packing
    tube = tube or Tube(length=0.03, side=0.018, screen=REFERENCE_MATERIAL,
                        side_wall=REFERENCE_MATERIAL, end_cap=REFERENCE_MATERIAL)
    mat = Material(restitution=restitution, youngs_modulus=3e7)
    return random_packing(box=tube, n_large=n, materials=[mat, mat], seed=seed, dt=dt,
                          threads=threads)


@pytest.fixture(scope="session")
def make_pile():
    """Factory of a small random packing in a closed tube (a Scene)."""
    return pile

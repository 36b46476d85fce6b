"""Checkpoints: every array of a run (contact histories, neighbour list, buffers, counters)
plus its configuration, in one ``.npz``; resuming gives a bitwise identical trajectory
for the same thread count (the force summation order is part of the saved state).

Gravity given as a constant or a ``(times, vectors)`` schedule is saved; a callable is not
(pass it again to :func:`load_checkpoint`).
"""
from __future__ import annotations

import io
import json
import os
from dataclasses import asdict, replace

import numpy as np

from rockrotate.io.write import write_bytes

from .config import Box, Integration, Material, Wall
from .errors import SimulationError
from .state import ParticleState

__all__ = ["save_checkpoint", "load_checkpoint"]

FORMAT = 2


def save_checkpoint(sim, path) -> os.PathLike:
    """Write ``sim`` to ``path`` (.npz) atomically; returns the path."""
    from . import __version__
    g = sim.gravity
    config = {
        "format": FORMAT, "version": __version__,
        "materials": [asdict(m) for m in sim.materials],
        "box": asdict(sim.box), "integration": asdict(sim.integration), "skin": sim.skin,
        "gravity": ("constant" if g.constant is not None else
                    "schedule" if g.times is not None else "callable"),
    }
    arrays = {f"state_{k}": v for k, v in sim.state.arrays().items()}
    arrays.update({f"engine_{k}": v for k, v in sim.engine_arrays().items()})
    if g.constant is not None:
        arrays["gravity_constant"] = g.constant
    elif g.times is not None:
        arrays["gravity_times"] = g.times
        arrays["gravity_vectors"] = g.vectors
    buffer = io.BytesIO()
    np.savez(buffer, config=np.frombuffer(json.dumps(config).encode(), dtype=np.uint8),
             **arrays)
    return write_bytes(path, buffer.getvalue())


def _box(d: dict) -> Box:
    walls = tuple(Wall(axis=w["axis"], position=w["position"], side=w["side"],
                       material=Material(**w["material"])) for w in d["walls"])
    return Box(lo=tuple(d["lo"]), hi=tuple(d["hi"]), periodic=tuple(d["periodic"]),
               walls=walls)


def load_checkpoint(path, *, gravity=None, checkpoint_dir=None, threads=None):
    """Rebuild the Simulation saved at ``path`` exactly as it was.

    Parameters
    ----------
    gravity : optional
        Required if the run used a callable g(t); otherwise overrides the saved one.
    threads : int, optional
        Continue with another thread count (the trajectory is then no longer bitwise
        the one of the original thread count).
    """
    from .engine import Simulation
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise SimulationError(f"{path}: not a twin checkpoint ({error})") from None
    with data:
        if "config" not in data:
            raise SimulationError(f"{path}: not a twin checkpoint (no config)")
        config = json.loads(bytes(data["config"]).decode())
        if config.get("format") != FORMAT:
            raise SimulationError(f"{path}: checkpoint format {config.get('format')!r}, "
                                  f"expected {FORMAT}")
        arrays = {k: data[k] for k in data.files}
    if gravity is None:
        if config["gravity"] == "constant":
            gravity = arrays["gravity_constant"]
        elif config["gravity"] == "schedule":
            gravity = (arrays["gravity_times"], arrays["gravity_vectors"])
        else:
            raise SimulationError(f"{path}: the run used a gravity callable; pass gravity=...")
    state = ParticleState(**{name: np.ascontiguousarray(arrays[f"state_{name}"])
                             for name in ParticleState.__dataclass_fields__})
    integration = Integration(**config["integration"])
    same_threads = threads is None or threads == integration.threads
    if not same_threads:
        integration = replace(integration, threads=threads)
    sim = Simulation.__new__(Simulation)
    sim._configure(state, [Material(**m) for m in config["materials"]], _box(config["box"]),
                   integration, config["skin"], gravity, checkpoint_dir)
    sim._nbr_start[:] = arrays["engine_nbr_start"]
    sim._nbr_list = np.ascontiguousarray(arrays["engine_nbr_list"])
    sim._nbr_slot = np.ascontiguousarray(arrays["engine_nbr_slot"])
    if same_threads:
        sim._chunk_bounds[:] = arrays["engine_chunk_bounds"]
    else:
        from .kernels.cells import balance_chunks
        balance_chunks(sim._nbr_start, sim._nbr_list, sim._chunk_bounds)
    sim._xref[:] = arrays["engine_xref"]
    sim.step, sim.n_rebuilds = (int(v) for v in arrays["engine_counters"])
    sim.time = float(arrays["engine_time"][0])
    sim.dt_limit = None
    return sim

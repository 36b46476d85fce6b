"""Trajectory output that OVITO and ParaView read: LAMMPS text dumps and legacy VTK.

LAMMPS dump: ``ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz radius`` with
%.15g numbers (bench README pitfall 11), type = species + 1, id = input index + 1; one
file may hold many frames (:class:`DumpWriter` appends, frames then renamed atomically).
Legacy VTK: an ASCII POLYDATA of the bead centres with point data radius, species,
velocity and angular_velocity (ParaView: Glyph by ``radius`` with scale factor 2).
"""
from __future__ import annotations

import os

import numpy as np

from rockrotate.io.write import write_text

__all__ = ["dump_frame", "write_dump", "write_vtk", "DumpWriter"]

_COLUMNS = "id type x y z vx vy vz omegax omegay omegaz radius"


def dump_frame(sim) -> str:
    """One LAMMPS dump frame of ``sim`` as text."""
    x, v, w = sim.positions, sim.velocities, sim.angular_velocities
    r, s = sim.radii, sim.species
    lo, hi = sim.box.lo, sim.box.hi
    bounds = " ".join("pp" if p else "ff" for p in sim.box.periodic)
    lines = [f"ITEM: TIMESTEP\n{sim.step}\nITEM: NUMBER OF ATOMS\n{sim.n}\n",
             f"ITEM: BOX BOUNDS {bounds}\n"]
    lines += [f"{lo[a]:.15g} {hi[a]:.15g}\n" for a in range(3)]
    lines.append(f"ITEM: ATOMS {_COLUMNS}\n")
    table = np.column_stack([x, v, w, r])
    for i in range(sim.n):
        lines.append(f"{i + 1} {int(s[i]) + 1} " + " ".join(f"{q:.15g}" for q in table[i])
                     + "\n")
    return "".join(lines)


def write_dump(path, sim) -> os.PathLike:
    """Write one frame to ``path`` atomically."""
    return write_text(path, dump_frame(sim))


class DumpWriter:
    """Collect frames of a run and write them as one multi-frame LAMMPS dump.

    Use as ``sim.run(n, callback=DumpWriter(path), every=k)``; call ``close()`` (or use it
    as a context manager) to write the file atomically.
    """

    def __init__(self, path):
        self.path = path
        self.frames: list[str] = []

    def __call__(self, sim) -> None:
        self.frames.append(dump_frame(sim))

    def close(self) -> os.PathLike:
        return write_text(self.path, "".join(self.frames))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_vtk(path, sim) -> os.PathLike:
    """Write the beads of ``sim`` as a legacy ASCII VTK POLYDATA file."""
    x, v, w = sim.positions, sim.velocities, sim.angular_velocities
    n = sim.n
    out = ["# vtk DataFile Version 3.0\n", f"twin step {sim.step} t={sim.time:.9g} s\n",
           "ASCII\nDATASET POLYDATA\n", f"POINTS {n} double\n"]
    out += [f"{p[0]:.15g} {p[1]:.15g} {p[2]:.15g}\n" for p in x]
    out.append(f"VERTICES {n} {2 * n}\n")
    out += [f"1 {i}\n" for i in range(n)]
    out.append(f"POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n")
    out += [f"{q:.15g}\n" for q in sim.radii]
    out.append("SCALARS species int 1\nLOOKUP_TABLE default\n")
    out += [f"{int(q)}\n" for q in sim.species]
    for name, arr in (("velocity", v), ("angular_velocity", w)):
        out.append(f"VECTORS {name} double\n")
        out += [f"{p[0]:.15g} {p[1]:.15g} {p[2]:.15g}\n" for p in arr]
    return write_text(path, "".join(out))

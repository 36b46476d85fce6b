"""Particle state as a structure of arrays, with fixed-capacity contact-history slots.

Every array is C-contiguous; vectors are float64 of shape (N, 3). The engine may reorder
beads into cell order for cache locality: ``ids[i]`` is always the original (input) index
of the bead stored in row ``i``, and :class:`twin.engine.Simulation` returns arrays in the
original order.

Pair history lives in the row of the LOWER current index of the pair: ``partner[i, k] = j``
(j > i, -1 for a free slot) and ``shear[i, k]`` is the tangential spring xi of the pair
as seen from bead i [m]. Wall history: ``wall_shear[i, w]`` for wall w.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ParticleState"]


@dataclass(slots=True, kw_only=True)
class ParticleState:
    """The dynamic and static per-bead arrays of a DEM run (SI units).

    Attributes
    ----------
    positions, velocities, angular_velocities : ndarray of shape (N, 3), float64
        x [m], v [m/s], omega [rad/s].
    forces, torques : ndarray of shape (N, 3), float64
        Last computed force [N] and torque [N m] (velocity Verlet needs them).
    radii, mass, inv_mass, inv_inertia : ndarray of shape (N,), float64
        R [m], m [kg], 1/m (0 for frozen beads) [1/kg], 1/I [1/(kg m^2)].
    species : ndarray of shape (N,), int64
        Index into the engine's material list.
    ids : ndarray of shape (N,), int64
        Original index of the bead in each row.
    partner : ndarray of shape (N, K), int64
        Pair-history slots (-1 free).
    shear : ndarray of shape (N, K, 3), float64
        Tangential spring of each slot [m].
    wall_shear : ndarray of shape (N, W, 3), float64
        Tangential spring against each wall [m].
    """

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    angular_velocities: NDArray[np.float64]
    forces: NDArray[np.float64]
    torques: NDArray[np.float64]
    radii: NDArray[np.float64]
    mass: NDArray[np.float64]
    inv_mass: NDArray[np.float64]
    inv_inertia: NDArray[np.float64]
    species: NDArray[np.int64]
    ids: NDArray[np.int64]
    partner: NDArray[np.int64]
    shear: NDArray[np.float64]
    wall_shear: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of beads."""
        return self.positions.shape[0]

    @classmethod
    def create(cls, positions, radii, densities, *, velocities=None, angular_velocities=None,
               species=None, frozen=None, max_contacts: int, n_walls: int) -> "ParticleState":
        """Allocate a state from per-bead inputs (copied, never modified).

        Parameters
        ----------
        positions : array_like of shape (N, 3) [m]
        radii : array_like of shape (N,) [m]
        densities : array_like of shape (N,) [kg m^-3]
        velocities, angular_velocities : array_like of shape (N, 3), optional [m/s], [rad/s]
        species : array_like of shape (N,), int, optional
        frozen : array_like of shape (N,), bool, optional
            Frozen beads never move (wall roughness); they have infinite mass.
        max_contacts : int
            K, history slots per bead.
        n_walls : int
            Number of walls W.
        """
        x = np.array(positions, dtype=np.float64, order="C", copy=True)
        n = x.shape[0]
        r = np.array(radii, dtype=np.float64, copy=True).reshape(n)
        rho = np.broadcast_to(np.asarray(densities, dtype=np.float64), (n,))
        mass = rho * (4.0 / 3.0) * np.pi * r ** 3
        frozen = np.zeros(n, bool) if frozen is None else np.asarray(frozen, bool).reshape(n)
        inv_mass = np.where(frozen, 0.0, 1.0 / mass)
        inv_inertia = np.where(frozen, 0.0, 1.0 / (0.4 * mass * r * r))

        def vec(a):
            if a is None:
                return np.zeros((n, 3))
            return np.array(a, dtype=np.float64, order="C", copy=True).reshape(n, 3)

        v = vec(velocities)
        w = vec(angular_velocities)
        v[frozen] = 0.0
        w[frozen] = 0.0
        return cls(
            positions=x, velocities=v, angular_velocities=w,
            forces=np.zeros((n, 3)), torques=np.zeros((n, 3)),
            radii=np.ascontiguousarray(r), mass=np.ascontiguousarray(mass),
            inv_mass=np.ascontiguousarray(inv_mass), inv_inertia=np.ascontiguousarray(inv_inertia),
            species=np.zeros(n, np.int64) if species is None
            else np.array(species, dtype=np.int64, copy=True).reshape(n),
            ids=np.arange(n, dtype=np.int64),
            partner=np.full((n, max_contacts), -1, dtype=np.int64),
            shear=np.zeros((n, max_contacts, 3)),
            wall_shear=np.zeros((n, max(n_walls, 1), 3)),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays by field name (for checkpoints)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

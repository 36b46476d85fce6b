"""Configuration of the DEM engine: materials, integration settings and the container.

All values are SI (metres, seconds, pascals, kilograms). The dataclasses are frozen,
slotted and keyword-only; use ``dataclasses.replace`` for sweeps and ``asdict`` for
provenance. Kernels never see these objects: :mod:`twin.engine` turns them into arrays.

The tube frame (see the team brief): x along the tube axis, x in [0, L]; side walls
(transparent, the cameras look through them) at y = +-side/2; screen-cloth (rough) walls at
z = +-side/2; gravity is -z with the tube level and unturned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import check as _check

__all__ = ["Material", "Integration", "Wall", "Box", "Tube"]


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True, slots=True, kw_only=True)
class Material:
    """Elastic and frictional properties of a bead or wall material.

    Defaults are the paper's Table II; it gives no restitution, so that field has no default.

    Attributes
    ----------
    restitution : float
        Normal coefficient of restitution e [-], in (0, 1]. Enters the LIGGGHTS damping
        beta = ln e / sqrt(ln^2 e + pi^2) (bench README).
    youngs_modulus : float
        E [Pa].
    poisson_ratio : float
        nu [-], in [0, 0.5).
    density : float
        rho [kg m^-3].
    friction : float
        Coulomb coefficient mu [-], >= 0.
    rolling_friction : float
        Constant-directional-torque rolling resistance coefficient mu_r [-] (LIGGGHTS
        ``rolling_friction cdt``); 0 (the default) switches it off.
    """

    restitution: float
    youngs_modulus: float = 0.03e9
    poisson_ratio: float = 0.33
    density: float = 1000.0
    friction: float = 0.30
    rolling_friction: float = 0.0

    def __post_init__(self):
        _check("restitution", self.restitution,
               _finite(self.restitution) and 0.0 < self.restitution <= 1.0, "in (0, 1]")
        _check("youngs_modulus", self.youngs_modulus,
               _finite(self.youngs_modulus) and self.youngs_modulus > 0.0, "> 0 Pa")
        _check("poisson_ratio", self.poisson_ratio,
               _finite(self.poisson_ratio) and 0.0 <= self.poisson_ratio < 0.5, "in [0, 0.5)")
        _check("density", self.density, _finite(self.density) and self.density > 0.0,
               "> 0 kg/m^3")
        _check("friction", self.friction, _finite(self.friction) and self.friction >= 0.0,
               ">= 0")
        _check("rolling_friction", self.rolling_friction,
               _finite(self.rolling_friction) and self.rolling_friction >= 0.0, ">= 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class Integration:
    """Numerical settings of a run.

    Attributes
    ----------
    dt : float
        Time step [s].
    skin : float
        Verlet skin [m]; the list is rebuilt once a bead has moved more than skin/2.
        ``None`` means 0.1 of the largest diameter (the reference scene's 0.3 mm).
    max_contacts : int or None
        Contact-history slots per bead, K. ``None`` derives it from the size ratio.
    max_overlap_fraction : float
        Guard: an overlap above this fraction of the smaller radius stops the run [-].
    rayleigh_fraction : float
        Largest accepted dt as a fraction of the Rayleigh time [-]. LIGGGHTS warns above
        0.2; the reference scene runs at 0.2097, so the default refuses only above 0.25.
    hertz_fraction : float
        Largest accepted dt as a fraction of the Hertz contact time at ``max_speed`` [-].
    max_speed : float
        Impact speed used for the Hertz-time check [m/s] (LIGGGHTS ``vmax``).
    allow_unsafe_dt : bool
        Explicit override: accept a dt above the limits.
    threads : int
        Numba threads; results are bitwise reproducible for a fixed thread count.
    resort_every : int
        Re-sort beads into cell order every this many list rebuilds (0: never).
    clip_attraction : bool
        Clip the attractive end-of-contact normal force at 0 (LIGGGHTS ``limitForce``;
        off by default, as in LIGGGHTS).
    """

    dt: float
    skin: float | None = None
    max_contacts: int | None = None
    max_overlap_fraction: float = 0.2
    rayleigh_fraction: float = 0.25
    hertz_fraction: float = 0.2
    max_speed: float = 1.0
    allow_unsafe_dt: bool = False
    threads: int = 1
    resort_every: int = 20
    clip_attraction: bool = False

    def __post_init__(self):
        _check("dt", self.dt, _finite(self.dt) and self.dt > 0.0, "> 0 s")
        if self.skin is not None:
            _check("skin", self.skin, _finite(self.skin) and self.skin > 0.0, "> 0 m")
        if self.max_contacts is not None:
            _check("max_contacts", self.max_contacts,
                   isinstance(self.max_contacts, int) and self.max_contacts >= 1, "an int >= 1")
        _check("max_overlap_fraction", self.max_overlap_fraction,
               _finite(self.max_overlap_fraction) and 0.0 < self.max_overlap_fraction < 1.0,
               "in (0, 1)")
        for name in ("rayleigh_fraction", "hertz_fraction", "max_speed"):
            value = getattr(self, name)
            _check(name, value, _finite(value) and value > 0.0, "> 0")
        _check("threads", self.threads, isinstance(self.threads, int) and self.threads >= 1,
               "an int >= 1")
        _check("resort_every", self.resort_every,
               isinstance(self.resort_every, int) and self.resort_every >= 0, "an int >= 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class Wall:
    """A flat wall perpendicular to a coordinate axis.

    Attributes
    ----------
    axis : int
        0, 1 or 2 (x, y, z).
    position : float
        Coordinate of the plane [m].
    side : int
        +1 if the beads live at coordinates above ``position``, -1 if below.
    material : Material
        The wall's material (its restitution and friction are the bead-wall values).
    """

    axis: int
    position: float
    side: int
    material: Material

    def __post_init__(self):
        _check("wall axis", self.axis, self.axis in (0, 1, 2), "0, 1 or 2")
        _check("wall position", self.position, _finite(self.position), "finite")
        _check("wall side", self.side, self.side in (-1, 1), "+1 or -1")
        _check("wall material", self.material, isinstance(self.material, Material), "a Material")


@dataclass(frozen=True, slots=True, kw_only=True)
class Box:
    """An axis-aligned simulation domain with optional periodic axes and flat walls.

    Attributes
    ----------
    lo, hi : tuple of 3 float
        Domain corners [m]. On a periodic axis the period is ``hi - lo``; on the others a
        bead centre outside [lo, hi] stops the run ("bead outside the tube").
    periodic : tuple of 3 bool
        Periodic axes.
    walls : tuple of Wall
        Flat walls; none may lie on a periodic axis.
    """

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    periodic: tuple[bool, bool, bool] = (False, False, False)
    walls: tuple[Wall, ...] = ()

    def __post_init__(self):
        _check("box lo", self.lo, len(self.lo) == 3 and all(map(_finite, self.lo)), "3 finite")
        _check("box hi", self.hi, len(self.hi) == 3 and all(map(_finite, self.hi)), "3 finite")
        _check("box hi", self.hi, all(h > l for l, h in zip(self.lo, self.hi)), "> lo")
        _check("periodic", self.periodic, len(self.periodic) == 3, "3 booleans")
        for wall in self.walls:
            _check("wall axis", wall.axis, not self.periodic[wall.axis], "a non-periodic axis")

    @property
    def lengths(self) -> tuple[float, float, float]:
        """Edge lengths hi - lo [m]."""
        return tuple(h - l for l, h in zip(self.lo, self.hi))


def _smooth_wall() -> Material:
    return Material(restitution=0.5, friction=0.3)


def _screen_cloth() -> Material:
    return Material(restitution=0.5, friction=0.6)


@dataclass(frozen=True, slots=True, kw_only=True)
class Tube:
    """The closed square tube of the experiment, in the tube frame.

    Attributes
    ----------
    length : float
        L [m]; x in [0, L].
    side : float
        Inner side [m]; y and z in [-side/2, side/2].
    screen : Material
        Rough top/bottom walls z = +-side/2 (screen cloth).
    side_wall : Material
        Smooth transparent walls y = +-side/2.
    end_cap : Material
        End caps x = 0 and x = L.
    periodic : tuple of 3 bool
        Periodic axes (their walls are dropped), e.g. (True, False, False) for a slice.
    """

    length: float
    side: float
    screen: Material = field(default_factory=_screen_cloth)
    side_wall: Material = field(default_factory=_smooth_wall)
    end_cap: Material = field(default_factory=_smooth_wall)
    periodic: tuple[bool, bool, bool] = (False, False, False)

    def __post_init__(self):
        _check("length", self.length, _finite(self.length) and self.length > 0.0, "> 0 m")
        _check("side", self.side, _finite(self.side) and self.side > 0.0, "> 0 m")

    @classmethod
    def from_cm(cls, *, length_cm: float, side_cm: float, **kwargs) -> "Tube":
        """Tube from user units [cm]."""
        from .units import CM
        return cls(length=length_cm * CM, side=side_cm * CM, **kwargs)

    def to_box(self) -> Box:
        """The Box with the tube's walls (none on periodic axes)."""
        h = 0.5 * self.side
        walls = []
        materials = (self.end_cap, self.side_wall, self.screen)
        lo = (0.0, -h, -h)
        hi = (self.length, h, h)
        for axis in range(3):
            if self.periodic[axis]:
                continue
            walls.append(Wall(axis=axis, position=lo[axis], side=1, material=materials[axis]))
            walls.append(Wall(axis=axis, position=hi[axis], side=-1, material=materials[axis]))
        return Box(lo=lo, hi=hi, periodic=tuple(bool(p) for p in self.periodic),
                   walls=tuple(walls))

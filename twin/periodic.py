"""The periodic rung: the paper's own DEM (Fig. 1b), a short periodic slice of the tube.

Scene
-----
A slice of the tube ``x in [0, slice_length)``, periodic along ``x`` (no end caps), with the two
transparent side walls ``y = +-side/2`` and the two screen-cloth walls ``z = +-side/2`` of
:class:`twin.config.Tube` (the screen cloth is rough through its higher friction, 0.6 against
0.3 for the side walls; no frozen beads, so the slice stays mirror-symmetric, see the turn
below). The beads are the bidisperse mixture at the spec's volume concentration (1:1 by default):
the counts fill ``fill`` of the tube height at ``solid_fraction``. They are placed by seeded
random sequential addition at 0.85 of their radii in a loose bed 1.3 times that deep, pushed
apart to full size, and settled in the level tube (g = -z) for ``settle_time``: the bed drops by
a few mm only, so it starts mixed (a bed rained in from a dilute gas starts sieved, small beads
at the bottom). Material: :class:`twin.config.Material` with an explicit restitution and an
explicitly softened Young's modulus (default 3 MPa, ten times softer than Table II's 30 MPa: the
time step grows as E^-1/2, about 3x; what softening costs is for the benchmarks to measure).

Legs
----
One leg per rock of :mod:`twin.protocol`: gravity is the protocol's vector at the end of that rock,
``g = |g| (sin a, cos a sin psi, -cos a cos psi)``; between legs the streamwise component reverses
(right- then left-leaning), and in the rock_rotate trial the 180 degree turn maps
``(g_y, g_z) -> (-g_y, -g_z)``. The material behaves like a solid during the experiment's turn
(the paper's premise): it turns with the tube, so in the tube's frame it does not move while
gravity turns. Gravity then points away from the screen cloth the bed lies on: the bed falls
across the empty part of the tube (a few mm at the default ``fill``) onto the other screen
cloth and lands there with its former free surface down -- the inversion the protocol is for
(:func:`land`: the bed is moved across as a slab, since wedged between the side walls it would
crumble rather than fall, then settles for ``land_time`` under the next leg's gravity less its
streamwise component). Rotating the bed with gravity instead, ``(y, z) -> (-y, -z)`` of
positions and gravity together, would be a rigid rotation of the whole system, i.e. no change
relative to gravity: rock_rotate would be the control trial seen in a mirror (the first
version of this rung did that; its rock_rotate trial sieved like the control at every length
and angle). After its flow time a leg's bed comes to
rest (velocities zeroed, then ``rest_time`` under the leg's gravity less its streamwise
component, which packs the dilated flowing layer as the stopped flow of the experiment is
packed); it is photographed then, and the next leg starts from it at rest, in a fresh engine run
(contact histories restart at zero).

A leg lasts ``t_f = L / U_bar``, with ``U_bar`` measured from the slice itself: the mean
streamwise (downhill) velocity of the flowing bed during the leg, mass-weighted (the speed of
its centre of mass, i.e. the depth-averaged velocity of the paper's t_f = L/U), sampled every
``sample_interval`` and integrated (trapezoid rule) into the distance the bed has travelled
since the leg started. The leg ends at the first sample at which that distance reaches ``L``;
then ``U_bar = distance / time`` and ``t_f = L / U_bar`` is the leg's duration less the last
sample's overshoot. The bed accelerates from rest, so U_bar includes the start-up of the flow
(the slice at 30 degrees need not reach a steady flow within a leg, and with the default
walls it does not: it is still accelerating when the leg ends, ``end_speed`` 1.1-1.9 ``U_bar``
in the 3/5 mm, 46 cm run, 2 for a uniform acceleration, 1 for a steady flow; truth.csv records
it per leg). A bed that comes to rest before it has travelled ``L`` (below its angle of
repose: the 3/5 mm bed at 24 degrees flows 4 cm and stops) ends the leg as soon as its kinetic
energy per unit mass falls below ``stop_kinetic_energy`` (the protocol's settle criterion), at
least ``stop_min_time`` into the leg; the leg is flagged ``stopped``. A bed that does neither
within ``max_leg_time`` ends the leg there and the leg is flagged ``capped``.

Photographs
-----------
After each leg the camera-facing wall (the protocol's ``facing_wall``) is photographed with
:func:`twin.render.render`: the periodic slice repeated along ``x`` to the tube length ``L`` (what
the periodic model says the tube looks like), so that photographs, label images and the grid of
cells are those of the other rungs and of ``rockrotate analyze``. The copies are identical, so the
cells along the tube are not independent samples: the slice's length sets the noise of I_s.
Rows are keyed (trial, side, step) as rockrotate numbers them.
"""
from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import SimulationError
from .errors import check as _check

__all__ = ["PeriodicConfig", "PeriodicSlice", "LegResult", "build_slice", "legs",
           "run_leg", "run_trial", "land", "tile", "periodic_experiment", "near_base_fraction"]




@dataclass(frozen=True, slots=True, kw_only=True)
class PeriodicConfig:
    """DEM settings of the periodic rung (SI).

    Attributes
    ----------
    slice_length : float
        Length of the periodic slice along x [m] (>= 3 x (large diameter + skin)).
    youngs_modulus : float
        Bead (and wall) E [Pa]: softened on purpose (Table II: 3e7 Pa).
    restitution : float
        Normal coefficient of restitution of beads and walls [-].
    fill : float
        Settled bed depth as a fraction of the tube's side [-], in (0, 1): 0.8 makes the bed
        as deep as the tube allows (1.4 of the 1.8 cm flow height) while leaving room for the
        flowing layer to dilate.
    solid_fraction : float
        Solid fraction assumed for the settled bed when counting beads [-].
    threads : int
        Engine threads (1: the serial kernels, fastest for a few hundred beads).
    dt_fraction : float
        Time step as a fraction of the engine's stability limit [-].
    max_speed : float
        Impact speed for the engine's Hertz-time check [m/s].
    settle_time : float
        Settling of the fresh packing in the level tube [s].
    sample_interval : float
        Simulated time between U_bar samples [s].
    max_leg_time : float
        Cap on one leg [s] (a bed that does not travel L by then is flagged).
    stop_kinetic_energy : float
        A leg whose bed has come to rest, kinetic energy per unit bead mass below this
        [J kg^-1] (the protocol's settle criterion, 1e-6: rms speed 1.4 mm/s), ends there,
        flagged ``stopped``, before the bed has travelled L.
    stop_min_time : float
        Do not test for a stopped bed before this long into the leg [s] (it starts at rest).
    land_time : float
        After a turn, the bed, moved across the tube onto the other screen cloth, settles there
        for this long before the leg starts [s].
    rest_time : float
        After a leg, the bed comes to rest: velocities zeroed, then this long under the leg's
        gravity without its streamwise component, so that it is photographed packed and at
        rest rather than as the dilated flowing layer [s]; 0 skips it.
    """

    slice_length: float = 0.06
    youngs_modulus: float = 3e6
    restitution: float = 0.5
    fill: float = 0.8
    solid_fraction: float = 0.58
    threads: int = 1
    dt_fraction: float = 0.5
    max_speed: float = 2.0
    settle_time: float = 0.25
    sample_interval: float = 2e-3
    max_leg_time: float = 60.0
    rest_time: float = 0.05
    stop_kinetic_energy: float = 1e-6
    stop_min_time: float = 0.2
    land_time: float = 0.1

    def __post_init__(self):
        for name in ("slice_length", "youngs_modulus", "settle_time", "sample_interval",
                     "max_leg_time", "max_speed", "stop_kinetic_energy", "land_time"):
            value = getattr(self, name)
            _check(name, value, isinstance(value, (int, float)) and math.isfinite(value)
                   and value > 0, "a number > 0")
        _check("restitution", self.restitution, 0 < self.restitution <= 1, "in (0, 1]")
        _check("fill", self.fill, 0 < self.fill < 1, "in (0, 1)")
        _check("solid_fraction", self.solid_fraction, 0 < self.solid_fraction < 0.75,
               "in (0, 0.75)")
        _check("rest_time", self.rest_time, isinstance(self.rest_time, (int, float))
               and math.isfinite(self.rest_time) and self.rest_time >= 0, "a number >= 0 s")
        _check("stop_min_time", self.stop_min_time, isinstance(self.stop_min_time, (int, float))
               and 0 <= self.stop_min_time <= self.max_leg_time, "in [0, max_leg_time] s")
        _check("dt_fraction", self.dt_fraction, 0 < self.dt_fraction <= 1, "in (0, 1]")
        _check("threads", self.threads, isinstance(self.threads, int) and self.threads >= 1,
               "an integer >= 1")


@dataclass
class PeriodicSlice:
    """The settled slice: what every leg of both trials starts from.

    Attributes
    ----------
    positions : ndarray (N, 3) [m]; radii : ndarray (N,) [m]; species : ndarray (N,) int
    (0 small = colour A, 1 large); materials : list of Material; tube : Tube (periodic x);
    integration : Integration; length : float, the tube length L [m] a leg's bed travels.
    """

    positions: np.ndarray
    radii: np.ndarray
    species: np.ndarray
    materials: list
    tube: object
    integration: object
    length: float

    def simulation(self, positions, gravity):
        """A fresh engine run of the slice from rest at ``positions`` under ``gravity``."""
        from .engine import Simulation

        return Simulation(positions, self.radii, materials=self.materials, box=self.tube,
                          species=self.species, integration=self.integration,
                          gravity=tuple(float(g) for g in gravity))


_LOOSE = 1.3  # initial bed depth over the settled one [-]
_SHRINK = 0.85  # radii of the random sequential addition over the real ones [-]


def bead_counts(*, small_diameter, large_diameter, concentration, volume) -> tuple[int, int]:
    """(n_small, n_large) whose solid volume is ``volume`` [m^3] at the volume concentration."""
    v_small = math.pi / 6 * small_diameter ** 3
    v_large = math.pi / 6 * large_diameter ** 3
    n_small = max(1, int(round(concentration * volume / v_small)))
    n_large = max(1, int(round((1 - concentration) * volume / v_large)))
    return n_small, n_large


def place_beads(radii, lo, hi, *, periodic_length, rng, attempts: int = 4000) -> np.ndarray:
    """Seeded random sequential addition of the beads ``radii`` (placed in the given order).

    Centres stay ``r`` inside the walls in y and z; x is periodic with period
    ``periodic_length`` [m] (minimum-image distances). Raises SimulationError if a bead finds
    no free place in ``attempts`` tries.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n = len(radii)
    out = np.zeros((n, 3))
    for i, r in enumerate(radii):
        for _ in range(max(1, attempts // 200)):
            cand = lo + r + rng.random((200, 3)) * (hi - lo - 2 * r)
            cand[:, 0] = lo[0] + rng.random(200) * periodic_length
            if i == 0:
                out[0] = cand[0]
                break
            d = cand[:, None, :] - out[None, :i, :]
            d[..., 0] -= periodic_length * np.round(d[..., 0] / periodic_length)
            ok = np.all(np.einsum("kij,kij->ki", d, d) >= (r + radii[:i]) ** 2 * 1.0001, axis=1)
            if ok.any():
                out[i] = cand[int(np.argmax(ok))]
                break
        else:
            raise SimulationError(f"slice packing: bead {i} of {n} finds no free place; lower "
                                  "fill or solid_fraction, or lengthen the slice")
    return out


def relax_overlaps(positions, radii, lo, hi, *, periodic_length, iterations: int = 400,
                   tolerance: float = 0.002) -> np.ndarray:
    """Push overlapping beads apart (and inside the y, z walls) until every overlap is below
    ``tolerance`` of the smallest radius (a new array; x periodic). Raises SimulationError if
    ``iterations`` are not enough."""
    x = np.array(positions, dtype=float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    reach = radii[:, None] + radii[None, :]
    np.fill_diagonal(reach, 0.0)
    worst = np.inf
    for _ in range(iterations):
        d = x[:, None, :] - x[None, :, :]
        d[..., 0] -= periodic_length * np.round(d[..., 0] / periodic_length)
        dist = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
        np.fill_diagonal(dist, 1.0)
        overlap = np.maximum(reach - dist, 0.0)
        worst = overlap.max() / radii.min()
        if worst < tolerance:
            return x
        x += 0.55 * np.einsum("ij,ijk->ik", overlap / dist, d)
        x[:, 1:] = np.clip(x[:, 1:], lo[1:] + radii[:, None], hi[1:] - radii[:, None])
    raise SimulationError(f"slice packing: overlaps still {worst:.3g} of the small radius "
                          f"after {iterations} iterations; lower fill or solid_fraction")


def slice_materials(config: PeriodicConfig, side: float):
    """(bead Material, slice Tube): the config's restitution and E for beads and walls, the
    Tube's wall frictions (screen cloth 0.6, side walls 0.3), x periodic; side [m]."""
    from dataclasses import replace

    from .config import Material, Tube

    bead = Material(restitution=config.restitution, youngs_modulus=config.youngs_modulus)
    walls = Tube(length=config.slice_length, side=side)
    same = dict(restitution=config.restitution, youngs_modulus=config.youngs_modulus)
    tube = Tube(length=config.slice_length, side=side, periodic=(True, False, False),
                screen=replace(walls.screen, **same), side_wall=replace(walls.side_wall, **same))
    return bead, tube


def build_slice(*, small_diameter: float, large_diameter: float, side: float, length: float,
                concentration: float = 0.5, config: PeriodicConfig = PeriodicConfig(),
                seed: int = 1) -> PeriodicSlice:
    """The periodic slice of a tube of ``side`` and length ``length`` [m], packed and settled.

    Species 0 = small beads (colour A), 1 = large (colour B); seeded.
    """
    from .config import Integration
    from .protocol import STANDARD_GRAVITY
    from .timestep import time_step_limit

    _check("small_diameter", small_diameter, 0 < small_diameter < large_diameter,
           f"in (0, large_diameter = {large_diameter})")
    _check("side", side, side > 2 * large_diameter, f"> 2 large diameters ({2 * large_diameter})")
    _check("length", length, length > 0, "> 0 m")
    bead, tube = slice_materials(config, side)
    volume = config.solid_fraction * config.slice_length * side * config.fill * side
    n_small, n_large = bead_counts(small_diameter=small_diameter, large_diameter=large_diameter,
                                   concentration=concentration, volume=volume)
    rng = np.random.default_rng(seed)
    species = np.r_[np.ones(n_large, np.int64), np.zeros(n_small, np.int64)]
    radii = np.where(species == 1, 0.5 * large_diameter, 0.5 * small_diameter)
    h = 0.5 * side
    # A loose bed only LOOSE x the settled depth deep, placed at SHRINK of the radii and
    # relaxed to full size: it settles by a few mm, so few small beads percolate while it
    # settles (a bed rained in from a dilute gas starts sieved, not mixed).
    lo = (0.0, -h, -h)
    hi = (config.slice_length, h, -h + min(1.0, _LOOSE * config.fill) * side)
    positions = place_beads(_SHRINK * radii, lo, hi, periodic_length=config.slice_length,
                            rng=rng)
    positions = relax_overlaps(positions, radii, lo, (hi[0], h, h),
                               periodic_length=config.slice_length)
    order = rng.permutation(radii.size)  # no large-first ordering in the engine's input
    positions, radii, species = positions[order], radii[order], species[order]
    materials = [bead, bead]
    probe = Integration(dt=1.0, max_speed=config.max_speed)
    dt = config.dt_fraction * time_step_limit([0.5 * small_diameter, 0.5 * large_diameter],
                                              materials, probe)[0]
    integration = Integration(dt=dt, max_speed=config.max_speed, threads=config.threads)
    piece = PeriodicSlice(positions=positions, radii=radii, species=species,
                          materials=materials, tube=tube, integration=integration,
                          length=float(length))
    sim = piece.simulation(positions, (0.0, 0.0, -STANDARD_GRAVITY))
    sim.run(int(math.ceil(config.settle_time / dt)))
    piece.positions = sim.positions
    return piece


@dataclass(frozen=True)
class LegResult:
    """One leg: the bed at its end, how long it flowed and how fast.

    Attributes
    ----------
    positions : ndarray (N, 3) [m] (x wrapped into the slice), at rest after the leg
    duration : float, the leg's simulated flow time (without the rest) [s]
    mean_speed : float, U_bar [m/s]
    end_speed : float, the bed's downhill speed at the leg's last sample [m/s]: 2 U_bar for a
    bed accelerating uniformly from rest, U_bar for one that flows steadily from the start
    travelled : float, distance the bed's centre of mass moved downhill [m]
    capped : bool, the leg hit ``max_leg_time`` before the bed travelled L
    stopped : bool, the bed came to rest before it travelled L (the leg ended there)
    steps : int, engine steps (flow and rest)
    """

    positions: np.ndarray
    duration: float
    mean_speed: float
    end_speed: float
    travelled: float
    capped: bool
    stopped: bool
    steps: int


def run_leg(piece: PeriodicSlice, positions, gravity, config: PeriodicConfig) -> LegResult:
    """Run one leg from rest until the bed has travelled L downhill (see the module notes)."""
    gravity = np.asarray(gravity, float)
    downhill = 1.0 if gravity[0] >= 0 else -1.0
    _check("gravity x component", gravity[0], gravity[0] != 0.0, "non-zero (a tilted slice)")
    sim = piece.simulation(positions, gravity)
    dt = piece.integration.dt
    k = max(1, int(round(config.sample_interval / dt)))
    mass = piece.radii ** 3
    total_mass = float(np.sum(sim.state.mass))
    mass = mass / mass.sum()
    travelled, speed_before, capped, stopped = 0.0, 0.0, False, False
    while True:
        sim.run(k)
        speed = downhill * float(mass @ sim.velocities[:, 0])
        travelled += 0.5 * (speed_before + speed) * k * dt
        speed_before = speed
        if travelled >= piece.length:
            break
        if sim.time >= config.max_leg_time:
            capped = True
            break
        if (sim.time >= config.stop_min_time and float(sum(sim.kinetic_energy())) / total_mass
                < config.stop_kinetic_energy):
            stopped = True
            break
    if travelled <= 0:
        raise SimulationError(f"periodic leg: the bed did not move downhill in {sim.time:.3g} s "
                              f"(g = {gravity.tolist()})")
    positions, steps = sim.positions, sim.step
    if config.rest_time > 0:
        rest = piece.simulation(positions, (0.0, gravity[1], gravity[2]))
        rest.run(int(math.ceil(config.rest_time / dt)))
        positions, steps = rest.positions, steps + rest.step
    return LegResult(positions=positions, duration=sim.time,
                     mean_speed=travelled / sim.time, end_speed=speed_before,
                     travelled=travelled, capped=capped, stopped=stopped, steps=steps)


def legs(trial: str, rocks: int, protocol=None) -> list[dict]:
    """The legs of a trial: per rock its gravity [m/s^2], whether the bed is turned before it,
    and the photograph's side, step, facing wall and tilt (from :mod:`twin.protocol`)."""
    from .protocol import Protocol, build_schedule

    protocol = protocol or Protocol(trial=trial, rocks=rocks)
    out, turn = [], 0.0
    for phase in build_schedule(protocol):
        if phase.kind != "rock":
            continue
        out.append(dict(rock=phase.rock, side=phase.side, step=phase.step,
                        facing_wall=phase.facing_wall, tilt=phase.tilt_end,
                        gravity=phase.gravity(phase.duration, protocol.gravity),
                        turned=abs(phase.turn_end - turn) > 1e-9))
        turn = phase.turn_end
    return out


def land(piece: PeriodicSlice, positions, gravity, config: PeriodicConfig) -> np.ndarray:
    """The bed after a turn, landed on the other screen cloth with its former free surface down.

    The bed turned with the tube, so in the tube frame it has not moved while gravity turned:
    it lies against the wall gravity now points away from. It is moved across the tube as a
    slab, along z until its highest bead touches the other screen cloth (a free bed would fall
    so, but wedged between the side walls it crumbles instead), then settles there for
    ``land_time`` under ``gravity`` less its streamwise component. Returns the positions at
    rest (new array; velocities dropped).
    """
    gravity = np.asarray(gravity, float)
    _check("gravity z component", gravity[2], gravity[2] != 0.0, "non-zero (a bed to land)")
    down = 1.0 if gravity[2] > 0 else -1.0  # the floor after the turn is z = down * side / 2
    moved = np.array(positions, dtype=float)
    gap = 0.5 * piece.tube.side - down * moved[:, 2] - piece.radii
    moved[:, 2] += down * float(gap.min())
    sim = piece.simulation(moved, (0.0, gravity[1], gravity[2]))
    sim.run(int(math.ceil(config.land_time / piece.integration.dt)))
    return sim.positions


def run_trial(piece: PeriodicSlice, trial: str, rocks: int, config: PeriodicConfig, *,
              start=None, on_leg=None, protocol=None) -> list[LegResult]:
    """All legs of one trial from the settled slice; ``on_leg(leg, result)`` after each.

    ``start = (first_rock, positions)`` resumes after a finished leg (positions at its end);
    ``protocol`` (a :class:`twin.protocol.Protocol` of this trial and rocks, e.g. at another
    rock angle) replaces the default one.
    """
    plan = legs(trial, rocks, protocol)
    first, positions = (0, piece.positions) if start is None else start
    results = []
    for leg in plan[first:]:
        if leg["turned"]:
            positions = land(piece, positions, leg["gravity"], config)
        result = run_leg(piece, positions, leg["gravity"], config)
        positions = result.positions
        results.append(result)
        if on_leg is not None:
            on_leg(leg, result)
    return results


def tile(positions, radii, species, *, slice_length: float, length: float):
    """The slice repeated along x to cover [0, length) (beads whose centre lies inside)."""
    copies = int(math.ceil(length / slice_length))
    x = np.concatenate([positions + [k * slice_length, 0.0, 0.0] for k in range(copies)])
    keep = x[:, 0] < length
    return x[keep], np.tile(radii, copies)[keep], np.tile(species, copies)[keep]


def near_base_fraction(positions, radii, species, *, gravity, side: float,
                       depth: float) -> float:
    """Volume fraction of small beads (species 0) among beads whose centre lies within
    ``depth`` [m] of the wall gravity presses the bed against (z = -side/2 if g_z < 0) [-]."""
    sign = -1.0 if gravity[2] < 0 else 1.0
    gap = 0.5 * side - sign * positions[:, 2]
    inside = gap <= depth
    volume = radii ** 3
    total = volume[inside].sum()
    _check("near-base layer", depth, total > 0, "deep enough to hold a bead")
    return float(volume[inside & (species == 0)].sum() / total)


# -------------------------------------------------------------------------------------------
# The rung as an experiment folder


def _npz_bytes(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _photograph(piece: PeriodicSlice, positions, leg: dict | None, t_index: int,
                config: PeriodicConfig, camera, *, length: float, side: float):
    """The photograph after ``leg`` of trial ``t_index`` (None: the settled fill before the
    first rock, from the unturned wall), the slice tiled along the tube: (Photograph,
    (positions, radii, species) of the tiled beads). Seeds as :func:`periodic_experiment`'s."""
    from .protocol import FACING_WALL_UNTURNED
    from .render import render

    x, r, s = tile(positions, piece.radii, piece.species, slice_length=config.slice_length,
                   length=length)
    if leg is None:
        return render(x, r, s, length=length, side=side, facing_wall=FACING_WALL_UNTURNED,
                      camera=camera, seed=camera.seed * 100003 - 1), (x, r, s)
    return render(x, r, s, length=length, side=side, facing_wall=leg["facing_wall"],
                  camera=camera, tilt=leg["tilt"],
                  seed=camera.seed * 100003 + 2 * leg["rock"] + t_index), (x, r, s)


#: Camera options that change the label images (the others only change the photograph's looks).
_LABEL_OPTIONS = ("px_per_mm", "depth_of_field", "behind_depth", "label_behind")


def _run_meta(run: Path) -> dict:
    """A finished periodic run's twin.toml, or a SimulationError naming what is missing."""
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    toml_path = Path(run) / "twin.toml"
    if not toml_path.is_file():
        raise SimulationError(f"{toml_path}: not found (not a finished periodic run)")
    meta = tomllib.loads(toml_path.read_text(encoding="utf-8"))
    if "periodic_rung" not in meta or "camera" not in meta:
        raise SimulationError(f"{toml_path}: no [periodic_rung] and [camera] tables (not a "
                              "periodic run)")
    return meta


def run_camera(run, meta: dict | None = None):
    """The camera a finished periodic run photographed with, as the current renderer reads it
    (options the run's version did not have take their defaults); ``meta``: its twin.toml,
    if already read."""
    from .render import Camera

    try:
        return Camera.from_dict((meta or _run_meta(Path(run)))["camera"])
    except TypeError as error:
        raise SimulationError(f"{Path(run) / 'twin.toml'}: [camera]: {error}") from None


def rephotograph(run, out, *, camera=None) -> Path:
    """Photograph a finished periodic run again, from its checkpoints, without re-simulating.

    ``run`` is a folder :func:`periodic_experiment` finished (its twin.toml and every leg's
    end state under ``checkpoints/``). The slice is rebuilt from twin.toml (same seed: the
    same beads), every leg's photograph is rendered with ``camera`` (default:
    :func:`run_camera`) into ``out`` with the fill, the label images, truth.csv (I_s and the
    near-wall profiles of the new label images, the run's leg records) and experiment.toml, so
    that ``rockrotate analyze out`` measures it. With the run's scale and layers the label
    images must equal the run's (the truth does not depend on the camera's looks): otherwise a
    SimulationError names the first that differs. Returns ``out``.
    """
    import cv2
    from rockrotate.io.write import write_csv, write_text

    from .experiments import (ExperimentSpec, FolderWriter, concentration_profiles,
                              experiment_toml)
    from .protocol import TRIALS
    from .units import CM, MM

    run, out = Path(run), Path(out)
    meta = _run_meta(run)
    spec = ExperimentSpec(**meta["experiment"])
    config = PeriodicConfig(**meta["periodic_rung"])
    before = run_camera(run, meta)
    camera = camera or before
    same_truth = all(getattr(camera, name) == getattr(before, name) for name in _LABEL_OPTIONS)
    side, length = spec.height_cm * CM, spec.length_cm * CM
    piece = build_slice(small_diameter=spec.small_mm * MM, large_diameter=spec.large_mm * MM,
                        side=side, length=length, concentration=spec.concentration,
                        config=config, seed=spec.seed)
    writer = FolderWriter(out, spec)
    writer.add_fill(_photograph(piece, piece.positions, None, 0, config, camera,
                                length=length, side=side)[0])
    walls = {}
    for t_index, trial in enumerate(TRIALS):
        for leg in legs(trial, spec.rocks, spec.protocol(trial)):
            state = run / "checkpoints" / f"{trial}_leg{leg['rock']:03d}.npz"
            if not state.is_file():
                raise SimulationError(f"{state}: not found (the run is not finished)")
            with np.load(state) as saved:
                positions = saved["positions"].copy()
            photo, (x, r, s) = _photograph(piece, positions, leg, t_index, config, camera,
                                           length=length, side=side)
            truth = run / writer.label_path(trial, leg["side"], leg["step"]).relative_to(out)
            if same_truth:
                labels = cv2.imread(str(truth), cv2.IMREAD_UNCHANGED)
                if labels is not None and not np.array_equal(labels, photo.labels):
                    raise SimulationError(f"{truth}: the re-rendered label image differs "
                                          "(the slice was not rebuilt as the run built it)")
            wall, _ = concentration_profiles(photo.labels, x, r, s, side=side,
                                             facing_wall=leg["facing_wall"],
                                             rows=writer.grid[0])
            walls[(trial, leg["side"], leg["step"])] = wall
            writer.add(trial, leg["side"], leg["step"], photo)
    table = truth_table(writer, spec, run / "checkpoints")
    for i, key in enumerate(zip(table["trial"], table["side"], table["step"])):
        for row, value in enumerate(walls[key]):
            table.loc[i, f"wall_c_r{row}"] = value
    write_csv(out / "truth.csv", table)
    write_text(out / "experiment.toml", experiment_toml(spec))
    return out


def periodic_experiment(spec, out, *, config: PeriodicConfig = PeriodicConfig(), camera=None,
                        progress=None) -> dict:
    """Both trials of ``spec`` at the periodic rung, photographed after every leg, into EXP.

    Writes the DESIGN layout (photographs and label images via
    :class:`twin.experiments.FolderWriter`), ``truth.csv`` (trial, side, step, the label
    image's I_s and fraction of A, near-wall and bulk row profiles, per-leg U_bar, t_f,
    capped, stopped, near-base small fraction), ``experiment.toml``, the photograph of the
    settled fill before the first rock (``EXP/fill/``: its label image's I_s is the mixed level
    that "segregated" asks the control to rise above, ``rockrotate.config.VerdictRules``),
    ``verdict.json`` (rockrotate's verdict on the label-image series, with that mixed level)
    and ``twin.toml`` (last; it marks the folder finished).
    Every leg's end state goes to ``EXP/checkpoints``; a killed run resumes after its last
    finished leg. Returns the verdict dictionary.
    """
    from rockrotate.classify import classify_series
    from rockrotate.config import VerdictRules
    from rockrotate.io.write import write_bytes, write_json

    from .experiments import (FolderWriter, concentration_profiles, dem_twin_toml,
                              finished_verdict, write_finished)
    from .protocol import TRIALS
    from .render import Camera
    from .units import CM, MM

    _check("spec.fidelity", spec.fidelity, spec.fidelity == "periodic", '"periodic"')
    camera = camera or Camera(jpeg_quality=92, noise_sigma=2.0, seed=spec.seed)
    out = Path(out)
    side, length = spec.height_cm * CM, spec.length_cm * CM
    bead, tube = slice_materials(config, side)
    toml = dem_twin_toml(spec, "periodic_rung", config, bead, tube, camera)
    finished = finished_verdict(out, toml)
    if finished is not None:
        return finished
    piece = build_slice(small_diameter=spec.small_mm * MM, large_diameter=spec.large_mm * MM,
                        side=side, length=length, concentration=spec.concentration,
                        config=config, seed=spec.seed)
    writer = FolderWriter(out, spec)
    checkpoints = out / "checkpoints"
    d_large = spec.large_mm * MM
    mixed_level = writer.add_fill(_photograph(piece, piece.positions, None, 0, config, camera,
                                              length=length, side=side)[0])

    for t_index, trial in enumerate(TRIALS):
        done = sorted(checkpoints.glob(f"{trial}_leg*.npz"))
        start = None
        if done:
            with np.load(done[-1]) as saved:
                start = (int(done[-1].stem.rsplit("leg", 1)[1]) + 1, saved["positions"].copy())
            if progress is not None:
                progress(start[0])

        def on_leg(leg, result, trial=trial, t_index=t_index):
            photo, (x, r, s) = _photograph(piece, result.positions, leg, t_index, config,
                                           camera, length=length, side=side)
            wall, bulk = concentration_profiles(photo.labels, x, r, s, side=side,
                                                facing_wall=leg["facing_wall"],
                                                rows=writer.grid[0])
            record = {**{f"wall_c_r{i}": v for i, v in enumerate(wall)},
                      **{f"bulk_c_r{i}": v for i, v in enumerate(bulk)},
                      "rock": leg["rock"], "mean_speed": result.mean_speed,
                      "end_speed": result.end_speed,
                      "flow_time": length / result.mean_speed, "leg_time": result.duration,
                      "capped": result.capped, "stopped": result.stopped,
                      "near_base_small_fraction": near_base_fraction(
                          result.positions, piece.radii, piece.species, gravity=leg["gravity"],
                          side=side, depth=d_large)}
            writer.add(trial, leg["side"], leg["step"], photo)
            write_json(checkpoints / f"{trial}_leg{leg['rock']:03d}.json", record)
            write_bytes(checkpoints / f"{trial}_leg{leg['rock']:03d}.npz",
                        _npz_bytes(positions=result.positions))
            if progress is not None:
                progress(1)

        run_trial(piece, trial, spec.rocks, config, start=start, on_leg=on_leg,
                  protocol=spec.protocol(trial))
    table = truth_table(writer, spec, checkpoints)
    verdict = {**classify_series(table, rules=VerdictRules(mixed_level=mixed_level)).to_dict(),
               "experiment": spec.experiment_metadata(), "mixed_level": mixed_level,
               "source": "label images of the rendered photographs (periodic rung)"}
    return write_finished(out, spec, table, verdict, toml)


def truth_table(writer, spec, checkpoints: Path):
    """truth.csv rows from the label images and leg records on disk (resume-safe), sorted by
    (trial, side, step) as :meth:`twin.experiments.FolderWriter.finish` sorts them."""
    import cv2
    import pandas as pd
    from rockrotate.grid import cell_counts
    from rockrotate.mixing import fraction_a, intensity_of_segregation

    from .protocol import TRIALS

    rows = []
    for trial in TRIALS:
        for leg in legs(trial, spec.rocks, spec.protocol(trial)):
            labels = cv2.imread(str(writer.label_path(trial, leg["side"], leg["step"])),
                                cv2.IMREAD_UNCHANGED)
            counts = cell_counts(labels, writer.grid)
            record = json.loads((checkpoints / f"{trial}_leg{leg['rock']:03d}.json").read_text())
            rows.append(dict(trial=trial, side=leg["side"], step=leg["step"],
                             intensity_of_segregation=intensity_of_segregation(*counts),
                             fraction_a=fraction_a(*counts), **record))
    table = pd.DataFrame.from_records(rows)
    return table.sort_values(["trial", "side", "step"], kind="stable").reset_index(drop=True)

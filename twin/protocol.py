"""The rock-and-rotate protocol as a schedule of the gravity vector in the tube's frame.

The tube frame (defined here, once, for all of ``twin``)
--------------------------------------------------------
- ``x`` runs along the tube axis, ``x`` in ``[0, L]``.
- ``y`` runs across the tube; the side walls at ``y = +-side/2`` are the transparent ones the
  cameras look through.
- ``z`` runs across the flow height; the screen-cloth (rough) walls sit at ``z = +-side/2``.
- With the tube level and unturned, gravity is ``-z``: ``g = (0, 0, -|g|)``.
- Rocking tilts gravity in the x-z plane: at tilt angle ``a`` (positive = right-leaning, the
  ``x = L`` end lower, flow towards ``+x``) ``g = |g| (sin a, 0, -cos a)``.
- The 180 degree turn about ``x`` maps gravity's ``(y, z)`` components to ``(-y, -z)``; after it
  the beads rest on the ``z = +side/2`` wall and the *other* side wall faces the camera.

In general ``g(a, psi) = |g| (sin a, cos a sin psi, -cos a cos psi)`` with ``psi`` the turn angle
about ``x``. Every phase below interpolates ``a`` and ``psi`` linearly in time, so ``|g|`` is exact
throughout.

Simulating in the tube's frame means the tube stands still and ``g(t)`` turns. The frame is then
not inertial, but the turn is slow: at a turn rate ``omega`` a bead at distance ``r`` from the axis
feels ``omega^2 r`` (and Coulomb/Euler terms of the same order), which is ``<< |g|`` for the
defaults (90 deg/s, r <= 2 cm: 0.05 m s^-2 against 9.81). These frame forces are neglected;
:meth:`Protocol.frame_acceleration_ratio` says how small they are for a given tube.

Cameras: two fixed cameras look at the same tube wall from the lab, one photographs after every
right-leaning rock (side ``"right"``), the other after every left-leaning rock (``"left"``).
Unturned, the wall ``y = -side/2`` faces them (:data:`FACING_WALL_UNTURNED`); after an odd number
of turns it is ``y = +side/2``.

Sequence of one trial (``rocks`` rocks, right-leaning first, as in the paper's Sec. IV)::

    rock to +theta, settle, photograph (right) -> tilt to +phi (past repose), settle
    -> [turn 180 deg] -> rock to -theta, settle, photograph (left) -> tilt to -phi, settle
    -> [turn] -> rock to +theta ...

``[turn]`` happens in the ``rock_rotate`` trial only; the ``control`` trial does the same rocks and
tilts without it, so that the inversion is the only difference between the two trials.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import check as _check
from .units import DEG

STANDARD_GRAVITY = 9.80665  # [m s^-2]
TRIALS = ("rock_rotate", "control")
SIDES = ("left", "right")
FACING_WALL_UNTURNED = -1  # sign of the side wall (y = sign * side/2) facing the camera, unturned


def gravity_vector(tilt, turn, magnitude=STANDARD_GRAVITY):
    """Gravity in the tube frame for a tilt in the x-z plane and a turn about x.

    Parameters
    ----------
    tilt : float or ndarray
        Rock/tilt angle a [rad]; positive is right-leaning (flow towards +x).
    turn : float or ndarray
        Turn angle psi about the tube axis x [rad]; 0 unturned, pi turned.
    magnitude : float, optional
        |g| [m s^-2].

    Returns
    -------
    ndarray of shape (..., 3)
        ``|g| (sin a, cos a sin psi, -cos a cos psi)`` [m s^-2].
    """
    tilt, turn = np.broadcast_arrays(np.asarray(tilt, float), np.asarray(turn, float))
    return magnitude * np.stack(
        [np.sin(tilt), np.cos(tilt) * np.sin(turn), -np.cos(tilt) * np.cos(turn)], axis=-1)


def facing_wall(turn: float) -> int:
    """Sign s of the side wall ``y = s side/2`` that faces the camera at turn angle psi [rad].

    Only defined at rest orientations (psi a multiple of pi); a turn in progress is an error.
    """
    half_turns = turn / math.pi
    k = round(half_turns)
    _check("turn", turn, abs(half_turns - k) < 1e-9, "a multiple of pi at a photograph")
    return FACING_WALL_UNTURNED * (1 if k % 2 == 0 else -1)


@dataclass(frozen=True, slots=True, kw_only=True)
class Protocol:
    """Rock-and-rotate protocol parameters (defaults from the paper, Sec. IV).

    Attributes
    ----------
    trial : str
        ``"rock_rotate"`` (turn 180 degrees between rocks) or ``"control"`` (rock only).
    rocks : int
        Number of rocks (photographs) in the trial, right-leaning first.
    rock_angle : float
        theta [rad], the rock angle (paper: about 30 degrees).
    tilt_angle : float
        phi [rad], the tilt past the angle of repose before a turn (no flow during it).
    tilt_rate : float
        Angular speed of rocking and tilting [rad s^-1].
    turn_rate : float
        Angular speed of the 180 degree turn about x [rad s^-1]; slow, see the module notes.
    settle_kinetic_energy : float
        The flow has stopped when the kinetic energy per unit bead mass falls below this
        [J kg^-1] (1e-6 J/kg is an rms speed of 1.4 mm/s).
    settle_min_time : float
        Do not test the kinetic energy before this long after the ramp ended [s] (the beads start
        at rest, so a leg must be given time to start flowing).
    settle_max_time : float
        Cap on the settling time after a ramp [s]; a leg that has not settled by then ends and
        says so.
    gravity : float
        |g| [m s^-2].
    """

    trial: str = "rock_rotate"
    rocks: int = 12
    rock_angle: float = 30.0 * DEG
    tilt_angle: float = 60.0 * DEG
    tilt_rate: float = 60.0 * DEG
    turn_rate: float = 90.0 * DEG
    settle_kinetic_energy: float = 1e-6
    settle_min_time: float = 0.2
    settle_max_time: float = 60.0
    gravity: float = STANDARD_GRAVITY

    def __post_init__(self):
        _check("trial", self.trial, self.trial in TRIALS, f"one of {TRIALS}")
        _check("rocks", self.rocks, isinstance(self.rocks, int) and self.rocks >= 1,
               "an integer >= 1")
        _check("rock_angle", self.rock_angle, 0.0 < self.rock_angle < 0.5 * math.pi,
               "in (0, 90) degrees")
        _check("tilt_angle", self.tilt_angle,
               self.rock_angle < self.tilt_angle < 0.5 * math.pi,
               "between the rock angle and 90 degrees")
        for name in ("tilt_rate", "turn_rate", "settle_kinetic_energy", "settle_max_time",
                     "gravity"):
            value = getattr(self, name)
            _check(name, value, value > 0.0 and math.isfinite(value), "> 0 and finite")
        _check("settle_min_time", self.settle_min_time,
               0.0 <= self.settle_min_time <= self.settle_max_time,
               "in [0, settle_max_time]")

    @classmethod
    def from_deg(cls, *, rock_angle_deg: float = 30.0, tilt_angle_deg: float = 60.0,
                 **kwargs) -> "Protocol":
        """Build from angles in degrees (the user-facing units)."""
        return cls(rock_angle=rock_angle_deg * DEG, tilt_angle=tilt_angle_deg * DEG, **kwargs)

    def frame_acceleration_ratio(self, radius: float) -> float:
        """Centripetal acceleration of the turn over |g|, ``omega^2 r / g`` [-], at radius [m]."""
        return self.turn_rate ** 2 * radius / self.gravity

    def is_settled(self, kinetic_energy_per_mass: float, time_since_ramp: float) -> bool:
        """Settle criterion: ``True`` once the flow has stopped or the time cap is reached.

        kinetic_energy_per_mass [J kg^-1]; time_since_ramp [s] since the phase's ramp ended.
        """
        if time_since_ramp >= self.settle_max_time:
            return True
        return (time_since_ramp >= self.settle_min_time
                and kinetic_energy_per_mass < self.settle_kinetic_energy)

    def schedule(self) -> tuple["Phase", ...]:
        """The trial's phases in order (see the module notes)."""
        return build_schedule(self)


@dataclass(frozen=True, slots=True, kw_only=True)
class Phase:
    """One phase of the schedule: a linear ramp of tilt and turn angles, then maybe a settle.

    Attributes
    ----------
    kind : str
        ``"rock"`` (ends with a settle and a photograph), ``"tilt"`` or ``"turn"``.
    rock : int
        0-based index of the rock this phase belongs to (tilt/turn phases follow their rock).
    tilt_start, tilt_end : float
        Tilt angle a at the start and end of the ramp [rad].
    turn_start, turn_end : float
        Turn angle psi about x at the start and end of the ramp [rad].
    duration : float
        Ramp duration [s] (at the protocol's tilt or turn rate).
    settle : bool
        Whether to run on after the ramp until :meth:`Protocol.is_settled` (rocks, and tilts:
        a simulated pile that shifts at the steep tilt comes to rest before the turn).
    side : str or None
        Camera of the photograph taken at the end (``"left"``/``"right"``), or None.
    step : int or None
        0-based index of that photograph within its side's series.
    facing_wall : int
        Sign s of the side wall ``y = s side/2`` facing the camera at the end of the phase.
    """

    kind: str
    rock: int
    tilt_start: float
    tilt_end: float
    turn_start: float
    turn_end: float
    duration: float
    settle: bool
    side: str | None
    step: int | None
    facing_wall: int

    def angles(self, t):
        """Tilt and turn angles [rad] at time t [s] after the phase started (held after the ramp)."""
        s = 1.0 if self.duration == 0.0 else np.clip(np.asarray(t, float) / self.duration,
                                                      0.0, 1.0)
        return (self.tilt_start + s * (self.tilt_end - self.tilt_start),
                self.turn_start + s * (self.turn_end - self.turn_start))

    def gravity(self, t, magnitude=STANDARD_GRAVITY):
        """Gravity in the tube frame at time t [s] after the phase started [m s^-2], (..., 3)."""
        tilt, turn = self.angles(t)
        return gravity_vector(tilt, turn, magnitude)

    @property
    def inverted(self) -> bool:
        """True for a turn phase: the material's top and bottom swap (relative to gravity)."""
        return self.kind == "turn"


def build_schedule(protocol: Protocol) -> tuple[Phase, ...]:
    """Phases of one trial: rock, settle and photograph; tilt past repose; turn (rock_rotate).

    The first rock starts from the tube at rest, level and unturned.
    """
    phases = []
    tilt, turn = 0.0, 0.0
    steps = {"left": 0, "right": 0}
    for rock in range(protocol.rocks):
        sign = 1.0 if rock % 2 == 0 else -1.0
        side = "right" if sign > 0 else "left"
        target = sign * protocol.rock_angle
        phases.append(Phase(kind="rock", rock=rock, tilt_start=tilt, tilt_end=target,
                            turn_start=turn, turn_end=turn,
                            duration=abs(target - tilt) / protocol.tilt_rate, settle=True,
                            side=side, step=steps[side], facing_wall=facing_wall(turn)))
        steps[side] += 1
        tilt = target
        if rock == protocol.rocks - 1:
            break
        steep = sign * protocol.tilt_angle
        phases.append(Phase(kind="tilt", rock=rock, tilt_start=tilt, tilt_end=steep,
                            turn_start=turn, turn_end=turn,
                            duration=abs(steep - tilt) / protocol.tilt_rate, settle=True,
                            side=None, step=None, facing_wall=facing_wall(turn)))
        tilt = steep
        if protocol.trial == "rock_rotate":
            phases.append(Phase(kind="turn", rock=rock, tilt_start=tilt, tilt_end=tilt,
                                turn_start=turn, turn_end=turn + math.pi,
                                duration=math.pi / protocol.turn_rate, settle=False,
                                side=None, step=None, facing_wall=facing_wall(turn + math.pi)))
            turn += math.pi
    return tuple(phases)


def photographs(protocol: Protocol) -> list[dict]:
    """One record per photograph: rock, side, step, facing_wall, inverted (odd number of turns).

    ``inverted`` tells the continuum rung whether the material has been turned over relative to
    the first rock; the renderer needs ``facing_wall``.
    """
    out = []
    for phase in build_schedule(protocol):
        if phase.kind == "rock":
            out.append(dict(rock=phase.rock, side=phase.side, step=phase.step,
                            facing_wall=phase.facing_wall,
                            inverted=phase.facing_wall != FACING_WALL_UNTURNED))
    return out


class ScheduleGravity:
    """Gravity g(t) of the phase being run: the callable the DEM engine is given.

    ``t`` is the simulation time [s]; :meth:`begin` sets the phase and the time it started.
    Before the first phase, gravity is that of the level, unturned tube.
    """

    def __init__(self, magnitude: float = STANDARD_GRAVITY):
        self.magnitude = float(magnitude)
        self.phase: Phase | None = None
        self.start = 0.0

    def begin(self, phase: Phase, start: float) -> None:
        """Run ``phase`` from simulation time ``start`` [s] on."""
        self.phase, self.start = phase, float(start)

    def __call__(self, t: float) -> np.ndarray:
        if self.phase is None:
            return gravity_vector(0.0, 0.0, self.magnitude)
        return self.phase.gravity(t - self.start, self.magnitude)


@dataclass(frozen=True, slots=True)
class PhaseRun:
    """What happened in one phase of :func:`run_schedule`.

    Attributes
    ----------
    phase : Phase
    start, end : float
        Simulation time at the start and end [s].
    settled : bool or None
        For a settling phase: True if the kinetic-energy criterion was met, False if the time
        cap ended it; None for a phase without settling.
    kinetic_energy_per_mass : float
        At the end of the phase [J kg^-1].
    """

    phase: Phase
    start: float
    end: float
    settled: bool | None
    kinetic_energy_per_mass: float


def run_schedule(simulation, protocol: Protocol, gravity: ScheduleGravity, *, dt: float,
                 total_mass: float, check_interval: float = 0.02, on_photograph=None,
                 phases=None) -> list[PhaseRun]:
    """Drive a simulation through the protocol: ramps, settles, photographs.

    Parameters
    ----------
    simulation : object
        Anything with ``run(steps)``, ``time`` [s] and ``kinetic_energy()`` -> (translational,
        rotational) [J], e.g. :class:`twin.engine.Simulation` built with ``gravity=gravity``.
    protocol : Protocol
    gravity : ScheduleGravity
        The callable the simulation evaluates; this function sets its phase.
    dt : float
        The simulation's time step [s].
    total_mass : float
        Mass of the mobile beads [kg] (kinetic energy per unit mass for the settle criterion).
    check_interval : float, optional
        Simulated time between settle checks [s].
    on_photograph : callable, optional
        ``on_photograph(phase, simulation)`` after every settled rock (the photograph; a caller
        may also checkpoint here).
    phases : sequence of Phase, optional
        Run these instead of ``protocol.schedule()`` (e.g. the rest of a resumed run).

    Returns
    -------
    list of PhaseRun
    """
    _check("dt", dt, dt > 0, "> 0 s")
    _check("total_mass", total_mass, total_mass > 0, "> 0 kg")
    _check("check_interval", check_interval, check_interval >= dt, ">= dt")
    check_steps = max(1, int(round(check_interval / dt)))
    runs = []
    for phase in protocol.schedule() if phases is None else phases:
        start = simulation.time
        gravity.begin(phase, start)
        ramp_steps = int(math.ceil(phase.duration / dt - 1e-9))
        if ramp_steps:
            simulation.run(ramp_steps)
        ramp_end = simulation.time
        energy = float(sum(simulation.kinetic_energy())) / total_mass
        settled = None
        if phase.settle:
            while not protocol.is_settled(energy, simulation.time - ramp_end):
                simulation.run(check_steps)
                energy = float(sum(simulation.kinetic_energy())) / total_mass
            settled = bool(energy < protocol.settle_kinetic_energy)
        runs.append(PhaseRun(phase=phase, start=start, end=simulation.time, settled=settled,
                             kinetic_energy_per_mass=energy))
        if phase.side is not None and on_photograph is not None:
            on_photograph(phase, simulation)
    return runs

"""The tube rung: the whole closed tube in C's DEM engine, driven through the protocol.

:func:`tube_experiment` pours the bed (:class:`TubeConfig`, by default to
:data:`DEFAULT_DEPTH` of the side), settles it in the level tube and photographs it for the
verdict's mixed level, then runs both trials through :func:`twin.protocol.run_schedule`,
photographed after every rock and checkpointed per photograph into the DESIGN layout
(:class:`twin.experiments.FolderWriter`). End caps, pile and re-flow are all modelled: the
reference the continuum and periodic rungs are measured against where it can run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import SimulationError
from .errors import check as _check
from .experiments import (ExperimentSpec, FolderWriter, concentration_profiles, dem_twin_toml,
                          finished_verdict, write_finished)
from .packing import _rsa

__all__ = ["TubeConfig", "tube_experiment", "require_tube_bed", "tube_bed", "DEFAULT_DEPTH",
           "BED_SOLID_FRACTION"]

#: Solid volume fraction of a settled bed of the mixture [-], for :attr:`TubeConfig.depth`.
BED_SOLID_FRACTION = 0.6
#: Default bed of the tube rung: poured to this fraction of the tube side [-]
#: (:attr:`TubeConfig.depth`). The paper fills its tubes partly with the 1:1 mixture, to a flow
#: height of about 1.8 cm, the tube's side, and the bed must still flow when rocked and fall
#: across the tube when turned: as deep as the tube allows with room to dilate, as the periodic
#: rung's bed (``PeriodicConfig.fill`` 0.8). 0.7 is as deep as the pours reliably reach for
#: Table I's pairs in the 1.8 cm tube (at 0.8 the settled bed, looser than
#: :data:`BED_SOLID_FRACTION` near the walls, leaves 2-27 beads of 3/4 mm and of some 3/5 mm
#: seeds unpoured). It covers the wall: rockrotate finds the tube and measures every photograph
#: (a one-packing bed, ~0.1 of the side, cannot be measured; a half-full one, whose empty top
#: misled rockrotate's tube finder before session 8, measures within 0.0014 now, see
#: benchmarks/README.md).
DEFAULT_DEPTH = 0.7
#: Pours before :func:`_poured_fill` gives up (Table I's pairs take 5-7 at DEFAULT_DEPTH).
MAX_POURS = 12
#: Random placements a pour tries at least, per species still to pour (:func:`_pour_beads`).
MIN_POUR_TRIES = 20000
#: Settled beads in contact overlap by up to this fraction of their radius when new beads
#: are placed around them (:func:`_pour_beads`) [-].
_CONTACT_OVERLAP = 0.05


@dataclass(frozen=True, slots=True, kw_only=True)
class TubeConfig:
    """DEM settings of the tube rung.

    Attributes
    ----------
    youngs_modulus : float
        Bead E [Pa] (paper's Table II: 3e7; softer runs faster, at a cost to measure).
    restitution : float
        Normal coefficient of restitution of the beads [-].
    fill : float
        With ``depth`` None only: the fraction of the engine's packing sites the beads take,
        in (0, 1] (1:1 by volume): one packing of the whole tube, which settles to a bed
        about a tenth of the tube side deep at 0.5 (the engine's cubic sites hold one bead
        each), too shallow for rockrotate to measure (3/5 mm, 10 cm: I_s 0.43 off).
    depth : float or None
        Pour the fill (:func:`_poured_fill`): the beads whose solid volume fills ``depth``
        of the tube side at :data:`BED_SOLID_FRACTION`, at the spec's concentration, in
        (0, 1) (default :data:`DEFAULT_DEPTH`); None: one packing of ``fill`` of the sites.
    threads : int
        Engine threads.
    check_interval : float
        Simulated time between settle checks [s].
    """

    youngs_modulus: float = 3e7
    restitution: float = 0.5
    fill: float = 0.5
    depth: float | None = DEFAULT_DEPTH
    threads: int = 2
    check_interval: float = 0.02

    def __post_init__(self):
        _check("youngs_modulus", self.youngs_modulus, self.youngs_modulus > 0, "> 0 Pa")
        _check("restitution", self.restitution, 0 < self.restitution <= 1, "in (0, 1]")
        _check("fill", self.fill, 0 < self.fill <= 1, "in (0, 1]")
        if self.depth is not None:
            _check("depth", self.depth, isinstance(self.depth, (int, float))
                   and 0 < self.depth < 1, "None or in (0, 1)")
        _check("threads", self.threads, isinstance(self.threads, int) and self.threads >= 1,
               "an integer >= 1")
        _check("check_interval", self.check_interval, self.check_interval > 0, "> 0 s")


def require_tube_bed(fidelity: str, *, depth: float | None = None,
                     fill: float | None = None) -> None:
    """Refuse ``--depth`` (a poured bed) at any rung but the tube's, and ``--depth``
    together with the tube rung's ``--fill`` (one packing of the sites)."""
    if depth is not None and fidelity != "tube":
        raise SimulationError(f"--depth {depth:g}: only the tube rung pours its fill "
                              f"(--fidelity tube), not the {fidelity} rung")
    if depth is not None and fill is not None:
        raise SimulationError(f"--depth {depth:g} with --fill {fill:g}: the tube rung either "
                              "pours its bed to --depth or takes one packing of --fill of "
                              "its sites, not both")


def tube_bed(config: TubeConfig) -> str:
    """How ``config`` fills the tube, in words (for verdict.json's source)."""
    if config.depth is None:
        return f"one packing of {config.fill:g} of the sites"
    return f"bed poured to {config.depth:g} of the side"


def _tube_scene(spec: ExperimentSpec, tube, materials, fill: float, seed: int):
    """C's random packing of the tube at 1:1 by volume, ``fill`` of its sites (or fewer)."""
    from .scenes import random_packing as engine_packing

    ratio = spec.small_mm / spec.large_mm
    d_large = spec.large_mm * 1e-3
    pitch = 1.02 * d_large
    sites = (int(tube.length / pitch) * int(tube.side / pitch) ** 2)
    per_site = max(1, int(math.floor(pitch / (2.0 * 0.5 * ratio * d_large * 1.02)))) ** 3
    small_per_large = 1.0 / ratio ** 3
    n_large = max(1, int(fill * sites / (1.0 + small_per_large / per_site)))
    while True:
        try:
            return engine_packing(box=tube, n_large=n_large, size_ratio=ratio,
                                  large_diameter=d_large, materials=materials, seed=seed)
        except SimulationError:
            if n_large == 1:
                raise
            n_large = max(1, int(0.9 * n_large))




def tube_experiment(spec: ExperimentSpec, out, *, tube_config: TubeConfig = TubeConfig(),
                    camera=None, progress=None) -> dict:
    """Both trials in the closed tube (DEM), photographed after every rock, into EXP.

    The fill (by default poured to :data:`DEFAULT_DEPTH` of the side, see
    :class:`TubeConfig`) first settles in the level, unturned tube (:func:`_settled_fill`,
    checkpointed as ``EXP/checkpoints/fill.npz``); its photograph from the unturned wall goes
    to ``EXP/fill/`` with its label image, whose I_s is the mixed level that "segregated" asks
    the control to rise above (``rockrotate.config.VerdictRules``). Each trial starts from
    that settled fill, runs :func:`twin.protocol.run_schedule` in C's engine and, after each
    rock, renders the camera-facing wall into the DESIGN layout with its label image
    (:class:`FolderWriter`) and checkpoints the run, so a killed run resumes after its last
    photograph. truth.csv holds per photograph the label image's I_s and the near-wall (label
    pixels) and bulk (bead volumes) small-bead fraction of every grid row; verdict.json is
    rockrotate's verdict on the label-image series with that mixed level (``mixed_level``)
    and how the fill settled (``fill``).

    Returns the verdict dictionary.
    """
    from rockrotate.classify import classify_series
    from rockrotate.config import VerdictRules
    from rockrotate.io.write import write_json

    from .config import Material, Tube
    from .engine import Simulation
    from .protocol import FACING_WALL_UNTURNED, TRIALS, ScheduleGravity, run_schedule
    from .render import Camera, render
    from .units import CM

    camera = camera or Camera(jpeg_quality=92, noise_sigma=2.0, seed=spec.seed)
    out = Path(out)
    tube = Tube(length=spec.length_cm * CM, side=spec.height_cm * CM)
    bead = Material(restitution=tube_config.restitution,
                    youngs_modulus=tube_config.youngs_modulus)
    toml = dem_twin_toml(spec, "tube_rung", tube_config, bead, tube, camera)
    finished = finished_verdict(out, toml)
    if finished is not None:
        return finished
    scene = _tube_scene(spec, tube, [bead, bead], tube_config.fill, spec.seed)
    writer = FolderWriter(out, spec)
    checkpoints = out / "checkpoints"
    fill_state, fill_record = _settled_fill(scene, spec, tube_config, checkpoints)
    filled = Simulation.load_checkpoint(fill_state,
                                        gravity=ScheduleGravity(spec.protocol().gravity))
    mobile = ~filled.frozen
    mixed_level = writer.add_fill(render(
        filled.positions[mobile], filled.radii[mobile], filled.species[mobile],
        length=tube.length, side=tube.side, facing_wall=FACING_WALL_UNTURNED, camera=camera,
        seed=camera.seed * 100003 - 1))
    del filled
    extra: dict[tuple, dict] = {}
    for trial in TRIALS:
        protocol = spec.protocol(trial)
        phases = protocol.schedule()
        gravity = ScheduleGravity(protocol.gravity)
        done = sorted(checkpoints.glob(f"{trial}_phase*.npz"))
        if done:
            sim = Simulation.load_checkpoint(done[-1], gravity=gravity)
            first = int(done[-1].stem.rsplit("phase", 1)[1]) + 1
        else:
            sim = Simulation.load_checkpoint(fill_state, gravity=gravity)
            first = 0
        mass = float(np.sum(sim.state.mass[sim.state.inv_mass > 0]))
        for index in range(first, len(phases)):
            phase = phases[index]
            run_schedule(sim, protocol, gravity, dt=sim.integration.dt, total_mass=mass,
                         check_interval=tube_config.check_interval, phases=[phase])
            if phase.side is None:
                continue
            mobile = ~sim.frozen
            positions, radii, species = sim.positions[mobile], sim.radii[mobile], \
                sim.species[mobile]
            photo = render(positions, radii, species, length=tube.length, side=tube.side,
                           facing_wall=phase.facing_wall, camera=camera, tilt=phase.tilt_end,
                           seed=camera.seed * 100003 + 2 * index + (trial == "control"))
            wall, bulk = concentration_profiles(photo.labels, positions, radii, species,
                                                side=tube.side, facing_wall=phase.facing_wall,
                                                rows=writer.grid[0])
            extra[(trial, phase.side, phase.step)] = {
                **{f"wall_c_r{i}": v for i, v in enumerate(wall)},
                **{f"bulk_c_r{i}": v for i, v in enumerate(bulk)}, "rock": phase.rock}
            writer.add(trial, phase.side, phase.step, photo)
            write_json(checkpoints / f"{trial}_phase{index:03d}.json",
                       extra[(trial, phase.side, phase.step)])
            sim.save_checkpoint(checkpoints / f"{trial}_phase{index:03d}.npz")
            if progress is not None:
                progress(1)
    table = _truth_from_disk(writer, spec, checkpoints)
    verdict = {**classify_series(table, rules=VerdictRules(mixed_level=mixed_level)).to_dict(),
               "experiment": spec.experiment_metadata(), "mixed_level": mixed_level,
               "fill": fill_record,
               "source": "label images of the rendered photographs (tube rung, "
                         f"{tube_bed(tube_config)})"}
    return write_finished(out, spec, table, verdict, toml)


def _settled_fill(scene, spec: ExperimentSpec, tube_config: TubeConfig, checkpoints: Path):
    """The fill settled in the level, unturned tube: (checkpoint path, settle record).

    ``scene``'s packing (or, with :attr:`TubeConfig.depth`, the poured fill of
    :func:`_poured_fill`) falls under gravity -z until the protocol's kinetic-energy criterion
    holds (or its time cap ends the settle: ``settled`` False), as
    :func:`twin.protocol.run_schedule` settles a rock. The state goes to
    ``checkpoints/fill.npz`` and the record (``settled``, ``time`` [s] of settling,
    ``kinetic_energy_per_mass`` [J kg^-1], ``pours``, ``beads``) to ``checkpoints/fill.json``;
    both are reused when present, so every trial, and every resumed run, starts from the same
    settled fill.
    """
    import json

    from rockrotate.io.write import write_json

    state, record_path = checkpoints / "fill.npz", checkpoints / "fill.json"
    if state.is_file() and record_path.is_file():
        return state, json.loads(record_path.read_text(encoding="utf-8"))
    if tube_config.depth is None:
        sim, run = _settle_level(scene, scene.positions, scene.radii, scene.species, spec,
                                 tube_config)
        runs = [run]
    else:
        sim, runs = _poured_fill(scene, spec, tube_config)
    record = {"settled": runs[-1].settled, "time": sum(r.end - r.start for r in runs),
              "kinetic_energy_per_mass": runs[-1].kinetic_energy_per_mass,
              "pours": len(runs), "beads": int(sim.n)}
    sim.save_checkpoint(state)
    write_json(record_path, record)
    return state, record


def _settle_level(scene, positions, radii, species, spec: ExperimentSpec,
                  tube_config: TubeConfig):
    """The engine on these beads in ``scene``'s tube, run in the level, unturned tube until
    the protocol's settle criterion holds: (Simulation, :class:`twin.protocol.PhaseRun`)."""
    from .engine import Simulation
    from .protocol import FACING_WALL_UNTURNED, Phase, ScheduleGravity, run_schedule

    protocol = spec.protocol()
    gravity = ScheduleGravity(protocol.gravity)
    sim = Simulation(positions, radii, materials=scene.materials, box=scene.box,
                     species=species,
                     integration=replace(scene.integration, threads=tube_config.threads),
                     gravity=gravity)
    level = Phase(kind="fill", rock=0, tilt_start=0.0, tilt_end=0.0, turn_start=0.0,
                  turn_end=0.0, duration=0.0, settle=True, side=None, step=None,
                  facing_wall=FACING_WALL_UNTURNED)
    mass = float(np.sum(sim.state.mass[sim.state.inv_mass > 0]))
    (run,) = run_schedule(sim, protocol, gravity, dt=sim.integration.dt, total_mass=mass,
                          check_interval=tube_config.check_interval, phases=[level])
    return sim, run


def _poured_fill(scene, spec: ExperimentSpec, tube_config: TubeConfig):
    """Pour the fill of :attr:`TubeConfig.depth` into the level tube: (Simulation, settles).

    The bead counts are those whose solid volume fills ``depth`` of the tube side at
    :data:`BED_SOLID_FRACTION` at the spec's concentration
    (:func:`twin.periodic.bead_counts`). Each pour places as many of the beads still to pour
    as fit, in the same proportion of both species (so every pour is the 1:1 mixture), by
    random sequential addition in the tube around the beads already settled
    (:func:`_pour_beads`), and settles them (:func:`_settle_level`). Seeded by the spec.
    Raises SimulationError if :data:`MAX_POURS` pours do not take them all.
    """
    from .periodic import bead_counts
    from .units import MM

    box = scene.box
    lo, hi = np.array(box.lo, float), np.array(box.hi, float)
    volume = BED_SOLID_FRACTION * tube_config.depth * np.prod(hi - lo)
    counts = np.array(bead_counts(small_diameter=spec.small_mm * MM,
                                  large_diameter=spec.large_mm * MM,
                                  concentration=spec.concentration, volume=volume))
    radii_of = np.array([0.5 * spec.small_mm * MM, 0.5 * spec.large_mm * MM])
    rng = np.random.default_rng(spec.seed)
    positions, species = np.zeros((0, 3)), np.zeros(0, np.int64)
    left, runs = counts.copy(), []
    while left.sum() > 0:
        if len(runs) == MAX_POURS:
            raise SimulationError(
                f"tube_rung.depth = {tube_config.depth:g}: {int(left.sum())} beads of "
                f"{int(counts.sum())} still to pour after {MAX_POURS} pours; lower depth")
        x, s = _pour_beads(positions, radii_of[species], left, radii_of, lo, hi, rng)
        positions, species = np.concatenate([positions, x]), np.concatenate([species, s])
        left -= np.bincount(s, minlength=2)
        sim, run = _settle_level(scene, positions, radii_of[species], species, spec,
                                 tube_config)
        runs.append(run)
        positions, species = sim.positions, sim.species
    return sim, runs


def _pour_beads(bed, bed_radii, left, radii_of, lo, hi, rng, attempts_per_bead: int = 40):
    """One pour: new beads placed at random in the box ``[lo, hi]`` around the settled
    ``bed`` (centres [m], radii [m]), none overlapping the bed, each other or the walls.

    Random sequential addition (large beads tried first, :data:`MIN_POUR_TRIES` tries of each
    species at least); of the beads that fit, the same fraction of each species' ``left``
    count is kept, rounded up. Returns (centres (K, 3) [m], species
    (K,) int64), species 0 small, 1 large.
    """
    # At least MIN_POUR_TRIES tries of each species still to pour: the last few large beads
    # fit only in the rare pockets of a deep bed's surface.
    tries = np.where(left > 0, np.maximum(attempts_per_bead * left, MIN_POUR_TRIES), 0)
    species = np.repeat(np.array([1, 0]), [tries[1], tries[0]])
    centres = lo + rng.random((species.size, 3)) * (hi - lo)
    # The bed's beads, shrunk by their contact overlaps, are accepted first; the new beads,
    # grown by the largest such shrink, clear them (and each other) at their full radii.
    margin = _CONTACT_OVERLAP * radii_of.max()
    all_centres = np.concatenate([bed, centres])
    all_radii = np.concatenate([(1.0 - _CONTACT_OVERLAP) * bed_radii,
                                radii_of[species] + margin])
    cell = 2.0 * float(all_radii.max())
    grid = np.maximum(1, np.floor((hi - lo) / cell)).astype(np.int64)
    cell = float(np.max((hi - lo) / grid))
    capacity = int(math.ceil(1.5 * (cell / all_radii.min()) ** 3)) + 4
    heads = np.full((int(np.prod(grid)), capacity), -1, dtype=np.int64)
    accepted = np.zeros(all_radii.size, dtype=bool)
    if _rsa(all_centres, all_radii, lo, hi, cell, grid, capacity, heads, accepted) < 0:
        raise SimulationError("tube pour: a cell overflowed; this is a bug")
    if not accepted[:len(bed)].all():
        raise SimulationError(f"tube pour: the settled bed overlaps itself or a wall by more "
                              f"than {_CONTACT_OVERLAP:g} of a radius; raise youngs_modulus "
                              "or lower depth")
    new = accepted[len(bed):]
    fits = np.array([np.count_nonzero(new & (species == k)) for k in (0, 1)])
    fraction = min(1.0, float(np.min(fits[left > 0] / left[left > 0])))
    # Rounded up: each species that fits gives at least one bead, so the few large beads
    # are not the last left over, to be poured into a gap above a deep bed they cannot fit.
    keep = np.ceil(fraction * left - 1e-9).astype(np.int64)
    if keep.sum() == 0:
        keep = np.minimum(fits, left)
    chosen = np.concatenate([np.flatnonzero(new & (species == k))[:keep[k]] for k in (0, 1)])
    chosen = rng.permutation(chosen)  # no large-first order in the engine's input
    return centres[chosen], species[chosen].astype(np.int64)


def _truth_from_disk(writer: FolderWriter, spec: ExperimentSpec,
                     checkpoints: Path) -> pd.DataFrame:
    """truth.csv rows from the label images and profile records on disk (resume-safe)."""
    import json

    import cv2
    from rockrotate.grid import cell_counts
    from rockrotate.mixing import fraction_a, intensity_of_segregation

    from .protocol import TRIALS

    rows = []
    for trial in TRIALS:
        for index, phase in enumerate(spec.protocol(trial).schedule()):
            if phase.side is None:
                continue
            labels = cv2.imread(str(writer.label_path(trial, phase.side, phase.step)),
                                cv2.IMREAD_UNCHANGED)
            counts = cell_counts(labels, writer.grid)
            record = json.loads((checkpoints / f"{trial}_phase{index:03d}.json").read_text())
            rows.append(dict(trial=trial, side=phase.side, step=phase.step,
                             intensity_of_segregation=intensity_of_segregation(*counts),
                             fraction_a=fraction_a(*counts), **record))
    return pd.DataFrame.from_records(rows)

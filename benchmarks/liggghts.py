"""Run LIGGGHTS on the DEM reference scene and the single-collision cases; parse what it prints.

The scene, its exact initial state and the LIGGGHTS inputs live in the shared bench folder
(``/work/shared/bench`` unless ``$TWIN_BENCH_DIR`` says otherwise): ``gen_init.py`` is *called*
(in a temporary folder) to write the initial state, ``in.bench_liggghts`` is run for the settling
phase (``steps``) and, through its ``EXTRA`` variable, the packed phase; ``in.collision_liggghts``
for the three impacts. Throughput is particles x steps / LIGGGHTS's "Loop time" [s], per phase.

Python API::

    settle = run_settle(particles=20000, steps=20000, extra=5000, ranks=2)
    settle["phases"]        # [{"phase": "settling", "steps", "loop_time_s", "particle_steps_per_second"}, ...]
    settle["states"]        # bed measures of each final dump: h99_m, phi_slab, coordination, KE
    impact = run_collision("oblique", dt=1e-6)   # restitution, contact_time_s, vx_out, omega_y_out

Command line::

    python benchmarks/liggghts.py --json [--particles 20000] [--steps 20000] [--extra 5000]
                                  [--ranks 1 2] [--collisions] [--dts 1e-5 1e-6 1e-7]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from twin.analysis import coordination_number, h99, kinetic_energy, phi_slab
from twin.errors import SimulationError

BENCH_DIR = Path(os.environ.get("TWIN_BENCH_DIR", "/work/shared/bench"))
BOX = (0.06, 0.06, 0.24)  # [m], the reference scene (bench README)
RADIUS = 0.0015  # [m]
DENSITY = 1000.0  # [kg m^-3]
MASS = DENSITY * math.pi / 6.0 * (2 * RADIUS) ** 3  # [kg]
INERTIA = 0.4 * MASS * RADIUS ** 2  # [kg m^2]
COLLISION_CASES = {"wall": 0, "oblique": 1, "pair": 2}
INSTALL_HINT = ("apt-get install -y --no-install-recommends liggghts openmpi-bin "
                "(see the bench README)")

_LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


class LiggghtsError(RuntimeError):
    """LIGGGHTS is missing, failed, or printed something this module cannot read."""


def find_liggghts() -> str:
    """Path of the ``liggghts`` executable; raises LiggghtsError with the install line if absent."""
    path = shutil.which("liggghts")
    if path is None:
        raise LiggghtsError(f"LIGGGHTS is not installed (no 'liggghts' on PATH): {INSTALL_HINT}")
    return path


def liggghts_version() -> str:
    """The version banner LIGGGHTS prints, e.g. 'LIGGGHTS-PUBLIC 3.8.0, compiled ...'."""
    completed = subprocess.run([find_liggghts(), "-h"], capture_output=True, text=True,
                               cwd=tempfile.gettempdir(), check=False)
    match = re.search(r"\(Version (.*?)\)", completed.stdout)
    return match.group(1) if match else "unknown"


def _command(ranks: int) -> list[str]:
    executable = find_liggghts()
    if ranks == 1:
        return [executable]
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        raise LiggghtsError(f"mpirun is not installed, needed for ranks={ranks}: {INSTALL_HINT}")
    return [mpirun, "--allow-run-as-root", "-np", str(ranks), executable]


def _run(arguments: list[str], workdir: Path, log_name: str) -> str:
    """Run LIGGGHTS in ``workdir`` with its log in ``log_name``; returns the log text."""
    completed = subprocess.run(arguments + ["-log", log_name], cwd=workdir, capture_output=True,
                               text=True, check=False)
    log = workdir / log_name
    text = log.read_text() if log.exists() else completed.stdout
    if completed.returncode != 0 or "ERROR" in text:
        lines = [line for line in (text + completed.stderr).splitlines() if "ERROR" in line]
        reason = lines[0] if lines else f"exit status {completed.returncode}"
        raise LiggghtsError(f"LIGGGHTS failed in {workdir}: {reason}")
    return text


def load_average() -> float:
    """1-minute load average of the machine (a timing is only meaningful when it is ~0)."""
    return os.getloadavg()[0]


def write_initial_state(particles: int, workdir: Path) -> tuple[Path, Path]:
    """Call the shared ``gen_init.py`` in ``workdir``; returns the (.data, .csv) paths."""
    script = BENCH_DIR / "gen_init.py"
    if not script.exists():
        raise LiggghtsError(f"bench script not found: {script} (set TWIN_BENCH_DIR)")
    prefix = f"init_N{particles}"
    subprocess.run([sys.executable, str(script), str(particles), prefix], cwd=workdir, check=True,
                   capture_output=True, text=True)
    return workdir / f"{prefix}.data", workdir / f"{prefix}.csv"


def parse_log(text: str) -> list[dict]:
    """Every ``run`` in a LIGGGHTS log: its thermo table and its "Loop time" line.

    Returns
    -------
    list of dict
        ``{"columns": [...], "rows": ndarray (T, C), "loop_time_s", "procs", "steps", "atoms"}``
        in the order of the runs.
    """
    runs, columns, rows = [], None, []
    for line in text.splitlines():
        words = line.split()
        if words[:1] == ["Step"]:
            columns, rows = words, []
            continue
        match = _LOOP.match(line)
        if match:
            if columns is None:
                raise LiggghtsError("log has a 'Loop time' line without a thermo header")
            runs.append({"columns": columns, "rows": np.array(rows, dtype=float).reshape(-1, len(columns)),
                         "loop_time_s": float(match.group(1)), "procs": int(match.group(2)),
                         "steps": int(match.group(3)), "atoms": int(match.group(4))})
            columns = None
            continue
        if columns is not None and len(words) == len(columns):
            try:
                rows.append([float(word) for word in words])
            except ValueError:
                pass  # a warning or other text with the same number of words
    if not runs:
        raise LiggghtsError("no completed run ('Loop time' line) in the LIGGGHTS log")
    return runs


def read_dump(path: Path) -> dict[str, np.ndarray]:
    """Per-atom columns of a LAMMPS/LIGGGHTS custom dump (one snapshot), sorted by id."""
    lines = Path(path).read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
    names = lines[header].split()[2:]
    table = np.loadtxt(lines[header + 1:], ndmin=2)
    if table.shape[1] != len(names):
        raise LiggghtsError(f"{path}: {table.shape[1]} columns, header names {len(names)}")
    table = table[np.argsort(table[:, names.index("id")])]
    return {name: table[:, k] for k, name in enumerate(names)}


def bed_measures(dump: dict[str, np.ndarray]) -> dict:
    """H_99, phi_slab, coordination number and kinetic energies of a reference-scene dump."""
    positions = np.stack([dump["x"], dump["y"], dump["z"]], axis=1)
    velocities = np.stack([dump["vx"], dump["vy"], dump["vz"]], axis=1)
    spins = np.stack([dump["omegax"], dump["omegay"], dump["omegaz"]], axis=1)
    radii = dump["radius"]
    translational = kinetic_energy(velocities, MASS)
    try:
        slab = {"phi_slab": phi_slab(positions, radii, BOX)}
    except SimulationError as error:  # a small N gives a bed too shallow for the slab
        slab = {"phi_slab_error": str(error)}
    return {
        "particles": int(len(radii)),
        "h99_m": h99(positions[:, 2], radii),
        **slab,
        "coordination": coordination_number(positions, radii, BOX),
        "wall_contacts": int(np.count_nonzero(positions[:, 2] < radii)),
        "kinetic_energy_j": translational,
        "rotational_energy_j": kinetic_energy(velocities, MASS, angular_velocities=spins,
                                              inertia=INERTIA) - translational,
    }


def _phase(name: str, run: dict) -> dict:
    return {"phase": name, "steps": run["steps"], "particles": run["atoms"], "ranks": run["procs"],
            "loop_time_s": run["loop_time_s"],
            "particle_steps_per_second": run["atoms"] * run["steps"] / run["loop_time_s"]}


def run_settle(*, particles: int = 20000, steps: int = 20000, extra: int = 0, ranks: int = 1,
               thermo: int = 1000, dt: float = 1e-5, workdir: Path | None = None) -> dict:
    """Run ``in.bench_liggghts``: the settling phase, then ``extra`` packed-phase steps.

    Parameters
    ----------
    particles : int
        N of the reference scene (20,000 in the bench README).
    steps : int
        Settling steps (20,000 = 0.2 s at dt 1e-5 s).
    extra : int
        Packed-phase steps after the settling (the input's EXTRA; 0 = none).
    ranks : int
        MPI ranks (1 runs ``liggghts`` directly).
    thermo : int
        Thermo interval [steps]; must divide ``steps`` for the table to end at the dump.
    dt : float
        Time step [s].
    workdir : Path, optional
        Where inputs, logs and dumps go (kept); default a temporary folder (deleted).

    Returns
    -------
    dict
        ``phases`` (settling, packed: steps, loop time [s], particle-steps/s), ``states``
        (bed measures of each final dump, keyed by the simulated time in s), ``thermo``
        (columns and rows of every run), ``load_before``/``load_after`` (1-min load average).
    """
    if steps < 1 or extra < 0 or ranks < 1:
        raise ValueError(f"steps must be >= 1, extra >= 0, ranks >= 1, got {steps}, {extra}, {ranks}")
    with tempfile.TemporaryDirectory(prefix="liggghts_settle_") as scratch:
        folder = Path(workdir) if workdir is not None else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        data, _ = write_initial_state(particles, folder)
        shutil.copy(BENCH_DIR / "in.bench_liggghts", folder / "in.bench_liggghts")
        tag = f"N{particles}_r{ranks}"
        arguments = _command(ranks) + [
            "-in", "in.bench_liggghts", "-var", "NSTEPS", str(steps), "-var", "DATA", data.name,
            "-var", "TAG", tag, "-var", "EXTRA", str(extra), "-var", "THERMO", str(thermo),
            "-var", "DT", repr(dt)]
        load_before = load_average()
        log = _run(arguments, folder, f"log_{tag}.txt")
        load_after = load_average()
        result = collect_settle(folder, tag=tag, steps=steps, dt=dt, log=log)
        result.update({"particles": particles, "ranks": ranks, "extra_steps": extra,
                       "load_before": load_before, "load_after": load_after,
                       "command": " ".join(arguments), "liggghts": liggghts_version()})
        return result


def collect_settle(folder: Path, *, tag: str, steps: int, dt: float = 1e-5,
                   log: str | None = None) -> dict:
    """Phases and bed measures of a finished ``in.bench_liggghts`` run in ``folder``.

    Reads ``log_<tag>.txt`` (or the ``log`` text), ``final_<tag>.dump`` and, when the packed
    stage completed, ``final2_<tag>.dump``. A run stopped during its packed stage gives the
    settling phase only.
    """
    folder = Path(folder)
    runs = parse_log(log if log is not None else (folder / f"log_{tag}.txt").read_text())
    phases = [_phase("settling", runs[0])]
    states = {f"{steps * dt:.6g}": bed_measures(read_dump(folder / f"final_{tag}.dump"))}
    if len(runs) > 1:
        phases.append(_phase("packed", runs[1]))
        states[f"{(steps + runs[1]['steps']) * dt:.6g}"] = bed_measures(
            read_dump(folder / f"final2_{tag}.dump"))
    for run, state in zip(runs, states.values()):
        state["thermo_kinetic_energy_j"] = float(run["rows"][-1, run["columns"].index("KinEng")])
    return {"dt_s": dt, "settle_steps": steps, "phases": phases, "states": states,
            "ranks": runs[0]["procs"], "particles": runs[0]["atoms"],
            "thermo": [{"columns": run["columns"], "rows": run["rows"].tolist()} for run in runs]}


def _crossings(times: np.ndarray, gaps: np.ndarray) -> list[float]:
    """Times where ``gaps`` changes sign, by linear interpolation between steps [s]."""
    found = []
    for k in range(len(gaps) - 1):
        a, b = gaps[k], gaps[k + 1]
        if (a > 0.0) != (b > 0.0):
            found.append(times[k] + (times[k + 1] - times[k]) * a / (a - b))
    return found


def analyse_collision(case: str, table: dict[str, np.ndarray], *, radius: float = RADIUS) -> dict:
    """Restitution, contact time, rebound of one impact from the per-step thermo table.

    ``table`` holds ``t z1 vz1 fz1 x1 vx1 wy1 x2 vx2`` (the thermo header drops ``v_``) (in.collision_liggghts).
    e_n = -v_n,after / v_n,before; t_c between the two gap = 0 crossings; for the oblique case
    e_t = -v_c,after / v_c,before with the contact-point slip v_c = vx - R omega_y.
    """
    t = table["t"]
    if case == "pair":
        gaps = table["x2"] - table["x1"] - 2.0 * radius
        normal = table["vx2"] - table["vx1"]  # > 0 while separating
        force = np.full_like(t, np.nan)
    else:
        gaps = table["z1"] - radius
        normal = table["vz1"]
        force = table["fz1"]
    crossings = _crossings(t, gaps)
    if len(crossings) != 2 or gaps[-1] <= 0.0:
        raise LiggghtsError(f"{case}: expected one contact that ends before the last step, "
                            f"got {len(crossings)} gap crossings")
    result = {"case": case, "restitution": float(-normal[-1] / normal[0]),
              "contact_time_s": float(crossings[1] - crossings[0]),
              "peak_overlap_m": float(-gaps.min()),
              "vx_out": float(table["vx1"][-1]), "omega_y_out": float(table["wy1"][-1])}
    if case != "pair":
        result["peak_force_n"] = float(np.max(force))
        result["least_force_n"] = float(np.min(force))
    if case == "oblique":
        slip_in = table["vx1"][0] - radius * table["wy1"][0]
        slip_out = table["vx1"][-1] - radius * table["wy1"][-1]
        result["tangential_restitution"] = float(-slip_out / slip_in)
    return result


def run_collision(case: str, *, dt: float = 1e-5, duration: float = 4e-4,
                  workdir: Path | None = None) -> dict:
    """Run one case of ``in.collision_liggghts`` (wall, oblique, pair) at 1 m/s and analyse it.

    Parameters
    ----------
    case : str
        "wall" (normal sphere-wall), "oblique" (45 degrees), "pair" (head-on).
    dt : float
        Time step [s].
    duration : float
        Simulated time [s]; 4e-4 s covers the 10 um approach and a 1.7e-4 s contact.
    workdir : Path, optional
        Keep the log there; default a temporary folder.
    """
    if case not in COLLISION_CASES:
        raise ValueError(f"case must be one of {sorted(COLLISION_CASES)}, got {case!r}")
    steps = int(math.ceil(duration / dt - 1e-9))
    with tempfile.TemporaryDirectory(prefix="liggghts_collide_") as scratch:
        folder = Path(workdir) if workdir is not None else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(BENCH_DIR / "in.collision_liggghts", folder / "in.collision_liggghts")
        arguments = [find_liggghts(), "-in", "in.collision_liggghts",
                     "-var", "CASE", str(COLLISION_CASES[case]), "-var", "DT", repr(dt),
                     "-var", "NST", str(steps)]
        run = parse_log(_run(arguments, folder, f"log_{case}_{dt:g}.txt"))[0]
    table = {name: run["rows"][:, k] for k, name in enumerate(run["columns"])}
    result = analyse_collision(case, table)
    result.update({"dt_s": dt, "steps": steps, "command": " ".join(arguments)})
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=20000)
    parser.add_argument("--steps", type=int, default=20000, help="settling steps")
    parser.add_argument("--extra", type=int, default=5000, help="packed-phase steps (0: none)")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--collisions", action="store_true", help="also the impact cases")
    parser.add_argument("--dts", type=float, nargs="+", default=[1e-5, 1e-6, 1e-7],
                        help="time steps of the impact cases [s]")
    parser.add_argument("--workdir", type=Path, help="keep inputs, logs and dumps here")
    parser.add_argument("--json", action="store_true", help="print JSON (default: a table)")
    args = parser.parse_args(argv)
    try:
        find_liggghts()
        settles = [run_settle(particles=args.particles, steps=args.steps, extra=args.extra,
                              ranks=ranks,
                              workdir=args.workdir / f"settle_r{ranks}" if args.workdir else None)
                   for ranks in args.ranks]
        impacts = [run_collision(case, dt=dt, workdir=args.workdir)
                   for case in COLLISION_CASES for dt in args.dts] if args.collisions else []
    except LiggghtsError as error:
        print(f"liggghts: error: {error}", file=sys.stderr)
        return 1
    if args.json:
        for settle in settles:
            settle.pop("thermo")
        print(json.dumps({"settle": settles, "collisions": impacts}, indent=2))
        return 0
    for settle in settles:
        for phase in settle["phases"]:
            print(f"{phase['phase']:9s} N={phase['particles']} ranks={phase['ranks']} "
                  f"steps={phase['steps']} loop={phase['loop_time_s']:.2f} s "
                  f"-> {phase['particle_steps_per_second']:.4g} particle-steps/s "
                  f"(load {settle['load_before']:.2f}/{settle['load_after']:.2f})")
        for time, state in settle["states"].items():
            print(f"  t={time} s ranks={settle['ranks']}: H_99={state['h99_m']:.6f} m "
                  f"phi_slab={state.get('phi_slab', float('nan')):.4f} Z={state['coordination']:.2f} "
                  f"KE={state['kinetic_energy_j']:.4g} J")
    for impact in impacts:
        print(f"{impact['case']:8s} dt={impact['dt_s']:g}: e={impact['restitution']:.5f} "
              f"t_c={impact['contact_time_s']:.5g} s vx_out={impact['vx_out']:.5f} "
              f"omega_y_out={impact['omega_y_out']:.5g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

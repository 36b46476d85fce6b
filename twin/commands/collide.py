"""`twin collide`: a single impact (wall, pair or oblique) to check or calibrate a material.

Reproduces ``in.collision_liggghts`` / ``collision_analyze.py`` of the bench: no gravity,
the reference material, e_n = -v_n,after / v_n,before, the contact duration between the
two gap = 0 crossings (linear interpolation between steps), and for the oblique case the
rebound vx and spin omega_y.
"""
from __future__ import annotations

import json
import math


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "collide", help="single sphere-wall / sphere-sphere impact: restitution, contact time")
    parser.add_argument("--case", choices=("wall", "pair", "oblique"), default="wall",
                        help="normal wall impact, head-on pair, or 45-degree wall impact")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="approach speed [m/s] (relative speed for the pair)")
    parser.add_argument("--dt", type=float, default=1e-7, help="time step [s]")
    parser.add_argument("--restitution", type=float, default=None,
                        help="override the material's restitution e (default 0.5)")
    parser.add_argument("--allow-unsafe-dt", action="store_true",
                        help="accept a dt above the Rayleigh/Hertz limit")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=run)
    return parser


def _crossings(times, gaps):
    """Times [s] where the gap changes sign (linear interpolation between steps)."""
    out = []
    for k in range(1, len(gaps)):
        g0, g1 = gaps[k - 1], gaps[k]
        if (g0 > 0.0) != (g1 > 0.0):
            out.append(times[k - 1] + (times[k] - times[k - 1]) * g0 / (g0 - g1))
    return out


def run_collision(case: str, *, speed: float = 1.0, dt: float = 1e-7,
                  restitution: float | None = None, allow_unsafe_dt: bool = False) -> dict:
    """Simulate one impact and measure it.

    Returns
    -------
    dict
        case, speed [m/s], dt [s], restitution (measured e_n) [-], contact_time_s [s],
        hertz_time_s (elastic theory) [s], vx_out [m/s], omega_y_out [rad/s],
        slip_restitution (oblique e_t) [-], peak_force_n [N], peak_overlap_m [m], steps.
    """
    from dataclasses import replace

    import numpy as np

    from ..errors import SimulationError
    from ..scenes import REFERENCE_MATERIAL, collision_scene
    from ..timestep import effective_modulus, hertz_time

    if not (math.isfinite(speed) and speed > 0):
        raise SimulationError(f"--speed must be > 0 m/s, got {speed!r}")
    material = REFERENCE_MATERIAL if restitution is None else replace(
        REFERENCE_MATERIAL, restitution=restitution)
    scene = collision_scene(case, speed=speed, dt=dt, material=material,
                            allow_unsafe_dt=allow_unsafe_dt)
    sim = scene.simulation()
    r = float(scene.radii[0])
    mass = float(sim.state.mass[0])

    def gap():
        x = sim.positions
        if case == "pair":
            return x[1, 0] - x[0, 0] - 2.0 * r
        return x[0, 2] - r

    times, gaps, peak_force = [0.0], [gap()], 0.0
    y_star = effective_modulus(material, material)
    if case == "pair":
        t_h = hertz_time(effective_mass=0.5 * mass, effective_radius=0.5 * r,
                         effective_modulus=y_star, speed=speed)
    else:
        t_h = hertz_time(effective_mass=mass, effective_radius=r, effective_modulus=y_star,
                         speed=speed)
    max_steps = int(20 * (t_h + 2e-5 / speed) / dt) + 100
    separated_for = 0
    touched = False
    for _ in range(max_steps):
        sim.run(1)
        g = gap()
        times.append(sim.time)
        gaps.append(g)
        if g < 0.0:
            touched = True
            f = sim.forces
            peak_force = max(peak_force, abs(f[0, 0] if case == "pair" else f[0, 2]))
        elif touched:
            separated_for += 1
            if separated_for >= 3:
                break
    if not touched or separated_for == 0:
        raise SimulationError(f"no complete contact within {max_steps} steps of dt = {dt:g} s")
    cross = _crossings(times, gaps)
    v = sim.velocities
    w = sim.angular_velocities
    if case == "pair":
        v_before, v_after = -speed, v[1, 0] - v[0, 0]
    else:
        v_before, v_after = -speed, v[0, 2]
    result = {
        "case": case, "speed": speed, "dt": dt, "restitution_input": material.restitution,
        "restitution": -v_after / v_before,
        "contact_time_s": cross[1] - cross[0],
        "hertz_time_s": t_h,
        "vx_out": float(v[0, 0]),
        "omega_y_out": float(w[0, 1]),
        "peak_force_n": peak_force,
        "peak_overlap_m": -min(gaps),
        "steps": sim.step,
    }
    if case == "oblique":
        slip_before = speed
        result["slip_restitution"] = -(v[0, 0] - r * w[0, 1]) / slip_before
    return {k: (float(val) if isinstance(val, (float, np.floating)) else val)
            for k, val in result.items()}


def run(args) -> int:
    result = run_collision(args.case, speed=args.speed, dt=args.dt,
                           restitution=args.restitution, allow_unsafe_dt=args.allow_unsafe_dt)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:18s} {value:.6g}" if isinstance(value, float) else f"{key:18s} {value}")
    return 0

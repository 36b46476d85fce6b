"""Time-step limits: Rayleigh time and Hertz contact time of the actual species.

Rayleigh time (the formula of LIGGGHTS ``fix check/timestep/gran``, bench README):
``T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766)`` with ``G = E / (2 (1 + nu))``.

Elastic Hertz contact duration at impact speed v, for ``F = k d^(3/2)`` with
``k = 4/3 Y* sqrt(R*)``: ``t_H = 2 (5/4)^(2/5) I (m*/k)^(2/5) v^(-1/5)`` with
``I = int_0^1 (1 - x^(5/2))^(-1/2) dx = (2/5) B(2/5, 1/2)``, i.e.
``t_H = 2.868 (m*^2 / (R* Y*^2 v))^(1/5)`` (LIGGGHTS quotes 2.87).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

from .config import Integration, Material
from .errors import SimulationError

__all__ = ["rayleigh_time", "hertz_time", "effective_modulus", "effective_shear_modulus",
           "check_time_step", "time_step_limit"]

_HERTZ_INTEGRAL = 0.4 * math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)
HERTZ_CONSTANT = 2.0 * 1.25 ** 0.4 * _HERTZ_INTEGRAL * 0.75 ** 0.4  # = 2.86827


def effective_modulus(a: Material, b: Material) -> float:
    """Y* [Pa]: 1/Y* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b."""
    return 1.0 / ((1.0 - a.poisson_ratio ** 2) / a.youngs_modulus
                  + (1.0 - b.poisson_ratio ** 2) / b.youngs_modulus)


def effective_shear_modulus(a: Material, b: Material) -> float:
    """G* [Pa]: 1/G* = 2(2 - nu_a)(1 + nu_a)/E_a + 2(2 - nu_b)(1 + nu_b)/E_b."""
    return 1.0 / (2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / a.youngs_modulus
                  + 2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / b.youngs_modulus)


def rayleigh_time(radius: float, material: Material) -> float:
    """Rayleigh time T_R [s] of a bead of radius [m] of ``material``."""
    shear_modulus = material.youngs_modulus / (2.0 * (1.0 + material.poisson_ratio))
    return (math.pi * radius * math.sqrt(material.density / shear_modulus)
            / (0.1631 * material.poisson_ratio + 0.8766))


def hertz_time(*, effective_mass: float, effective_radius: float, effective_modulus: float,
               speed: float) -> float:
    """Elastic Hertz contact duration [s] for m* [kg], R* [m], Y* [Pa], impact speed [m/s]."""
    return HERTZ_CONSTANT * (effective_mass ** 2 / (effective_radius * effective_modulus ** 2
                                                     * speed)) ** 0.2


def time_step_limit(radii: Sequence[float], materials: Sequence[Material],
                    integration: Integration, wall_materials: Sequence[Material] = ()
                    ) -> tuple[float, str]:
    """Largest accepted dt [s] over the given species, and which criterion sets it.

    radii[s] and materials[s] describe species s (use the smallest radius of a species).
    The limit is min(rayleigh_fraction * T_R, hertz_fraction * t_H(max_speed)) over all
    species, species pairs (self-pairs use m* = m/2, R* = R/2) and bead-wall contacts
    (m* = m, R* = R, Y* from the bead and the wall material: a stiff wall shortens it).
    """
    best, why = math.inf, ""
    for r, mat in zip(radii, materials):
        limit = integration.rayleigh_fraction * rayleigh_time(r, mat)
        if limit < best:
            best, why = limit, (f"{integration.rayleigh_fraction:g} x Rayleigh time "
                                f"{rayleigh_time(r, mat):.4g} s")
    for ra, ma in zip(radii, materials):
        for rb, mb in zip(radii, materials):
            mass_a = ma.density * 4.0 / 3.0 * math.pi * ra ** 3
            mass_b = mb.density * 4.0 / 3.0 * math.pi * rb ** 3
            t_h = hertz_time(effective_mass=mass_a * mass_b / (mass_a + mass_b),
                             effective_radius=ra * rb / (ra + rb),
                             effective_modulus=effective_modulus(ma, mb),
                             speed=integration.max_speed)
            limit = integration.hertz_fraction * t_h
            if limit < best:
                best, why = limit, (f"{integration.hertz_fraction:g} x Hertz time {t_h:.4g} s "
                                    f"at {integration.max_speed:g} m/s")
    for r, mat in zip(radii, materials):
        for wall in wall_materials:
            t_h = hertz_time(effective_mass=mat.density * 4.0 / 3.0 * math.pi * r ** 3,
                             effective_radius=r, effective_modulus=effective_modulus(mat, wall),
                             speed=integration.max_speed)
            limit = integration.hertz_fraction * t_h
            if limit < best:
                best, why = limit, (f"{integration.hertz_fraction:g} x bead-wall Hertz time "
                                    f"{t_h:.4g} s at {integration.max_speed:g} m/s")
    return best, why


def check_time_step(radii: Sequence[float], materials: Sequence[Material],
                    integration: Integration, wall_materials: Sequence[Material] = ()) -> float:
    """Return the limit [s]; raise SimulationError if dt exceeds it (unless overridden)."""
    limit, why = time_step_limit(radii, materials, integration, wall_materials)
    if integration.dt > limit and not integration.allow_unsafe_dt:
        raise SimulationError(
            f"dt = {integration.dt:.4g} s exceeds the safe limit {limit:.4g} s "
            f"({why}); lower dt or set Integration(allow_unsafe_dt=True)")
    return limit

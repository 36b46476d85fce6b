"""Size-segregation theory of the paper, Eqs. 2-12 and 16, one vectorised function per equation.

Every function takes scalars or broadcastable arrays in SI units and returns ``numpy`` floats
or arrays. Symbols follow the paper: ``c`` is the mass (= volume, equal densities) fraction of
the small, segregating species [-]; ``d_bar = d_1 / d_2`` the size ratio small/large [-];
``k_t``, ``k_s`` the intrinsic and concentration-dependent segregation constants
K_T, K_S [s^-1]; ``beta = K_T R_1 / D`` and ``alpha = K_S R_1 / D`` their dimensionless forms.
Eq. 13 (the intensity of segregation) lives in :mod:`rockrotate.mixing`; Eqs. 14-15 (DEM
equations of motion) in the twin.

References
----------
"Granular mixing and segregation in zigzag chute flow", Phys. Rev. E 86, 061318 (2012);
Sec. III (Eqs. 2-12) and Sec. VII (Eq. 16).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .errors import RockrotateError

#: Savage's diffusivity prefactor, D = 0.01 R_1^2 gamma_dot (paper, before Eq. 11) [-].
SAVAGE_DIFFUSIVITY = 0.01
#: The paper's fitted constants for the rock-and-rotate experiments (Fig. 5a) [-].
PAPER_BETA = 0.2
PAPER_ALPHA = 4.0
#: The paper's fitted constants for the flipped-chute DEM (Sec. VII) [-].
PAPER_DEM_ALPHA = 3.5


def _f(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)


def size_ratio(small: ArrayLike, large: ArrayLike) -> np.ndarray:
    """Size ratio d_bar = d_1 / d_2 [-] (below Eq. 3).

    Parameters
    ----------
    small, large : array_like
        Diameters d_1 of the small and d_2 of the large beads [m] (any common unit).
    """
    small, large = _f(small), _f(large)
    if np.any(~(small > 0)) or np.any(~(large > 0)):
        raise RockrotateError(f"bead diameters must be > 0, got small={small}, large={large}")
    return small / large


def mean_diameter(d_small: ArrayLike, d_large: ArrayLike, c: ArrayLike) -> np.ndarray:
    """Mass-averaged diameter <d> = c d_1 + (1 - c) d_2 [m] (below Eq. 2)."""
    c = _f(c)
    return c * _f(d_small) + (1.0 - c) * _f(d_large)


def segregation_velocity_eq2(k: ArrayLike, d_small: ArrayLike, d_large: ArrayLike,
                             c: ArrayLike) -> np.ndarray:
    """Segregation velocity v_s = -K (d_1 - <d>) [m s^-1] (Eq. 2).

    ``k`` is the constant K [s^-1]; positive v_s points in the direction the small beads
    sink (with the paper's sign convention it is >= 0 for d_1 < d_2).
    """
    return -_f(k) * (_f(d_small) - mean_diameter(d_small, d_large, c))


def segregation_velocity_eq3(k: ArrayLike, d_large: ArrayLike, c: ArrayLike,
                             d_bar: ArrayLike) -> np.ndarray:
    """Segregation velocity v_s = -K d_2 (1 - c)(d_bar - 1) [m s^-1] (Eq. 3), equal to Eq. 2."""
    return -_f(k) * _f(d_large) * (1.0 - _f(c)) * (_f(d_bar) - 1.0)


def segregation_velocity(k_t: ArrayLike, k_s: ArrayLike, c: ArrayLike,
                         d_bar: ArrayLike) -> np.ndarray:
    """Segregation velocity v_s = [K_T + (1 - c) K_S](1 - c)(1 - d_bar) (Eq. 4).

    ``k_t`` and ``k_s`` carry the velocity unit (K d_2 of Eq. 3) [m s^-1]. v_s vanishes for
    d_bar = 1 and c = 1 and grows as c -> 0.
    """
    c = _f(c)
    return (_f(k_t) + (1.0 - c) * _f(k_s)) * (1.0 - c) * (1.0 - _f(d_bar))


def segregation_flux_eq5(v_s: ArrayLike, c: ArrayLike) -> np.ndarray:
    """Segregation flux J_s = v_s c [m s^-1] (Eq. 5)."""
    return _f(v_s) * _f(c)


def segregation_flux(k_t: ArrayLike, k_s: ArrayLike, c: ArrayLike,
                     d_bar: ArrayLike) -> np.ndarray:
    """Segregation flux J_s = [K_T + (1 - c) K_S](1 - d_bar) c (1 - c) [m s^-1] (Eq. 6).

    Zero for d_bar = 1 and for c = 0 or c = 1.
    """
    c = _f(c)
    return (_f(k_t) + (1.0 - c) * _f(k_s)) * (1.0 - _f(d_bar)) * c * (1.0 - c)


def segregation_time(radius_small: ArrayLike, k_t: ArrayLike, k_s: ArrayLike, c: ArrayLike,
                     d_bar: ArrayLike) -> np.ndarray:
    """Characteristic segregation time t_s = R_1 / v_s [s] (Eq. 8).

    ``radius_small`` R_1 [m]; ``k_t``, ``k_s`` [m s^-1] as in :func:`segregation_velocity`.
    Infinite (no segregation) where v_s = 0.
    """
    v_s = segregation_velocity(k_t, k_s, c, d_bar)
    with np.errstate(divide="ignore"):
        return np.where(v_s > 0, _f(radius_small) / np.where(v_s > 0, v_s, 1.0), np.inf)


def peclet_dimensional(k_t: ArrayLike, k_s: ArrayLike, c: ArrayLike, d_bar: ArrayLike,
                       radius_small: ArrayLike, diffusivity: ArrayLike) -> np.ndarray:
    """Segregation Peclet number Pe = v_s R_1 / D [-] (Eq. 9).

    ``diffusivity`` D [m^2 s^-1]; other arguments as in :func:`segregation_time`.
    """
    return segregation_velocity(k_t, k_s, c, d_bar) * _f(radius_small) / _f(diffusivity)


def model_constant(beta: ArrayLike, alpha: ArrayLike, c: ArrayLike) -> np.ndarray:
    """The combination K = beta + (1 - c) alpha [-] that Eqs. 10-12 and 16 depend on.

    At a fixed concentration only this combination is observable (see :mod:`rockrotate.fit`).
    """
    return _f(beta) + (1.0 - _f(c)) * _f(alpha)


def peclet(beta: ArrayLike, alpha: ArrayLike, c: ArrayLike, d_bar: ArrayLike) -> np.ndarray:
    """Segregation Peclet number Pe = [beta + (1 - c) alpha](1 - c)(1 - d_bar) [-] (Eq. 10)."""
    return model_constant(beta, alpha, c) * (1.0 - _f(c)) * (1.0 - _f(d_bar))


def segregation_time_sheared(shear_rate: ArrayLike, beta: ArrayLike, alpha: ArrayLike,
                             c: ArrayLike, d_bar: ArrayLike) -> np.ndarray:
    """t_s = R_1^2 / (D Pe) = 100 / (Pe gamma_dot) [s] with D = 0.01 R_1^2 gamma_dot (Eq. 11).

    ``shear_rate`` gamma_dot [s^-1]. Infinite where Pe = 0.
    """
    rate = SAVAGE_DIFFUSIVITY * peclet(beta, alpha, c, d_bar) * _f(shear_rate)
    with np.errstate(divide="ignore"):
        return np.where(rate > 0, 1.0 / np.where(rate > 0, rate, 1.0), np.inf)


def critical_frequency(shear_rate: ArrayLike, beta: ArrayLike, alpha: ArrayLike, c: ArrayLike,
                       d_bar: ArrayLike) -> np.ndarray:
    """Critical forcing frequency f_c = 0.01 gamma_dot (1 - d_bar)(1 - c)[beta + (1 - c) alpha]
    [s^-1] (Eq. 12), i.e. 1 / t_s of Eq. 11."""
    return SAVAGE_DIFFUSIVITY * _f(shear_rate) * peclet(beta, alpha, c, d_bar)


def tube_shear_rate(mean_velocity: ArrayLike, height: ArrayLike) -> np.ndarray:
    """Shear rate of a linear velocity profile, gamma_dot = 2 U_bar / H [s^-1] (before Eq. 16).

    ``mean_velocity`` U_bar [m s^-1]; ``height`` H, the flow height [m].
    """
    return 2.0 * _f(mean_velocity) / _f(height)


def forcing_frequency(mean_velocity: ArrayLike, length: ArrayLike) -> np.ndarray:
    """Effective forcing frequency of the tube, f = 2 U_bar / L [s^-1] (before Eq. 16)."""
    return 2.0 * _f(mean_velocity) / _f(length)


def frequency_ratio(length: ArrayLike, height: ArrayLike, d_bar: ArrayLike, c: ArrayLike,
                    beta: ArrayLike = PAPER_BETA, alpha: ArrayLike = PAPER_ALPHA) -> np.ndarray:
    """f / f_c = 100 H / ([beta + (1 - c) alpha] L (1 - c)(1 - d_bar)) [-] (Eq. 16).

    Parameters
    ----------
    length, height : array_like
        Tube length L and flow height H [m] (only L/H matters).
    d_bar, c : array_like
        Size ratio and concentration of small beads [-].
    beta, alpha : array_like, optional
        Model constants [-]; defaults are the paper's Fig. 5a fit (0.2, 4).

    Returns
    -------
    ndarray
        f/f_c; > 1 predicts mixing, < 1 segregation; infinite where Pe = 0.
    """
    pe = peclet(beta, alpha, c, d_bar) * _f(length)
    with np.errstate(divide="ignore"):
        return np.where(pe > 0, 100.0 * _f(height) / np.where(pe > 0, pe, 1.0), np.inf)


def boundary_aspect_ratio(d_bar: ArrayLike, c: ArrayLike, beta: ArrayLike = PAPER_BETA,
                          alpha: ArrayLike = PAPER_ALPHA) -> np.ndarray:
    """Tube aspect ratio L/H at the mixed/segregated boundary, f/f_c = 1 in Eq. 16 [-].

    L/H = 100 / ([beta + (1 - c) alpha](1 - c)(1 - d_bar)); shorter tubes mix, longer ones
    segregate (the curve of Fig. 5a). Infinite where Pe = 0.
    """
    pe = peclet(beta, alpha, c, d_bar)
    with np.errstate(divide="ignore"):
        return np.where(pe > 0, 100.0 / np.where(pe > 0, pe, 1.0), np.inf)


def predicted_outcome(f_over_fc: float) -> str:
    """``"mixed"`` when f/f_c > 1, else ``"segregated"`` (Sec. VII)."""
    return "mixed" if float(f_over_fc) > 1.0 else "segregated"

"""Synthetic I_s series with known answers for the series/classify/fit tests.

Each (trial, side) series relaxes exponentially from ``start`` to its equilibrium ``level``
with time constant ``tau`` [steps] and carries AR(1) noise of stationary standard deviation
``noise`` and lag-1 correlation ``rho`` — the structure of rock-to-rock I_s fluctuations
(each photograph shares most beads with the previous one).
"""
import numpy as np
import pandas as pd


def ar1_noise(n, rng, *, noise, rho):
    """Stationary AR(1) noise of standard deviation ``noise`` and lag-1 correlation ``rho``."""
    e = np.empty(n)
    w = rng.standard_normal(n) * noise * np.sqrt(1.0 - rho**2)
    e[0] = rng.standard_normal() * noise
    for i in range(1, n):
        e[i] = rho * e[i - 1] + w[i]
    return e


def relaxing_series(level, n, rng, *, noise=0.01, rho=0.3, start=0.05, tau=2.0):
    k = np.arange(n)
    return level + (start - level) * np.exp(-k / tau) + ar1_noise(n, rng, noise=noise, rho=rho)


#: Equilibrium levels (rock_rotate left, right; control left, right) of the known cases,
#: shaped like Figs. 2-4: mixed drops to a quarter of control, boundary has one side mixed.
CASES = {
    "mixed": (0.10, 0.11, 0.40, 0.36),
    "segregated": (0.40, 0.38, 0.40, 0.41),
    "boundary": (0.12, 0.35, 0.40, 0.39),
}


def experiment_table(levels, *, n=15, seed=0, scale=1.0, **kwargs):
    """Per-image table of one synthetic experiment; ``scale`` multiplies every I_s."""
    rng = np.random.default_rng(seed)
    keys = [("rock_rotate", "left"), ("rock_rotate", "right"), ("control", "left"),
            ("control", "right")]
    rows = []
    for (trial, side), level in zip(keys, levels):
        for step, value in enumerate(relaxing_series(level, n, rng, **kwargs)):
            rows.append({"trial": trial, "side": side, "step": step,
                         "intensity_of_segregation": scale * value})
    return pd.DataFrame(rows)

"""The exception type the twin raises for bad parameters and unsafe simulations."""
from __future__ import annotations

from typing import Any

from rockrotate.errors import check as _check_with


class SimulationError(ValueError):
    """A one-line error naming the parameter, bead or wall and the bad value."""


def check(name: str, value: Any, ok: bool, expected: str) -> None:
    """Raise ``SimulationError("<name> must be <expected>, got <value!r>")`` unless ``ok``."""
    _check_with(name, value, ok, expected, SimulationError)

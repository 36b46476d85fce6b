"""The one exception type rockrotate raises for bad input or unmeasurable data."""
from __future__ import annotations

from typing import Any


class RockrotateError(ValueError):
    """A one-line, user-facing error that names the file or parameter and the bad value."""


def check(name: str, value: Any, ok: bool, expected: str,
          error: type[ValueError] = RockrotateError) -> None:
    """Raise ``error("<name> must be <expected>, got <value!r>")`` unless ``ok``.

    The one parameter check of every config dataclass (rockrotate and twin); NaN fails
    every comparison, so ``ok`` is False for it and NaN is rejected too.
    """
    if not ok:
        raise error(f"{name} must be {expected}, got {value!r}")

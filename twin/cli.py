"""Command-line interface: ``twin <command> ...``; the only place that exits."""
from __future__ import annotations

import sys

from rockrotate.cli import build_parser as _build_parser
from rockrotate.cli import run_commands
from rockrotate.errors import RockrotateError

from .errors import SimulationError

COMMANDS = ("collide", "bench", "experiment", "sweep", "rephotograph")
DESCRIPTION = "DEM digital twin of the rock-and-rotate experiment."


def build_parser():
    """The twin parser: one sub-command per module in ``twin.commands``."""
    return _build_parser("twin", description=DESCRIPTION, package="twin.commands",
                         commands=COMMANDS)


def main(argv: list[str] | None = None) -> int:
    """Run the twin CLI; returns the exit code (0 ok, 1 error, 2 usage, 3 some runs failed)."""
    return run_commands(build_parser(), argv, (SimulationError, RockrotateError))


if __name__ == "__main__":
    sys.exit(main())

"""Command-line interface: ``twin <command> ...``; the only place that exits."""
from __future__ import annotations

import argparse
import importlib
import sys

from rockrotate.errors import RockrotateError

from . import __version__
from .errors import SimulationError

COMMANDS = ("collide", "bench", "experiment", "sweep")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twin", description="DEM digital twin of the rock-and-rotate experiment.")
    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"twin.commands.{name}").add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 error, 2 usage, 3 some runs failed)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except (SimulationError, RockrotateError, FileNotFoundError, PermissionError) as error:
        if args.debug:
            raise
        print(f"twin: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

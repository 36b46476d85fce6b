"""Command-line interface: ``rockrotate <command> ...``; the only place that exits."""
from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .errors import RockrotateError

COMMANDS = ("measure", "analyze", "predict", "fit", "diagram")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rockrotate",
        description="Intensity of segregation from rock-and-rotate tube photographs, "
        "verdicts, theory (Eqs. 2-16) and reports.",
    )
    parser.add_argument("--version", action="version", version=f"rockrotate {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"rockrotate.commands.{name}").add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 error, 2 usage, 3 some inputs failed)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except (RockrotateError, FileNotFoundError, PermissionError, IsADirectoryError) as error:
        if args.debug:
            raise
        print(f"rockrotate: error: {_one_line(error)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("rockrotate: interrupted", file=sys.stderr)
        return 130


def _one_line(error: BaseException) -> str:
    text = str(error) or type(error).__name__
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())

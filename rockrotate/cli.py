"""Command-line interface: ``rockrotate <command> ...``; the only place that exits.

:func:`run_commands` is the one CLI driver, shared with ``twin.cli``.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import RockrotateError

COMMANDS = ("measure", "analyze", "predict", "fit", "diagram")
DESCRIPTION = ("Intensity of segregation from rock-and-rotate tube photographs, "
               "verdicts, theory (Eqs. 2-16) and reports.")


def build_parser(prog: str = "rockrotate", *, description: str = DESCRIPTION,
                 package: str = "rockrotate.commands",
                 commands: Sequence[str] = COMMANDS) -> argparse.ArgumentParser:
    """The parser: one sub-command per module ``<package>.<name>`` (its ``add_parser``)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"{prog} {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in commands:
        importlib.import_module(f"{package}.{name}").add_parser(subparsers)
    return parser


def run_commands(parser: argparse.ArgumentParser, argv: list[str] | None,
                 errors: tuple[type[BaseException], ...]) -> int:
    """Parse ``argv`` and run the chosen handler; one-line messages for ``errors``.

    Returns the exit code: 0 ok, 1 error, 2 usage (argparse), 3 some inputs failed, 130
    interrupted.
    """
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except (*errors, FileNotFoundError, PermissionError, IsADirectoryError) as error:
        if args.debug:
            raise
        message = " ".join((str(error) or type(error).__name__).split())
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    """Run the rockrotate CLI; returns the exit code."""
    return run_commands(build_parser(), argv, (RockrotateError,))


if __name__ == "__main__":
    sys.exit(main())

"""`rockrotate measure` (placeholder until implemented)."""
from ..errors import RockrotateError


def add_parser(subparsers):
    parser = subparsers.add_parser("measure", help="(not implemented yet)")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    raise RockrotateError("'rockrotate measure' is not implemented yet")

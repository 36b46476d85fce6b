"""`rockrotate diagram` (placeholder until implemented)."""
from ..errors import RockrotateError


def add_parser(subparsers):
    parser = subparsers.add_parser("diagram", help="(not implemented yet)")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    raise RockrotateError("'rockrotate diagram' is not implemented yet")

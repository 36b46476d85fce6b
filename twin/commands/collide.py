"""`twin collide` (placeholder until implemented)."""
from ..errors import SimulationError


def add_parser(subparsers):
    parser = subparsers.add_parser("collide", help="(not implemented yet)")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    raise SimulationError("'twin collide' is not implemented yet")

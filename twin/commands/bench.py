"""`twin bench` (placeholder until implemented)."""
from ..errors import SimulationError


def add_parser(subparsers):
    parser = subparsers.add_parser("bench", help="(not implemented yet)")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    raise SimulationError("'twin bench' is not implemented yet")

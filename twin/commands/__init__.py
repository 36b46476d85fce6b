"""twin CLI sub-commands: each module has ``add_parser(subparsers)`` and ``run(args) -> int``.

Handlers return an exit code and raise :class:`twin.errors.SimulationError` (or
``rockrotate.errors.RockrotateError``) for a one-line error; heavy imports go inside ``run``.
"""

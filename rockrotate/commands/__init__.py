"""CLI sub-commands: each module has ``add_parser(subparsers)`` and a handler ``run(args) -> int``.

Handlers never call ``sys.exit``; they return 0 on success, 3 when some files in a batch failed,
and raise :class:`rockrotate.errors.RockrotateError` for a one-line error (exit 1, see ``cli.py``).
Heavy imports go inside ``run`` so that ``rockrotate --help`` stays fast.
"""

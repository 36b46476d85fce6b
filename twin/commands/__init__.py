"""twin CLI sub-commands: each module has ``add_parser(subparsers)`` and ``run(args) -> int``.

Handlers return an exit code and raise :class:`twin.errors.SimulationError` (or
``rockrotate.errors.RockrotateError``) for a one-line error; heavy imports go inside ``run``.
"""


def add_scene_arguments(parser) -> None:
    """The scene and engine options that ``twin experiment`` and ``twin sweep`` share (the
    same flags, defaults and help in both)."""
    parser.add_argument("--height-cm", type=float, default=1.8, help="flow height [cm] (1.8)")
    parser.add_argument("--concentration", type=float, default=0.5,
                        help="input fraction of small beads by volume (0.5)")
    parser.add_argument("--rock-deg", type=float, default=30.0,
                        help="DEM rungs: rock angle of the protocol [deg] (30, the paper's; "
                        "in (0, 60)); the continuum rung's legs do not depend on it")
    parser.add_argument("--youngs-mpa", type=float, default=None,
                        help="DEM rungs: bead Young's modulus [MPa] (tube: 30, Table II; "
                        "periodic: 3, softened)")
    parser.add_argument("--slice-cm", type=float, default=6.0,
                        help="periodic rung: length of the periodic slice [cm] (6)")
    parser.add_argument("--depth", type=float, default=None,
                        help="tube rung: pour the fill in layers until its beads fill this "
                        "fraction of the tube side at solid fraction 0.6, in (0, 1) (0.7, "
                        "nearly as deep as the periodic rung's 0.8)")
    parser.add_argument("--threads", type=int, default=None,
                        help="DEM rungs: engine threads (tube: 2; periodic: 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")

"""`twin rephotograph`: photograph a finished periodic run again, without re-simulating."""
from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "rephotograph", help="photograph a finished periodic run again from its checkpoints",
        description="Rebuild a finished periodic-rung run's slice from its twin.toml, render "
        "every leg's end state (EXP/checkpoints) and the settled fill again with the run's "
        "camera as the current renderer reads it, changed by the options given, and write "
        "them with their label images, truth.csv and experiment.toml into OUT, a folder "
        "`rockrotate analyze` reads. No DEM time step is taken: seconds per run.")
    parser.add_argument("run", help="finished periodic run (twin experiment --fidelity periodic)")
    parser.add_argument("--out", required=True, help="experiment folder to write")
    parser.add_argument("--px-per-mm", type=float, default=None, help="camera scale")
    parser.add_argument("--jpeg-quality", type=int, default=None,
                        help="JPEG quality (0: PNG photographs)")
    parser.add_argument("--noise", type=float, default=None,
                        help="sensor noise [grey levels of 255]")
    parser.add_argument("--wall-mm", type=float, default=None,
                        help="width of the tube wall's rim around the interior [mm] (0: none)")
    parser.add_argument("--tilt-in-image", action="store_true",
                        help="show the tube rocked by its rock angle")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    import dataclasses
    import sys
    from pathlib import Path

    from ..errors import SimulationError
    from ..periodic import rephotograph, run_camera
    from ..units import MM

    camera = run_camera(Path(args.run))
    changes = {name: value for name, value in (
        ("px_per_mm", args.px_per_mm), ("jpeg_quality", args.jpeg_quality),
        ("noise_sigma", args.noise),
        ("wall_thickness", None if args.wall_mm is None else args.wall_mm * MM),
        ("tilt_in_image", True if args.tilt_in_image else None)) if value is not None}
    try:
        camera = dataclasses.replace(camera, **changes)
    except (TypeError, ValueError) as error:
        raise SimulationError(f"camera options: {error}") from None
    out = rephotograph(args.run, args.out, camera=camera)
    print(f"{out}: photographed again from {args.run}", file=sys.stderr)
    return 0

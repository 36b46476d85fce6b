"""`twin experiment`: one synthetic rock-and-rotate experiment into an experiment folder."""
from __future__ import annotations

from . import add_scene_arguments


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "experiment", help="simulate one rock-and-rotate experiment (both trials) into a folder",
        description="Simulate both trials of one tube and mixture and write EXP: truth.csv "
        "(trial, side, step, I_s, row profiles), twin.toml (every parameter, seed, version), "
        "verdict.json and experiment.toml; with --photographs (always at the periodic and tube "
        "rungs) also the photographs in the layout `rockrotate analyze` reads. The periodic "
        "rung runs the DEM engine in a short periodic slice of the tube (minutes), the tube "
        "rung in the whole tube (hours for long tubes); both resume from their last "
        "photograph.")
    parser.add_argument("--small-mm", type=float, required=True, help="small bead diameter [mm]")
    parser.add_argument("--large-mm", type=float, required=True, help="large bead diameter [mm]")
    parser.add_argument("--length-cm", type=float, required=True, help="tube length [cm]")
    parser.add_argument("--rocks", type=int, default=None,
                        help="rocks per trial (12; 60 at the continuum rung, whose control "
                        "needs 40-60 legs to plateau in a 46 cm tube)")
    parser.add_argument("--fidelity", choices=("continuum", "periodic", "tube"),
                        default="continuum",
                        help="model rung (continuum)")
    parser.add_argument("--seed", type=int, default=1, help="seed of every random thing (1)")
    parser.add_argument("--photographs", action="store_true",
                        help="also render photographs (wall layers following the model's "
                        "profiles) into rock_rotate/ and control/")
    parser.add_argument("--px-per-mm", type=float, default=5.0, help="camera scale (5)")
    parser.add_argument("--jpeg-quality", type=int, default=92, help="JPEG quality (92)")
    parser.add_argument("--noise", type=float, default=2.0,
                        help="sensor noise [grey levels of 255] (2)")
    parser.add_argument("--tilt-in-image", action="store_true",
                        help="show the tube rocked by its rock angle in the photographs")
    parser.add_argument("--restitution", type=float, default=0.5,
                        help="DEM rungs: coefficient of restitution (0.5)")
    parser.add_argument("--fill", type=float, default=None,
                        help="tube rung: one packing of this fraction of the engine's sites "
                        "instead of the poured bed (0.5 settles to about 0.1 of the side, too "
                        "shallow for `rockrotate analyze` to measure); periodic rung: "
                        "settled bed depth over the tube side (0.8)")
    parser.add_argument("--out", required=True, help="experiment folder to write")
    add_scene_arguments(parser)
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    import sys

    from ..experiments import (ExperimentSpec, require_fidelity, require_rock_angle,
                               write_continuum_experiment)
    from ..periodic import PeriodicConfig, periodic_experiment
    from ..render import Camera
    from ..sweep import CONTINUUM_ROCKS
    from ..tube_rung import DEFAULT_DEPTH, TubeConfig, require_tube_bed, tube_experiment
    from ..units import CM

    require_fidelity(args.fidelity, available=("continuum", "periodic", "tube"))
    require_tube_bed(args.fidelity, depth=args.depth,
                     fill=args.fill if args.fidelity == "tube" else None)
    require_rock_angle(args.fidelity, args.rock_deg)
    rocks = args.rocks if args.rocks is not None else (
        CONTINUUM_ROCKS if args.fidelity == "continuum" else 12)
    spec = ExperimentSpec(small_mm=args.small_mm, large_mm=args.large_mm,
                          length_cm=args.length_cm, height_cm=args.height_cm,
                          concentration=args.concentration, rocks=rocks,
                          fidelity=args.fidelity, seed=args.seed, rock_deg=args.rock_deg)
    photographs = args.photographs or args.fidelity != "continuum"
    camera = Camera(px_per_mm=args.px_per_mm, jpeg_quality=args.jpeg_quality,
                    noise_sigma=args.noise, tilt_in_image=args.tilt_in_image,
                    seed=args.seed) if photographs else None
    bar = None
    if photographs and not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=2 * rocks, desc="photographs", unit="photo", file=sys.stderr)
    progress = None if bar is None else bar.update
    try:
        if args.fidelity == "tube":
            youngs_mpa = 30.0 if args.youngs_mpa is None else args.youngs_mpa
            if args.fill is not None:  # one packing, explicitly
                bed = {"fill": args.fill, "depth": None}
            else:
                bed = {"depth": DEFAULT_DEPTH if args.depth is None else args.depth}
            config = TubeConfig(youngs_modulus=youngs_mpa * 1e6,
                                restitution=args.restitution, threads=args.threads or 2,
                                **bed)
            verdict = tube_experiment(spec, args.out, tube_config=config, camera=camera,
                                      progress=progress)
        elif args.fidelity == "periodic":
            youngs_mpa = 3.0 if args.youngs_mpa is None else args.youngs_mpa
            config = PeriodicConfig(youngs_modulus=youngs_mpa * 1e6,
                                    restitution=args.restitution,
                                    fill=0.8 if args.fill is None else args.fill,
                                    slice_length=args.slice_cm * CM,
                                    threads=args.threads or 1)
            verdict = periodic_experiment(spec, args.out, config=config, camera=camera,
                                          progress=progress)
        else:
            verdict = write_continuum_experiment(spec, args.out, photographs=photographs,
                                                 camera=camera, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    print(f"{args.out}: {spec.name}, {args.fidelity} rung, {rocks} rocks per trial at "
          f"{spec.rock_deg:g} deg -> "
          f"verdict {verdict['verdict']}", file=sys.stderr)
    return 0

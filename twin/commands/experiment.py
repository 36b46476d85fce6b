"""`twin experiment`: one synthetic rock-and-rotate experiment into an experiment folder."""
from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "experiment", help="simulate one rock-and-rotate experiment (both trials) into a folder",
        description="Simulate both trials of one tube and mixture and write EXP: truth.csv "
        "(trial, side, step, I_s, row profiles), twin.toml (every parameter, seed, version), "
        "verdict.json and experiment.toml; with --photographs also the photographs in the "
        "layout `rockrotate analyze` reads.")
    parser.add_argument("--small-mm", type=float, required=True, help="small bead diameter [mm]")
    parser.add_argument("--large-mm", type=float, required=True, help="large bead diameter [mm]")
    parser.add_argument("--length-cm", type=float, required=True, help="tube length [cm]")
    parser.add_argument("--height-cm", type=float, default=1.8, help="flow height [cm] (1.8)")
    parser.add_argument("--concentration", type=float, default=0.5,
                        help="input fraction of small beads by volume (0.5)")
    parser.add_argument("--rocks", type=int, default=None,
                        help="rocks per trial (12; 30 at the continuum rung, whose control "
                        "needs ~30 legs to plateau in a 46 cm tube)")
    parser.add_argument("--fidelity", choices=("continuum", "periodic", "tube"),
                        default="continuum", help="model rung (continuum)")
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
    parser.add_argument("--out", required=True, help="experiment folder to write")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    import sys

    from ..experiments import ExperimentSpec, require_fidelity, write_continuum_experiment
    from ..render import Camera
    from ..sweep import CONTINUUM_ROCKS

    require_fidelity(args.fidelity)
    rocks = args.rocks if args.rocks is not None else (
        CONTINUUM_ROCKS if args.fidelity == "continuum" else 12)
    spec = ExperimentSpec(small_mm=args.small_mm, large_mm=args.large_mm,
                          length_cm=args.length_cm, height_cm=args.height_cm,
                          concentration=args.concentration, rocks=rocks,
                          fidelity=args.fidelity, seed=args.seed)
    camera = Camera(px_per_mm=args.px_per_mm, jpeg_quality=args.jpeg_quality,
                    noise_sigma=args.noise, tilt_in_image=args.tilt_in_image,
                    seed=args.seed) if args.photographs else None
    bar = None
    if args.photographs and not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=2 * rocks, desc="photographs", unit="photo", file=sys.stderr)
    try:
        verdict = write_continuum_experiment(spec, args.out, photographs=args.photographs,
                                             camera=camera,
                                             progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    print(f"{args.out}: {spec.name}, {args.fidelity} rung, {rocks} rocks per trial -> "
          f"verdict {verdict['verdict']}", file=sys.stderr)
    return 0

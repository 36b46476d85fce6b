"""`twin sweep`: Table I (or any grid of pairs and lengths) into a summary.csv."""
from __future__ import annotations

from . import add_scene_arguments


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "sweep", help="simulate a grid of size ratios and tube lengths (Table I by default)",
        description="Run one synthetic experiment per (size pair, length); finished runs are "
        "skipped on restart; DIR/summary.csv has the columns of `rockrotate analyze --batch`.")
    parser.add_argument("--size-ratios", nargs="+", default=None, metavar="PAIR",
                        help="SMALL/LARGE in mm (e.g. 3/5) or ratios (e.g. 0.6, large bead "
                        "--large-mm); default Table I: 2/5 2/4 3/5 2/3 3/4")
    parser.add_argument("--large-mm", type=float, default=5.0,
                        help="large bead for bare ratios [mm] (5)")
    parser.add_argument("--lengths-cm", nargs="+", type=float, default=None, metavar="L",
                        help="tube lengths [cm]; default Table I: 46 76 130 185 246")
    parser.add_argument("--rocks", type=int, default=None,
                        help="rocks per trial (60 at the continuum rung, else 12)")
    parser.add_argument("--fidelity", choices=("continuum", "periodic", "tube"),
                        default="continuum",
                        help="model rung (continuum; periodic runs the DEM in a short periodic "
                        "slice, minutes per run; tube runs it in the whole tube, hours per "
                        "long tube)")
    parser.add_argument("--seed", type=int, default=1, help="seed (1)")
    parser.add_argument("--out", required=True, help="sweep folder (runs/ and summary.csv)")
    parser.add_argument("--workers", type=int, default=1,
                        help="local worker processes for the per-run work (1)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="dask.distributed scheduler to run on instead of local workers")
    add_scene_arguments(parser)
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    import sys
    import time

    from ..experiments import require_fidelity, require_rock_angle
    from ..sweep import (TABLE_ONE_LENGTHS_CM, TABLE_ONE_PAIRS, parse_size_ratios, run_sweep,
                         sweep_specs)
    from ..tube_rung import require_tube_bed

    require_fidelity(args.fidelity, available=("continuum", "periodic", "tube"))
    require_rock_angle(args.fidelity, args.rock_deg)
    require_tube_bed(args.fidelity, depth=args.depth)
    pairs = (TABLE_ONE_PAIRS if args.size_ratios is None
             else parse_size_ratios(args.size_ratios, large_mm=args.large_mm))
    lengths = TABLE_ONE_LENGTHS_CM if args.lengths_cm is None else args.lengths_cm
    specs = sweep_specs(pairs, lengths, height_cm=args.height_cm,
                        concentration=args.concentration, rocks=args.rocks,
                        fidelity=args.fidelity, seed=args.seed, rock_deg=args.rock_deg)
    start = time.perf_counter()
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), desc="runs", unit="run", file=sys.stderr)
    try:
        tube_config = periodic_config = None
        if args.fidelity == "tube":
            from ..tube_rung import DEFAULT_DEPTH, TubeConfig

            tube_config = TubeConfig(
                youngs_modulus=(30.0 if args.youngs_mpa is None else args.youngs_mpa) * 1e6,
                depth=DEFAULT_DEPTH if args.depth is None else args.depth,
                threads=args.threads or 2)
        elif args.fidelity == "periodic":
            from ..periodic import PeriodicConfig
            from ..units import CM

            periodic_config = PeriodicConfig(
                youngs_modulus=(3.0 if args.youngs_mpa is None else args.youngs_mpa) * 1e6,
                slice_length=args.slice_cm * CM, threads=args.threads or 1)
        summary = run_sweep(specs, args.out, tube_config=tube_config,
                            periodic_config=periodic_config,
                            workers=max(1, args.workers), scheduler=args.scheduler,
                            progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    counts = summary["verdict"].value_counts().to_dict()
    print(f"{len(summary)} runs -> {args.out}/summary.csv ({counts}) in "
          f"{time.perf_counter() - start:.2f} s", file=sys.stderr)
    return 0

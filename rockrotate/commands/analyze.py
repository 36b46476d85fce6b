"""`rockrotate analyze`: experiment folder(s) -> measurements, verdict, figures, report."""
from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "analyze", help="analyse an experiment folder (or a batch of them)",
        description="Calibrate the bead colours once, measure I_s of every photograph, find "
        "the plateaus and classify the experiment as mixed, segregated, boundary or "
        "inconclusive; writes measurements.csv, verdict.json, figures and report.html.")
    parser.add_argument("folder", metavar="EXP", help="experiment folder (ROOT with --batch)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output folder (default EXP/../<name>-analysis)")
    parser.add_argument("--grid", default="4x20", metavar="ROWSxCOLS",
                        help="cells across the flow height x along the tube (default 4x20)")
    parser.add_argument("--colors", default=None, metavar="A,B",
                        help="bead colours A (small) and B (large), e.g. '#d03a2f,#2f5fd0' "
                        "(default: learned by the calibration)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="worker processes (default: all cores)")
    parser.add_argument("--batch", action="store_true",
                        help="analyse every experiment folder under EXP; writes summary.csv")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --batch: run on this dask.distributed scheduler")
    for flag, unit in (("small-mm", "small bead diameter [mm]"),
                       ("large-mm", "large bead diameter [mm]"),
                       ("length-cm", "tube length [cm]"), ("height-cm", "flow height [cm]"),
                       ("concentration", "fraction of small beads [-]")):
        parser.add_argument(f"--{flag}", type=float, default=None,
                            help=f"{unit}; overrides experiment.toml")
    parser.add_argument("--mixed-level", type=float, default=None, metavar="I_S",
                        help="I_s of the mixed fill: 'segregated' then needs a control that "
                             "rose above it (default: measured on EXP/fill/ photographs, "
                             "else not checked)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)
    return parser


def _colors(text):
    from ..errors import RockrotateError

    if text is None:
        return None
    parts = tuple(p.strip() for p in text.split(","))
    if len(parts) != 2 or not all(parts):
        raise RockrotateError(f"--colors must be two colours 'A,B', got {text!r}")
    return parts


def run(args) -> int:
    import sys

    from ..config import AnalysisConfig, VerdictRules
    from ..errors import RockrotateError
    from ..grid import parse_grid
    from ..pipeline import analyze_batch, analyze_experiment, check_output, default_output

    if args.scheduler and not args.batch:
        raise RockrotateError("--scheduler needs --batch")
    if args.workers is not None and args.workers < 1:
        raise RockrotateError(f"--workers must be >= 1, got {args.workers}")
    overrides = {"small_mm": args.small_mm, "large_mm": args.large_mm,
                 "length_cm": args.length_cm, "height_cm": args.height_cm,
                 "concentration": args.concentration}
    config = AnalysisConfig(grid=parse_grid(args.grid), colors=_colors(args.colors),
                            workers=args.workers, progress=not args.quiet,
                            rules=VerdictRules(mixed_level=args.mixed_level),
                            overrides={k: v for k, v in overrides.items() if v is not None})
    if args.batch:
        result = analyze_batch(args.folder, config, out=args.out, scheduler=args.scheduler,
                               workers=args.workers)
        for problem in result.problems:
            print(f"rockrotate: problem: {problem}", file=sys.stderr)
        counts = result.summary["verdict"].value_counts().to_dict()
        print(f"{len(result.summary)} experiments -> {result.out / 'summary.csv'} ("
              + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + ")")
        if result.failed:
            print(f"rockrotate: {len(result.failures)} failure(s):", file=sys.stderr)
            for failure in result.failures:
                print(f"  {failure}", file=sys.stderr)
            return 3
        return 0
    out = args.out if args.out is not None else default_output(args.folder)
    check_output(out, args.folder)
    result = analyze_experiment(args.folder, config, out=out)
    for problem in result.problems:
        print(f"rockrotate: problem: {problem}", file=sys.stderr)
    meta = result.metadata
    ratio = meta.get("f_over_fc")
    print(f"{meta.get('name')}: {result.verdict.verdict}"
          + (f" (theory: f/f_c = {ratio:.3g}, predicted {meta['predicted']})"
             if ratio is not None else "") + f" -> {out}")
    if result.failed:
        print(f"rockrotate: {len(result.failures)} image(s) failed", file=sys.stderr)
        return 3
    return 0

"""`rockrotate diagram`: Fig. 5a, L/H against size ratio with the Eq. 16 boundary."""
from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "diagram", help="draw the phase diagram (Fig. 5a) of classified experiments",
        description="L/H against d_bar: filled markers mixed, open segregated, diamonds "
        "boundary; Eq. 16 with the paper's constants and with the fitted K.")
    parser.add_argument("summary", metavar="SUMMARY.csv", help="one row per experiment")
    parser.add_argument("--out", required=True, metavar="FIG.png", help="figure to write")
    parser.add_argument("--no-fit", action="store_true", help="draw only the paper's curve")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    import sys

    from ..errors import RockrotateError
    from ..fit import fit_summary, read_summary
    from ..io.write import write_figure
    from ..report import plot_phase_diagram

    summary = read_summary(args.summary)
    fit = None
    if not args.no_fit:
        try:
            fit = fit_summary(summary)
        except RockrotateError as error:
            print(f"rockrotate: warning: no fitted curve: {error}", file=sys.stderr)
    ax = plot_phase_diagram(summary, fit=fit)
    write_figure(args.out, ax.figure, dpi=130)
    print(args.out)
    return 0

"""`rockrotate fit`: the constant K = beta + (1 - c) alpha that best separates the outcomes."""
from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "fit", help="fit K = beta + (1 - c) alpha of Eq. 16 to classified experiments",
        description="Fit the model constant of Eq. 16 to a SUMMARY.csv (columns small_mm, "
        "large_mm, length_cm, height_cm, concentration, verdict). At one concentration only K "
        "is identifiable; beta and alpha are fitted only with several concentrations.")
    parser.add_argument("summary", metavar="SUMMARY.csv", help="one row per experiment")
    parser.add_argument("--json", action="store_true", help="print JSON (default: text)")
    parser.set_defaults(handler=run)
    return parser


def run(args) -> int:
    import json

    from ..fit import fit_summary, read_summary

    result = fit_summary(read_summary(args.summary))
    out = result.to_dict()
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=False))
        return 0
    lo, hi = result.K_interval
    print(f"K = {result.K:.4g}  (interval {lo if lo is None else f'{lo:.4g}'} .. "
          f"{hi if hi is None else f'{hi:.4g}'})")
    if result.beta is not None:
        print(f"beta = {result.beta:.4g}, alpha = {result.alpha:.4g}")
    print(f"note: {result.note}")
    print(f"misclassified by the fit: {len(result.misclassified)}")
    for row in result.misclassified:
        print(f"  {row['name']}: d_bar = {row['size_ratio']:.3g}, L = {row['length_cm']:g} cm, "
              f"observed {row['verdict']}, predicted {row['predicted']} "
              f"(f/f_c = {row['f_over_fc']:.3g})")
    for row in result.boundary:
        print(f"  boundary {row['name']}: f/f_c = {row['f_over_fc']:.3g} under the fit")
    print(f"misclassified by the paper's beta = 0.2, alpha = 4: "
          f"{len(result.paper['misclassified'])}")
    return 0

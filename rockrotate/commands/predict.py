"""`rockrotate predict`: f/f_c of a tube from Eq. 16 and the predicted outcome."""
from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "predict", help="predict mixed/segregated for a tube from Eq. 16",
        description="Size ratio, Peclet number (Eq. 10), f/f_c (Eq. 16) and the predicted "
        "outcome (mixed when f/f_c > 1) for one tube.")
    parser.add_argument("--small-mm", type=float, required=True, help="small bead diameter [mm]")
    parser.add_argument("--large-mm", type=float, required=True, help="large bead diameter [mm]")
    parser.add_argument("--length-cm", type=float, required=True, help="tube length L [cm]")
    parser.add_argument("--height-cm", type=float, required=True, help="flow height H [cm]")
    parser.add_argument("--concentration", type=float, default=0.5,
                        help="fraction of small beads c [-] (default 0.5)")
    parser.add_argument("--beta", type=float, default=None, help="beta [-] (default 0.2)")
    parser.add_argument("--alpha", type=float, default=None, help="alpha [-] (default 4)")
    parser.add_argument("--json", action="store_true", help="print JSON (default: text)")
    parser.set_defaults(handler=run)
    return parser


def prediction(experiment, *, beta: float, alpha: float) -> dict:
    """Theory values of one experiment (SI inside, user units in the keys)."""
    from .. import theory

    d_bar = experiment.size_ratio
    c = experiment.concentration
    f_over_fc = float(theory.frequency_ratio(experiment.length, experiment.height, d_bar, c,
                                             beta, alpha))
    return {
        "size_ratio": d_bar,
        "concentration": c,
        "beta": beta,
        "alpha": alpha,
        "K": float(theory.model_constant(beta, alpha, c)),
        "peclet": float(theory.peclet(beta, alpha, c, d_bar)),
        "aspect_ratio": experiment.length / experiment.height,
        "boundary_aspect_ratio": float(theory.boundary_aspect_ratio(d_bar, c, beta, alpha)),
        "boundary_length_cm": float(theory.boundary_aspect_ratio(d_bar, c, beta, alpha))
        * experiment.height / 1e-2,
        "f_over_fc": f_over_fc,
        "predicted": theory.predicted_outcome(f_over_fc),
    }


def run(args) -> int:
    import json

    from .. import theory
    from ..config import Experiment

    experiment = Experiment.from_user(small_mm=args.small_mm, large_mm=args.large_mm,
                                      length_cm=args.length_cm, height_cm=args.height_cm,
                                      concentration=args.concentration)
    beta = theory.PAPER_BETA if args.beta is None else args.beta
    alpha = theory.PAPER_ALPHA if args.alpha is None else args.alpha
    out = {"small_mm": args.small_mm, "large_mm": args.large_mm, "length_cm": args.length_cm,
           "height_cm": args.height_cm, **prediction(experiment, beta=beta, alpha=alpha)}
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=False))
    else:
        print(f"size ratio d_bar = {out['size_ratio']:.4g}, Pe = {out['peclet']:.4g}, "
              f"L/H = {out['aspect_ratio']:.4g}, f/f_c = {out['f_over_fc']:.4g} -> "
              f"{out['predicted']} (boundary at L = {out['boundary_length_cm']:.4g} cm, "
              f"beta = {beta:g}, alpha = {alpha:g})")
    return 0

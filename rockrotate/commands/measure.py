"""`rockrotate measure IMAGE...`: intensity of segregation of each photograph."""
from __future__ import annotations

import argparse
import sys


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "measure", help="intensity of segregation (Eq. 13) of tube photographs",
        description="Find the tube, segment the two bead colours, lay a grid of cells in the "
        "tube frame and print I_s, the fraction of colour A and the cells used, per image.")
    parser.add_argument("images", nargs="+", metavar="IMAGE",
                        help="photographs (JPEG, PNG, TIFF; camera RAW with the raw extra)")
    parser.add_argument("--grid", default="4x20", metavar="ROWSxCOLS",
                        help="cells across the flow height x along the tube (default 4x20)")
    parser.add_argument("--roi", metavar="X0,Y0,X1,Y1",
                        help="tube interior box in the stored image (after EXIF orientation; "
                        "X1, Y1 exclusive) instead of detecting the tube")
    parser.add_argument("--colors", metavar="A,B",
                        help="nominal colours '#RRGGBB,#RRGGBB' of A (small beads) and B")
    parser.add_argument("--calibration", metavar="FILE",
                        help="colour model: loaded if FILE exists, else fitted on the given "
                        "images and saved there")
    parser.add_argument("--scale", type=float, default=1.0, metavar="S",
                        help="analyse at this fraction of full resolution (e.g. 0.5)")
    parser.add_argument("--count-pitch", type=int, default=None, metavar="N",
                        help="count every N-th pixel of every N-th tube row (1: every pixel; "
                        "default: a third of the small beads' radius, at most 4, from the "
                        "bead-size check; 1 with --calibration or --colors)")
    parser.add_argument("--json", action="store_true", help="print one JSON list")
    parser.add_argument("--overlay", metavar="DIR",
                        help="write a picture of the segmentation and grid per image to DIR")
    parser.set_defaults(handler=run)
    return parser


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from ..errors import RockrotateError
    from ..grid import parse_grid
    from ..measure import _prepare, measure_image
    from ..segment import ColourModel, calibrate_prepared, parse_colors
    from ..tube import parse_roi

    grid = parse_grid(args.grid)
    roi = parse_roi(args.roi) if args.roi else None
    colors = args.colors
    if colors is not None:
        parse_colors(colors)        # fail early on a malformed value
    if not (0.0 < args.scale <= 1.0):
        raise RockrotateError(f"--scale must be in (0, 1], got {args.scale!r}")
    if args.count_pitch is not None and args.count_pitch < 1:
        raise RockrotateError(f"--count-pitch must be >= 1, got {args.count_pitch!r}")
    errors: dict[str, str] = {}
    model = None
    if args.calibration:
        path = Path(args.calibration)
        if path.exists():
            model = ColourModel.load(path)
        else:
            prepared = []
            for image in args.images:
                try:
                    prepared.append(_prepare(image, roi=roi, scale=args.scale))
                except RockrotateError as error:
                    errors[image] = _one_line(error)
            if not prepared:
                raise RockrotateError(f"{path}: no image could be used to fit the colour model")
            model = calibrate_prepared(prepared, colors=colors)
            usable = prepared
            del prepared
            model.save(path)
            print(f"rockrotate: colour model fitted on {len(usable)} image(s), saved to {path}",
                  file=sys.stderr)
    rows = []
    for image in args.images:
        result, error = None, errors.get(image)
        if error is None:
            try:
                result = measure_image(image, grid=grid, roi=roi, colors=colors,
                                       calibration=model, scale=args.scale,
                                       return_labels=bool(args.overlay),
                                       count_pitch_px=args.count_pitch)
                if args.overlay:
                    _write_overlay(image, result, Path(args.overlay))
            except RockrotateError as error_:
                error = _one_line(error_)
        rows.append(dict(
            path=str(image),
            intensity_of_segregation=None if result is None else result.intensity_of_segregation,
            fraction_a=None if result is None else result.fraction_a,
            cells_used=None if result is None else result.cells_used,
            count_pitch=None if result is None else result.count_pitch,
            error=error))
    if args.json:
        print(json.dumps(rows, indent=2, allow_nan=False))
    else:
        print(_table(rows))
    failed = [r for r in rows if r["error"] is not None]
    for r in failed:
        named = r["error"].startswith(r["path"])
        print(f"rockrotate: {r['error'] if named else r['path'] + ': ' + r['error']}",
              file=sys.stderr)
    return 3 if failed else 0


def _write_overlay(image, result, folder) -> None:
    from pathlib import Path

    from ..io.write import write_image
    from ..overlay import render_overlay

    name = Path(str(image)).stem + "_overlay.png"
    write_image(folder / name, render_overlay(image, result))


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def _table(rows) -> str:
    width = max([len("image")] + [len(r["path"]) for r in rows])
    lines = [f"{'image':<{width}}  {'I_s':>7}  {'frac_A':>7}  {'cells':>5}  error"]
    for r in rows:
        if r["error"] is None:
            lines.append(f"{r['path']:<{width}}  {r['intensity_of_segregation']:7.4f}  "
                         f"{r['fraction_a']:7.4f}  {r['cells_used']:5d}  -")
        else:
            lines.append(f"{r['path']:<{width}}  {'-':>7}  {'-':>7}  {'-':>5}  {r['error']}")
    return "\n".join(lines)

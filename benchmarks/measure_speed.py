"""Speed of ``rockrotate.measure_image`` on a camera-sized JPEG, against decoding it, and error.

Paints a 3872 x 2592 photograph of a tube (the paper's Nikon D200 frame; the tube fills most
of it) with ``rockrotate.painter``, writes it as a JPEG of quality 90 to a temporary folder,
then times ``cv2.imread`` of the file and ``measure_image(path)`` alternately, ``--repeats``
back-to-back pairs (the machine's speed drifts from minute to minute; a pair shares it;
painting and writing stay outside the timing). The ratio of the two best times, and the
median of the pairs' ratios, are the figure of merit (issue 2: <= 1.5x the decode time, aim
1.25x). It then analyses the same
file at ``scale`` 1, 1/2 and 1/4 and prints time and |dI_s| against the painter's exact truth
side by side, so a user can choose.

Usage::

    python benchmarks/measure_speed.py [--repeats 5] [--seed 1] [--pattern partial] [--json]

Timings on a shared or busy machine are noise; run it on an idle one.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

WIDTH, HEIGHT, MARGIN = 3872, 2592, 80
SCALES = (1.0, 0.5, 0.25)


def interleaved_times(first, second, repeats: int) -> tuple[list[float], list[float]]:
    """Wall times [s] of ``first`` and ``second`` called alternately, ``repeats`` pairs back
    to back (the machine's speed drifts between minutes: the two share it; each pair's
    ratio, and the ratio of the two best times, compare like with like)."""
    times_first, times_second = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        first()
        middle = time.perf_counter()
        second()
        times_first.append(middle - start)
        times_second.append(time.perf_counter() - middle)
    return times_first, times_second


def best_time(call, repeats: int) -> tuple[float, object]:
    """Best wall time [s] of ``repeats`` calls, and the last call's result."""
    best, result = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = call()
        best = min(best, time.perf_counter() - start)
    return best, result


def stage_seconds(bgr, grid: tuple[int, int], repeats: int) -> dict:
    """Best wall time [s] of each stage of ``measure_image(path)`` run on its own, on the
    decoded BGR array (as a file is analysed): the tube, the colour sample, the fit, the
    bead-size check and the count at the pitch it chooses. ``measure_image`` runs the count
    during the size check (on the other thread), so the stages add up to more than it."""
    import dataclasses
    import math

    import numpy as np

    from rockrotate import measure, segment, tube as tube_module

    tube = tube_module.find_tube(bgr)
    sample = measure._draw_sample(bgr, tube, "bench", "bgr")

    def fit():   # from the zero field each time: a fit updates its sample's field
        fresh = dataclasses.replace(sample, coef=np.zeros_like(sample.coef))
        return segment.fit_samples([fresh], seed=0), fresh

    model, fitted = fit()
    prep = measure._Prepared(rgb=bgr, name="bench", path=None, tube=tube, sample=fitted,
                             order="bgr")
    _, _, radius = measure._size_check(model, [prep])
    pitch = measure.count_pitch(radius, tube.height_px * tube.length_px / math.prod(grid))
    stages = dict(
        find_tube=lambda: tube_module.find_tube(bgr),
        sample=lambda: measure._draw_sample(bgr, tube, "bench", "bgr"),
        fit=fit,
        size_check=lambda: measure._size_check(model, [prep]),
        count=lambda: measure.classify_tube_frame(bgr, tube, model, fitted.coef, grid=grid,
                                                  order="bgr", pitch=pitch))
    return {name: best_time(call, repeats)[0] for name, call in stages.items()}


def run(*, repeats: int, seed: int, pattern: str, grid: tuple[int, int],
        jpeg_quality: int = 90) -> dict:
    """Paint, write, time; returns the figures as a dict (seconds, dimensionless errors)."""
    import cv2
    import numpy as np

    from rockrotate.io.write import write_image
    from rockrotate.measure import measure_image
    from rockrotate.painter import paint_tube

    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    painted = paint_tube(seed=seed, pattern=pattern, length_px=WIDTH - 2 * MARGIN,
                         height_px=HEIGHT - 2 * MARGIN, margin_px=MARGIN)
    paint_s = time.perf_counter() - start
    truth = painted.truth(grid)
    with tempfile.TemporaryDirectory(prefix="rockrotate-bench-") as folder:
        path = Path(folder) / "tube.jpg"
        write_image(path, painted.image, jpeg_quality=jpeg_quality)
        size = path.stat().st_size
        decoded = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if decoded is None or decoded.shape[:2] != (HEIGHT, WIDTH):
            raise RuntimeError(f"{path}: cv2.imread failed")
        try:   # warm-up outside the timing: imports, JIT compilation, caches
            measure_image(path, grid=grid, scale=SCALES[-1])
            measure_image(path, grid=grid)
        except (ValueError, RuntimeError):
            pass   # reported below, per scale
        # the figure of merit: imread and measure_image(path) alternately, in the same minutes
        try:
            imread_times, measure_times = interleaved_times(
                lambda: cv2.imread(str(path), cv2.IMREAD_COLOR),
                lambda: measure_image(path, grid=grid), repeats)
        except (ValueError, RuntimeError):
            imread_times, measure_times = [best_time(
                lambda: cv2.imread(str(path), cv2.IMREAD_COLOR), repeats)[0]], None
        imread_s = min(imread_times)
        rgb = np.ascontiguousarray(decoded[..., ::-1])
        try:   # the analysis alone, on the decoded array (no file reading)
            array_s = best_time(lambda: measure_image(rgb, grid=grid), repeats)[0]
        except (ValueError, RuntimeError):
            array_s = None
        try:
            stages = stage_seconds(decoded, grid, repeats)
        except (ValueError, RuntimeError):
            stages = None
        rows = []
        for scale in SCALES:
            try:
                seconds, result = best_time(
                    lambda s=scale: measure_image(path, grid=grid, scale=s), repeats)
            except (ValueError, RuntimeError) as error:   # RockrotateError too: report it
                rows.append(dict(scale=scale, seconds=None, ratio_to_imread=None,
                                 error=f"{type(error).__name__}: {error}"))
                continue
            rows.append(dict(
                scale=scale, seconds=seconds, ratio_to_imread=seconds / imread_s,
                intensity_of_segregation=result.intensity_of_segregation,
                error_intensity_of_segregation=abs(result.intensity_of_segregation
                                                   - truth.intensity_of_segregation),
                fraction_a=result.fraction_a,
                error_fraction_a=abs(result.fraction_a - truth.fraction_a),
                cells_used=int(result.cells_used), error=None))
    pairs = ([m / i for i, m in zip(imread_times, measure_times)] if measure_times
             else [float("nan")])
    measure_s = min(measure_times) if measure_times else None
    return dict(image=dict(width=WIDTH, height=HEIGHT, jpeg_quality=jpeg_quality,
                           file_bytes=size, beads=painted.params["n_beads"], seed=seed,
                           pattern=pattern, grid=list(grid)),
                truth=dict(intensity_of_segregation=truth.intensity_of_segregation,
                           fraction_a=truth.fraction_a, cells_used=truth.cells_used),
                paint_seconds=paint_s, imread_seconds=imread_s, array_seconds=array_s,
                stage_seconds=stages,
                measure_seconds=measure_s,
                ratio=None if measure_s is None else measure_s / imread_s,
                paired_ratio_median=float(np.median(pairs)), paired_ratio_min=min(pairs),
                target_ratio=1.5, aim_ratio=1.25, repeats=repeats, scales=rows,
                load_average=[load_before, os.getloadavg()[0]])


def format_report(figures: dict) -> str:
    """The figures as a readable report (speed and error side by side)."""
    im, tr = figures["image"], figures["truth"]
    lines = [
        f"image   {im['width']}x{im['height']} JPEG q{im['jpeg_quality']} "
        f"({im['file_bytes'] / 1e6:.1f} MB), {im['beads']} beads, pattern {im['pattern']}, "
        f"grid {im['grid'][0]}x{im['grid'][1]}, seed {im['seed']}",
        f"truth   I_s {tr['intensity_of_segregation']:.4f}  fraction_a {tr['fraction_a']:.4f}"
        f"  cells {tr['cells_used']}",
        f"timing  {figures['repeats']} alternating pairs (imread, measure_image), best of each; "
        f"painting took {figures['paint_seconds']:.2f} s (not timed below)",
        f"load    1-minute load average {figures['load_average'][0]:.2f} before, "
        f"{figures['load_average'][1]:.2f} after (2 cores: above ~0.5 the timings are noise)",
        "",
        f"cv2.imread          {figures['imread_seconds'] * 1e3:8.1f} ms",
        (f"measure_image(path) {figures['measure_seconds'] * 1e3:8.1f} ms   ratio "
         f"{figures['ratio']:.2f}x  (target <= {figures['target_ratio']:.2f}x, aim "
         f"{figures['aim_ratio']:.2f}x)") if figures["ratio"] is not None
        else "measure_image(path) failed",
        (f"paired              ratio median {figures['paired_ratio_median']:.2f}x, best "
         f"{figures['paired_ratio_min']:.2f}x (each pair's measure_image over its imread)"),
        (f"measure_image(rgb)  {figures['array_seconds'] * 1e3:8.1f} ms   (analysis alone, "
         "on the decoded array)") if figures["array_seconds"] is not None
        else "measure_image(rgb) failed",
        ("stages alone         " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in
                                              figures["stage_seconds"].items())
         + " ms (the count runs during the size check)") if figures["stage_seconds"]
        else "stages failed",
        "",
        f"{'scale':>6} {'time ms':>9} {'x imread':>9} {'I_s':>8} {'|dI_s|':>8} "
        f"{'|dfrac_a|':>10} {'cells':>6}",
    ]
    for row in figures["scales"]:
        if row["error"] is not None:
            lines.append(f"{row['scale']:6.2f}   failed: {row['error']}")
            continue
        lines.append(f"{row['scale']:6.2f} {row['seconds'] * 1e3:9.1f} "
                     f"{row['ratio_to_imread']:9.2f} {row['intensity_of_segregation']:8.4f} "
                     f"{row['error_intensity_of_segregation']:8.4f} "
                     f"{row['error_fraction_a']:10.4f} {row['cells_used']:6d}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (best of)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--pattern", default="partial",
                        choices=("mixed", "segregated", "streamwise", "partial"))
    parser.add_argument("--grid", default="4x20", help="ROWSxCOLS (default 4x20)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    from rockrotate.grid import parse_grid

    figures = run(repeats=args.repeats, seed=args.seed, pattern=args.pattern,
                  grid=parse_grid(args.grid))
    print(json.dumps(figures, indent=2) if args.json else format_report(figures))
    return 1 if any(row["error"] for row in figures["scales"]) else 0


if __name__ == "__main__":
    sys.exit(main())

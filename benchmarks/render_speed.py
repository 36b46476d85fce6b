"""Renderer speed (1600 x 500 px photographs) and renderer resolution against measured-I_s error.

    python benchmarks/render_speed.py                    # both reports
    python benchmarks/render_speed.py --json             # the same figures as JSON
    python benchmarks/render_speed.py --only speed       # or: --only resolution

1. **Speed.** A 1600 x 500 px photograph: a 62 mm stretch of the 18 mm tube at 25 px/mm with a
   25 px margin, a dense wall layer of 3 mm (A) and 5 mm (B) beads and a shadowed layer behind
   it, rendered with its label image, sensor noise 2 and a JPEG round trip (quality 92), as
   ``twin experiment`` renders. Times ``twin.render.render`` (label image and JPEG bytes
   included) as the best and the median of ``--repeats`` runs in one process, and the same for
   one photograph of a whole 46 cm tube at the CLI's 5 px/mm. Issue 5: at least 10
   photographs of 1600 x 500 px per second (<= 100 ms each).
2. **Resolution.** A few photographs of one continuum-rung state (3/5 mm, 46 cm, the last
   rock of each trial and side): the same beads rendered at each ``--px-per-mm`` and JPEG
   quality, measured with ``rockrotate.measure_image(image, grid=(4, 20))``; prints px/mm,
   quality, image size, JPEG size, render and measure time and the largest |dI_s| against the
   exact I_s of the label image.

The 1-minute load average is printed beside the timings: figures from a busy machine are noise.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

SPEED_SHAPE = (500, 1600)


def _load() -> float:
    return os.getloadavg()[0]


def _timed(fn, repeats: int) -> dict:
    """Best and median wall time and best CPU time (all threads) of ``fn()`` over ``repeats``
    runs, after one warm-up [ms]. CPU time is the less load-sensitive figure: on an idle
    2-core machine the wall time approaches CPU time / 2."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return {"best_ms": 1e3 * min(wall), "median_ms": 1e3 * float(np.median(wall)),
            "cpu_ms": 1e3 * min(cpu)}


def wall_scene(length: float, side: float, *, seed: int):
    """Wall layer of 3/5 mm beads (1:1 by wall area) and a shadowed layer behind it."""
    from twin.packing import wall_layer
    from twin.units import MM

    rng = np.random.default_rng(seed)
    radii = np.array([1.5, 2.5]) * MM
    front = wall_layer(length, side, radii, [0.5, 0.5], rng=rng)
    back = wall_layer(length, side, radii, [0.5, 0.5], rng=rng, iterations=300)
    back_positions = back[0] + [0.0, 2.0 * radii[1], 0.0]
    return dict(positions=np.concatenate([front[0], back_positions]),
                radii=np.concatenate([front[1], back[1]]),
                species=np.concatenate([front[2], back[2]]), length=length, side=side,
                facing_wall=-1)


def speed_report(repeats: int, seed: int) -> dict:
    """Time per photograph at 1600 x 500 px and for one 46 cm tube photograph."""
    from twin.render import Camera, render
    from twin.units import CM, MM

    rows, cols = SPEED_SHAPE
    px_per_mm, margin = 25.0, 25
    side = (rows - 2 * margin) / px_per_mm * MM
    length = (cols - 2 * margin) / px_per_mm * MM
    cases = {
        "1600x500 px (62 mm at 25 px/mm)": (wall_scene(length, side, seed=seed),
                                            Camera(px_per_mm=px_per_mm, margin_px=margin,
                                                   noise_sigma=2.0, jpeg_quality=92)),
        "46 cm tube at 5 px/mm": (wall_scene(46 * CM, 1.8 * CM, seed=seed),
                                  Camera(px_per_mm=5.0, noise_sigma=2.0, jpeg_quality=92)),
    }
    out = {"load_before": _load(), "cases": []}
    for name, (scene, camera) in cases.items():
        photo = render(**scene, camera=camera)
        for decode in (False, True):
            # The JPEG file and the label image are what an experiment folder gets; decoding
            # the JPEG back to an array (Photograph.image) is the reader's cost, shown apart.
            timing = _timed(lambda: render(**scene, camera=camera).image if decode
                            else render(**scene, camera=camera), repeats)
            out["cases"].append({"case": name + (" + decode" if decode else ""),
                                 "shape": list(photo.image.shape[:2]),
                                 "beads": int(scene["radii"].size), **timing,
                                 "photos_per_s": 1e3 / timing["best_ms"]})
    out["load_after"] = _load()
    return out


def _scenes(rocks: int):
    """The scenes of the last photograph of each trial and side of a continuum run."""
    import twin.render
    from twin.experiments import ExperimentSpec, continuum_experiment, render_profile
    from twin.render import Camera

    spec = ExperimentSpec(small_mm=3, large_mm=5, length_cm=46, rocks=rocks, seed=1)
    result = continuum_experiment(spec)
    last = result.table.sort_values("step").groupby(["trial", "side"]).tail(1)
    captured = []
    original = twin.render.render

    def capture(positions, radii, species, **kwargs):
        captured[-1].update(positions=positions, radii=radii, species=species, **kwargs)
        return original(positions, radii, species, **kwargs)

    twin.render.render = capture  # render_profile imports it at call time
    try:
        for k, row in enumerate(last.itertuples(index=False)):
            captured.append({"photo": f"{row.trial}/{row.side}/step_{row.step:03d}"})
            profile = result.profiles[0 if row.trial == "rock_rotate" else 1, row.rock]
            render_profile(profile, spec, camera=Camera(), seed=k, rock=row.rock,
                           trial=row.trial)
    finally:
        twin.render.render = original
    return captured


def resolution_report(px_per_mm, qualities, *, rocks: int, noise: float) -> dict:
    """Rendered at each scale and JPEG quality, measured, against the label-image truth."""
    from rockrotate.grid import cell_counts
    from rockrotate.measure import measure_image
    from rockrotate.mixing import intensity_of_segregation
    from twin.render import Camera, render

    scenes = _scenes(rocks)
    out = {"load_before": _load(), "noise_sigma": noise,
           "photos": [s["photo"] for s in scenes], "rows": []}
    for scale in px_per_mm:
        for quality in qualities:
            camera = Camera(px_per_mm=scale, jpeg_quality=quality, noise_sigma=noise)
            errors, render_s, measure_s, sizes = [], [], [], []
            for k, scene in enumerate(scenes):
                args = {key: v for key, v in scene.items() if key not in ("photo", "camera")}
                start = time.perf_counter()
                photo = render(**{**args, "seed": k}, camera=camera)
                render_s.append(time.perf_counter() - start)
                start = time.perf_counter()
                measured = measure_image(photo.image, grid=(4, 20))
                measure_s.append(time.perf_counter() - start)
                truth = intensity_of_segregation(*cell_counts(photo.labels, (4, 20)))
                errors.append(abs(measured.intensity_of_segregation - truth))
                sizes.append(len(photo.encoded) if photo.encoded is not None
                             else photo.image.nbytes)
            out["rows"].append({"px_per_mm": scale, "jpeg_quality": quality,
                                "shape": list(photo.image.shape[:2]),
                                "kb_per_photo": float(np.mean(sizes)) / 1024,
                                "render_ms": 1e3 * float(np.median(render_s)),
                                "measure_ms": 1e3 * float(np.median(measure_s)),
                                "max_abs_dIs": float(np.max(errors)),
                                "mean_abs_dIs": float(np.mean(errors))})
    out["load_after"] = _load()
    return out


def _print_speed(report: dict) -> None:
    print(f"Renderer speed (load {report['load_before']:.2f} before, "
          f"{report['load_after']:.2f} after)")
    print(f"  {'case':43s} {'image':>10s} {'beads':>6s} {'best ms':>8s} {'median ms':>10s} "
          f"{'CPU ms':>7s} {'photos/s':>9s}")
    for row in report["cases"]:
        shape = "x".join(str(v) for v in row["shape"][::-1])
        print(f"  {row['case']:43s} {shape:>10s} {row['beads']:6d} {row['best_ms']:8.1f} "
              f"{row['median_ms']:10.1f} {row['cpu_ms']:7.1f} {row['photos_per_s']:9.1f}")
    print("  target (issue 5): >= 10 photographs of 1600x500 px per second (<= 100 ms)")


def _print_resolution(report: dict) -> None:
    print(f"Resolution against measured-I_s error (noise {report['noise_sigma']:g}, grid 4x20, "
          f"load {report['load_before']:.2f} before, {report['load_after']:.2f} after)")
    print(f"  photographs: {', '.join(report['photos'])}")
    print(f"  {'px/mm':>5s} {'JPEG q':>6s} {'image':>10s} {'KB/photo':>9s} {'render ms':>9s} "
          f"{'measure ms':>10s} {'max |dI_s|':>10s} {'mean |dI_s|':>11s}")
    for row in report["rows"]:
        shape = "x".join(str(v) for v in row["shape"][::-1])
        quality = str(row["jpeg_quality"]) if row["jpeg_quality"] else "none"
        print(f"  {row['px_per_mm']:5g} {quality:>6s} {shape:>10s} {row['kb_per_photo']:9.1f} "
              f"{row['render_ms']:9.1f} {row['measure_ms']:10.1f} {row['max_abs_dIs']:10.4f} "
              f"{row['mean_abs_dIs']:11.4f}")
    print("  target (issue 5): |dI_s| <= 0.02 per photograph")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed runs per case (20)")
    parser.add_argument("--seed", type=int, default=1, help="scene seed (1)")
    parser.add_argument("--px-per-mm", type=float, nargs="+", default=[2, 3, 4, 5, 8],
                        help="resolution table scales (2 3 4 5 8)")
    parser.add_argument("--jpeg-qualities", type=int, nargs="+", default=[0, 92, 75],
                        help="resolution table JPEG qualities, 0 for none (0 92 75)")
    parser.add_argument("--noise", type=float, default=2.0,
                        help="sensor noise of the resolution table [grey levels] (2)")
    parser.add_argument("--rocks", type=int, default=40,
                        help="rocks of the continuum run whose last photographs are used (40)")
    parser.add_argument("--only", choices=("speed", "resolution"), default=None)
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    args = parser.parse_args(argv)
    report = {}
    if args.only in (None, "speed"):
        report["speed"] = speed_report(args.repeats, args.seed)
    if args.only in (None, "resolution"):
        report["resolution"] = resolution_report(args.px_per_mm, args.jpeg_qualities,
                                                 rocks=args.rocks, noise=args.noise)
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        print()
        return 0
    if "speed" in report:
        _print_speed(report["speed"])
    if "resolution" in report:
        _print_resolution(report["resolution"])
    return 0


if __name__ == "__main__":
    sys.exit(main())

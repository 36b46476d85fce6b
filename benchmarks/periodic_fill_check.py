"""Did the control segregate? Periodic runs re-classified against the mixed fill's I_s.

    python benchmarks/periodic_fill_check.py DIR [DIR ...] [--out OUT]

For every finished periodic run under ``DIR/runs/*`` (folders of ``twin sweep --fidelity
periodic``), rebuilds the run's settled, mixed slice from its ``twin.toml`` (same seed and
rung settings: the bed the first leg starts from), photographs it as the first photograph
is taken (the unturned camera-facing wall, the run's camera, the periodic copies along the
whole tube) and measures its label image's I_s on the 4 x 20 grid and its bed-profile I_s
(``twin_phase_diagram.profile_intensity``): the mixed level. It then classifies the run's
photograph and bed-profile series with rockrotate's default rules and with
``VerdictRules(mixed_level=...)``, under which "segregated" also needs the control plateau
significantly above the mixed fill by >= 20 % of the control level. Prints one row per run
and writes ``OUT/fill_check.csv`` (default: the first DIR). A few seconds per slice.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

sys.path.insert(0, str(Path(__file__).resolve().parent))


def fill_levels(twin_toml: dict, cache: dict) -> tuple[float, float]:
    """(photograph I_s, bed-profile I_s) of the run's settled fill before its first leg [-]."""
    from rockrotate.grid import cell_counts
    from rockrotate.mixing import intensity_of_segregation
    from twin.experiments import concentration_profiles
    from twin.periodic import PeriodicConfig, build_slice, tile
    from twin.protocol import FACING_WALL_UNTURNED
    from twin.render import Camera, render
    from twin.units import CM, MM
    from twin_phase_diagram import profile_intensity

    exp, rung = twin_toml["experiment"], twin_toml["periodic_rung"]
    config = PeriodicConfig(**rung)
    camera = Camera.from_dict(twin_toml["camera"])
    side, length = exp["height_cm"] * CM, exp["length_cm"] * CM
    key = (exp["small_mm"], exp["large_mm"], exp["height_cm"], exp["concentration"],
           exp["seed"], tuple(sorted(rung.items())))
    if key not in cache:
        cache[key] = build_slice(small_diameter=exp["small_mm"] * MM,
                                 large_diameter=exp["large_mm"] * MM, side=side,
                                 length=length, concentration=exp["concentration"],
                                 config=config, seed=exp["seed"])
    piece = cache[key]
    x, r, s = tile(piece.positions, piece.radii, piece.species,
                   slice_length=config.slice_length, length=length)
    photo = render(x, r, s, length=length, side=side, facing_wall=FACING_WALL_UNTURNED,
                   camera=camera, seed=camera.seed * 100003)
    photo_level = float(intensity_of_segregation(*cell_counts(photo.labels, (4, 20))))
    _, bulk = concentration_profiles(photo.labels, x, r, s, side=side,
                                     facing_wall=FACING_WALL_UNTURNED, rows=4)
    bed_level = float(profile_intensity(pd.DataFrame([{f"bulk_c_r{i}": v
                                                        for i, v in enumerate(bulk)}]))[0])
    return photo_level, bed_level


def check_run(run: Path, cache: dict) -> dict:
    """One run's row: fill levels, and each series' verdict without and with them."""
    from rockrotate.classify import classify_series
    from rockrotate.config import VerdictRules
    from twin_phase_diagram import profile_intensity

    twin_toml = tomllib.loads((run / "twin.toml").read_text(encoding="utf-8"))
    exp = twin_toml["experiment"]
    truth = pd.read_csv(run / "truth.csv")
    series = {"photo": truth[["trial", "side", "step", "intensity_of_segregation"]],
              "bed": truth[["trial", "side", "step"]].assign(
                  intensity_of_segregation=profile_intensity(truth))}
    levels = dict(zip(("photo", "bed"), fill_levels(twin_toml, cache)))
    row = {"pair": f"{exp['small_mm']:g}/{exp['large_mm']:g}", "length_cm": exp["length_cm"],
           "seed": exp["seed"], "run": run.name}
    for kind, table in series.items():
        plain = classify_series(table)
        checked = classify_series(table, rules=VerdictRules(mixed_level=levels[kind]))
        rise = checked.decision("control_segregated")
        row.update({f"{kind}_fill": levels[kind], f"{kind}_verdict": plain.verdict,
                    f"{kind}_verdict_fill": checked.verdict,
                    f"{kind}_control_rise": None if rise is None else rise.statistic,
                    f"{kind}_control_rise_lo": None if rise is None
                    else rise.statistic_interval[0]})
    return row


def main(argv=None) -> int:
    from rockrotate.io.write import write_csv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    cache: dict = {}
    rows = []
    for folder in args.dirs:
        for verdict in sorted(folder.glob("runs/*/verdict.json")):
            marker = verdict.parent / "twin.toml"
            if "[periodic_rung]" not in marker.read_text(encoding="utf-8"):
                print(f"{verdict.parent}: not a periodic-rung run, skipped")
                continue
            rows.append(check_run(verdict.parent, cache))
    if not rows:
        print("no finished runs under", ", ".join(map(str, args.dirs)))
        return 1
    frame = pd.DataFrame(rows).sort_values(["pair", "length_cm", "seed"])
    write_csv((args.out or args.dirs[0]) / "fill_check.csv", frame)
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(frame.drop(columns="run").round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

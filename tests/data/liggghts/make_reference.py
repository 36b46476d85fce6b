"""Remake reference.json and the stored t = 0.2 s state from LIGGGHTS (see README.md).

usage: /tmp/venvA/bin/python tests/data/liggghts/make_reference.py [WORKDIR] [--collect]

Runs, one after the other, 1 rank (20,000 settling + 30,000 packed steps, to t = 0.5 s), 2 ranks
(20,000 + 5,000), and the collision cases; about 10 minutes on an idle 2-core machine. With
``--collect`` it runs nothing and reads the logs and dumps already in WORKDIR (a run stopped in
its packed stage contributes its settling phase only). Never rerun this to make a test pass:
the figures are a measurement, kept with their provenance.
"""
import gzip
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2] / "benchmarks"))

import liggghts  # noqa: E402  (benchmarks/liggghts.py)

from rockrotate.io.write import write_bytes, write_json  # noqa: E402

SETTLE_STEPS, EXTRA_STEPS, DTS = 20000, {1: 30000, 2: 5000}, (1e-5, 1e-6, 1e-7)


def main(workdir: Path, collect: bool) -> None:
    reference = {"liggghts": liggghts.liggghts_version(), "throughput": []}
    for ranks in (1, 2):
        folder = workdir / f"settle_r{ranks}"
        if collect:
            settle = liggghts.collect_settle(folder, tag=f"N20000_r{ranks}", steps=SETTLE_STEPS)
        else:
            settle = liggghts.run_settle(steps=SETTLE_STEPS, extra=EXTRA_STEPS[ranks],
                                         ranks=ranks, workdir=folder)
        for time, state in settle["states"].items():
            reference[f"settle_t{time}_{ranks}rank"] = state
        reference["throughput"].append({key: settle[key] for key in
                                        ("ranks", "phases", "load_before", "load_after", "command")
                                        if key in settle})
        if ranks == 1:
            dump = liggghts.read_dump(folder / "final_N20000_r1.dump")
            lines = ["x,y,z"] + [f"{x:.12g},{y:.12g},{z:.12g}"
                                 for x, y, z in zip(dump["x"], dump["y"], dump["z"])]
            write_bytes(HERE / "final_t0.2_1rank_positions.csv.gz",
                        gzip.compress(("\n".join(lines) + "\n").encode(), compresslevel=9, mtime=0))
    reference["collisions"] = {
        case: {f"{dt:g}": liggghts.run_collision(case, dt=dt) for dt in DTS}
        for case in liggghts.COLLISION_CASES}
    write_json(HERE / "reference.json", reference)


if __name__ == "__main__":
    arguments = [a for a in sys.argv[1:] if a != "--collect"]
    main(Path(arguments[0]) if arguments else Path("/tmp/liggghts_reference"),
         "--collect" in sys.argv[1:])

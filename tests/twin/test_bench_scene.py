"""The reference scene equals gen_init.py's output; `twin bench` runs it."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from twin.cli import main
from twin.scenes import reference_rows, reference_scene

GEN_INIT = "/work/shared/bench/gen_init.py"


@pytest.mark.parametrize("n", [1, 324, 1000])
def test_reference_scene_equals_gen_init_csv(tmp_path, n):
    subprocess.run([sys.executable, GEN_INIT, str(n), str(tmp_path / "init")], check=True,
                   capture_output=True)
    with open(tmp_path / "init.csv") as f:
        rows = [[float(v) for v in row] for row in list(csv.reader(f))[1:]]
    expected = np.array(rows)
    scene = reference_scene(n)
    # %.17g round-trips a double: the comparison is exact.
    np.testing.assert_array_equal(scene.positions, expected[:, 1:4])
    np.testing.assert_array_equal(scene.velocities, expected[:, 4:7])
    assert [r[0] for r in reference_rows(n)] == [int(v) for v in expected[:, 0]]


def test_reference_scene_physics_constants():
    scene = reference_scene(20000)
    # README: 61 full layers + 236, top centre z = 0.205 m, KE0 = 3.551361e-4 J.
    assert scene.positions[:, 2].max() == pytest.approx(0.205, abs=1e-9)
    m = 1000.0 * np.pi / 6 * 0.003 ** 3
    ke = 0.5 * m * (scene.velocities ** 2).sum()
    assert ke == pytest.approx(3.551361e-4, rel=1e-6)
    assert scene.box.periodic == (True, True, False)
    assert scene.integration.dt == 1e-5 and scene.integration.skin == 0.0003


def test_bench_cli_json_keys(capsys):
    assert main(["bench", "--particles", "700", "--steps", "20", "--threads", "1",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("particles", "steps", "seconds", "particle_steps_per_second", "h99_m",
                "phi_slab", "kinetic_energy_j"):
        assert key in result
    assert result["particles"] == 700 and result["steps"] == 20
    # After 20 steps of free fall from the lattice the top layer (k = 2, z = 2.5 s) has
    # dropped by less than 0.05 m/s * 2e-4 s + g t^2/2: H99 = top centre + R to 1e-5 m.
    assert result["h99_m"] == pytest.approx(2.5 * 0.06 / 18 + 0.0015, abs=1e-5)


def test_bench_save_and_time_from_checkpoint(tmp_path, capsys):
    # --save writes the bed after the run; --checkpoint times --steps more steps from it
    # (here with another thread count), continuing the simulated time.
    path = tmp_path / "bed.npz"
    assert main(["bench", "--particles", "700", "--steps", "20", "--save", str(path),
                 "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert path.exists()
    assert main(["bench", "--checkpoint", str(path), "--steps", "10", "--threads", "2",
                 "--json"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["particles"] == 700 and resumed["steps"] == 10
    assert resumed["time_s"] == pytest.approx(first["time_s"] + 10 * 1e-5, rel=1e-12)
    assert resumed["checkpoint"] == str(path)

"""Slow validation: the twin settles the bench reference scene like LIGGGHTS does.

The twin starts from the exact initial state of ``gen_init.py`` (``reference_scene``) and runs
20,000 steps of 1e-5 s (t = 0.2 s). LIGGGHTS 3.8.0 on the same state gives the figures in
``tests/data/liggghts/reference.json`` (README there). The issue's tolerances, 0.3 % on H_99 and
0.2 % on phi_slab, are about 3x the spread LIGGGHTS itself shows between rank counts (the
microstate is chaotic after ~0.12 s; bench README: 0.1 % and 0.05 %).
"""
import json
from pathlib import Path

import pytest

from twin.analysis import coordination_number, h99, phi_slab
from twin.scenes import reference_scene

REFERENCE = json.loads(
    (Path(__file__).resolve().parents[1] / "data" / "liggghts" / "reference.json").read_text())


@pytest.fixture(scope="module")
def settled():
    sim = reference_scene(20000).simulation(threads=2)
    sim.run(20000)
    return sim


@pytest.mark.slow
def test_settled_bed_height_and_packing_match_liggghts(settled):
    positions, radii = settled.positions, settled.radii
    ligg = REFERENCE["settle_t0.2_1rank"]
    height, packing = h99(positions[:, 2], radii), phi_slab(positions, radii, (0.06, 0.06))
    print(f"twin t={settled.time:.6g} s: H_99={height:.6f} m (LIGGGHTS {ligg['h99_m']:.6f}), "
          f"phi_slab={packing:.5f} (LIGGGHTS {ligg['phi_slab']:.5f}), "
          f"KE={settled.kinetic_energy()[0]:.4g} J (LIGGGHTS {ligg['kinetic_energy_j']:.4g})")
    assert settled.time == pytest.approx(0.2, rel=1e-12)
    assert height == pytest.approx(ligg["h99_m"], rel=3e-3)
    assert packing == pytest.approx(ligg["phi_slab"], rel=2e-3)


@pytest.mark.slow
def test_settled_bed_coordination_is_near_liggghts(settled):
    # Z is not an issue target; LIGGGHTS gives 4.58 (1 rank) and 4.63 (2 ranks) at t = 0.2 s,
    # i.e. a 1 % spread from chaos alone: 5 % flags a wrong contact law, not chaos.
    z = coordination_number(settled.positions, settled.radii, (0.06, 0.06, 0.24))
    print(f"twin Z={z:.4f} (LIGGGHTS {REFERENCE['settle_t0.2_1rank']['coordination']:.4f})")
    assert z == pytest.approx(REFERENCE["settle_t0.2_1rank"]["coordination"], rel=0.05)

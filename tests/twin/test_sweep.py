"""Sweeps: Table I at the continuum rung, summary columns, resume, workers, dask, CLI."""
import pandas as pd
import pytest

from rockrotate.pipeline import SUMMARY_COLUMNS
from twin.cli import main
from twin.errors import SimulationError
from twin.sweep import parse_size_ratios, phase_diagram, run_sweep, sweep_specs

VERDICTS = {"mixed", "segregated", "boundary", "inconclusive"}


def test_parse_size_ratios():
    assert parse_size_ratios(["3/5", "2/3"]) == [(3.0, 5.0), (2.0, 3.0)]
    assert parse_size_ratios(["0.6"], large_mm=5.0) == [(3.0, 5.0)]
    with pytest.raises(SimulationError, match="SMALL/LARGE"):
        parse_size_ratios(["three/five"])
    with pytest.raises(SimulationError, match="0 < small < large"):
        parse_size_ratios(["5/3"])


def test_default_specs_are_table_one():
    specs = sweep_specs()
    assert len(specs) == 25
    assert {round(s.small_mm / s.large_mm, 2) for s in specs} == {0.4, 0.5, 0.6, 0.67, 0.75}
    assert {s.length_cm for s in specs} == {46, 76, 130, 185, 246}
    assert {s.rocks for s in specs} == {60}
    assert {s.rocks for s in sweep_specs(fidelity="periodic")} == {12}


def test_table_one_sweep_summary_resume_and_physics(tmp_path):
    out = tmp_path / "sweep"
    lengths = (46, 76, 130, 185, 246, 1200, 3000)
    specs = sweep_specs(lengths_cm=lengths)
    summary = run_sweep(specs, out)
    written = pd.read_csv(out / "summary.csv")
    assert list(written.columns[:len(SUMMARY_COLUMNS)]) == list(SUMMARY_COLUMNS)
    assert len(written) == 35 and set(written.verdict) <= VERDICTS
    table_one = summary[summary.length_cm <= 246]
    # With the paper's constants the model puts the boundary far beyond 246 cm (Eq. 16 says
    # 409 cm for d_bar = 0.6): Table I mixes wherever the control has plateaued.
    assert set(table_one.verdict) <= {"mixed", "inconclusive"}
    assert (table_one.verdict == "mixed").sum() >= 23
    assert set(summary[summary.length_cm == 3000].verdict) == {"segregated"}
    # For each size ratio the verdict moves from mixed to segregated as the tube lengthens,
    # never back (inconclusive runs aside).
    rank = {"mixed": 0, "boundary": 1, "segregated": 2}
    for _, group in summary.groupby("size_ratio"):
        seq = [rank[v] for v in group.sort_values("length_cm").verdict if v in rank]
        assert seq == sorted(seq)
    diagram = phase_diagram(summary)
    assert diagram.shape == (5, 7)
    # Restart: nothing is re-run, and the summary is the same.
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/verdict.json")}
    again = run_sweep(specs, out)
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/verdict.json")} == stamps
    pd.testing.assert_frame_equal(again, summary)
    # A changed parameter (rocks) makes the runs unfinished again.
    changed = sweep_specs(pairs=[(3.0, 5.0)], lengths_cm=[46], rocks=20)
    run_sweep(changed, out)
    assert (out / "runs" / "d3-5_L46_H1.8" / "verdict.json").stat().st_mtime_ns != stamps[
        out / "runs" / "d3-5_L46_H1.8" / "verdict.json"]


@pytest.mark.slow  # worker processes and a dask cluster start up slowly on 2 cores
def test_workers_and_dask_give_the_same_summary(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = sweep_specs(pairs=[(2.0, 5.0)], lengths_cm=[46, 246])
    serial = run_sweep(specs, tmp_path / "serial")
    pooled = run_sweep(specs, tmp_path / "pooled", workers=2)
    columns = [c for c in serial.columns if c != "folder"]
    pd.testing.assert_frame_equal(serial[columns], pooled[columns])
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=":0") as cluster:
        clustered = run_sweep(specs, tmp_path / "dask", scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(serial[columns], clustered[columns])


def test_sweep_cli_and_dem_rungs(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", "--size-ratios", "3/5", "0.75", "--large-mm", "4", "--lengths-cm",
                 "46", "246", "--out", str(out)]) == 0
    summary = pd.read_csv(out / "summary.csv")
    assert summary[["small_mm", "large_mm"]].drop_duplicates().values.tolist() == [[3, 5],
                                                                                     [3, 4]]
    assert "4 runs" in capsys.readouterr().err


@pytest.mark.slow
def test_tube_rung_sweep_of_one_short_tube(tmp_path):
    from twin.tube_rung import TubeConfig

    specs = sweep_specs(pairs=[(3.0, 5.0)], lengths_cm=[6], rocks=2, fidelity="tube")
    summary = run_sweep(specs, tmp_path / "s", tube_config=TubeConfig(youngs_modulus=3e6,
                                                                       threads=1))
    assert list(summary.columns[:len(SUMMARY_COLUMNS)]) == list(SUMMARY_COLUMNS)
    assert summary.fidelity.tolist() == ["tube"] and summary.verdict.iloc[0] in VERDICTS
    again = run_sweep(specs, tmp_path / "s", tube_config=TubeConfig(youngs_modulus=3e6,
                                                                     threads=1))
    pd.testing.assert_frame_equal(again, summary)  # finished: skipped


def test_sweep_specs_carry_the_rock_angle(tmp_path):
    specs = sweep_specs(pairs=[(3.0, 5.0)], lengths_cm=[46, 130], fidelity="periodic",
                        rock_deg=24)
    assert [s.rock_deg for s in specs] == [24, 24]
    assert [s.name for s in specs] == ["d3-5_L46_H1.8_rock24", "d3-5_L130_H1.8_rock24"]
    assert main(["sweep", "--size-ratios", "3/5", "--lengths-cm", "46", "--rock-deg", "24",
                 "--no-progress", "--out", str(tmp_path / "s")]) == 1  # continuum: an error
    assert not (tmp_path / "s").exists()

"""The two-thread paths of measure_image give the one-thread results to the bit.

``threads.shared_map`` must return the tasks' results in order, raise a task's error, and not
wait for a worker that is busy with something else (the count running ahead).

``kernels.classify_tube_serial`` (the count on a worker thread) must equal the parallel
``classify_tube``, and so must the count finished from the lattice's packed sums
(``kernels.lattice_sums`` during the fit, ``kernels.count_lattice`` after it), clipped pixels
and pixels outside the image included; the count that ``measure_image`` starts during the
bead-size check, at the cells' pitch, must be kept only when the check's pitch is that pitch,
and either way the counts must be those of counting at the check's pitch directly.
"""
import threading

import numpy as np
import pytest

import rockrotate.measure as measure
from rockrotate.measure import LUT_AXES, _prepare, classify_tube_frame, lattice_sums, measure_image
from rockrotate.painter import HARD_CASES
from rockrotate.segment import fit_samples, lookup_table
from rockrotate.threads import POOL, shared_map
from rockrotate.tube import TubeGeometry


@pytest.fixture(scope="module")
def tilted(paint):
    return paint(seed=5, pattern="partial", length_px=600, height_px=160, tilt_deg=12.0)


@pytest.mark.parametrize("pitch", [1, 2, 3])
@pytest.mark.parametrize("angle_deg", [0.0, 12.0])
def test_serial_kernel_equals_the_parallel_one(tilted, pitch, angle_deg):
    prep = _prepare(tilted.image, roi=None, scale=1.0)
    model = fit_samples([prep.sample], seed=0)
    tube = prep.tube
    if angle_deg == 0.0:   # a level tube of the same size: the run path
        tube = TubeGeometry(origin_xy=(40.0, 150.0), angle_deg=0.0, length_px=500,
                            height_px=120)
    for labels in (False, True):
        want = classify_tube_frame(prep.rgb, tube, model, prep.sample.coef, grid=(3, 7),
                                   labels=labels, brightness=labels, pitch=pitch)
        got = classify_tube_frame(prep.rgb, tube, model, prep.sample.coef, grid=(3, 7),
                                  labels=labels, brightness=labels, pitch=pitch, serial=True)
        assert want[0].sum() + want[1].sum() > 0
        for a, b in zip(want, got):
            if a is None:
                assert b is None
            else:
                np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("case", ["clean", "specular_strong"])
@pytest.mark.parametrize("pitch", [2, 3, 4])
def test_count_from_the_lattice_sums_equals_the_kernel(paint, case, pitch):
    # a tilted tube, the same tube level, and one reaching past the image's corner
    kwargs = {} if case == "clean" else HARD_CASES[case]
    painted = paint(seed=6, pattern="partial", length_px=600, height_px=160, tilt_deg=8.0,
                    **kwargs)
    prep = _prepare(painted.image, roi=None, scale=1.0)
    model = fit_samples([prep.sample], seed=0)
    assert tuple(lookup_table(model)[1]) == LUT_AXES
    (x0, y0), (x2, y2) = prep.tube.corners_xy[0], prep.tube.corners_xy[2]
    tubes = [prep.tube,
             TubeGeometry(origin_xy=(x0 + 20.5, y0 + 40.25), angle_deg=0.0, length_px=500,
                          height_px=60),
             TubeGeometry(origin_xy=(x2 - 200.0, y2 - 80.0), angle_deg=-5.0, length_px=400,
                          height_px=150)]
    clipped = 0
    for tube in tubes:
        for grid in ((3, 7), (1, 1)):
            want = classify_tube_frame(prep.rgb, tube, model, prep.sample.coef, grid=grid,
                                       pitch=pitch)
            sums = lattice_sums(prep.rgb, tube, pitch)
            clipped += int(np.sum(sums >= 1 << 60))
            got = classify_tube_frame(prep.rgb, tube, model, prep.sample.coef, grid=grid,
                                      pitch=pitch, sums=sums)
            assert want[0].sum() > 0 and want[1].sum() > 0
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        assert np.any(sums < 0) == (tube is tubes[2])   # only the last reaches outside
    assert (clipped > 0) == (case == "specular_strong")


@pytest.mark.parametrize("grid, ahead_pitch, max_points", [((1, 4), 3, None), ((1, 2), 4, None),
                                                        ((1, 4), 3, 60_000)])
def test_count_ahead_is_kept_only_at_the_checked_pitch(paint, monkeypatch, grid, ahead_pitch,
                                                       max_points):
    # 1600 x 400 px, small beads of 7 px radius: the check's pitch is 3; cells of 160,000 px
    # allow pitch 3 (the count ahead is kept), of 320,000 px pitch 4 (it is not: recounted);
    # a lattice of more than AHEAD_MAX_POINTS (71,000 points at pitch 3 against 60,000) is
    # not counted ahead on one worker but after the check on both cores
    if max_points is not None:
        monkeypatch.setattr(measure, "AHEAD_MAX_POINTS", max_points)
    image = paint(seed=5, pattern="partial", length_px=1600, height_px=400).image
    fixed = measure_image(image, grid=grid, count_pitch_px=3)
    calls = []
    real = measure.classify_tube_frame

    def spy(rgb, tube, *args, serial=False, pitch=1, **kwargs):
        if tube.length_px > 1000:   # the whole tube, not a size-check window
            calls.append((serial, pitch))
        return real(rgb, tube, *args, serial=serial, pitch=pitch, **kwargs)

    monkeypatch.setattr(measure, "classify_tube_frame", spy)
    auto = measure_image(image, grid=grid)
    assert auto.count_pitch == 3
    want_calls = ([(False, 3)] if max_points is not None else
                  [(True, 3)] if ahead_pitch == 3 else [(True, 4), (False, 3)])
    assert calls == want_calls
    np.testing.assert_array_equal(auto.count_a, fixed.count_a)
    np.testing.assert_array_equal(auto.count_b, fixed.count_b)
    assert auto.intensity_of_segregation == fixed.intensity_of_segregation
    assert auto.model == fixed.model


def test_shared_map_keeps_order_and_does_not_wait_for_a_busy_worker():
    release = threading.Event()
    busy = POOL.submit(release.wait, 30)   # one worker taken, as by the count ahead
    try:
        assert shared_map(lambda x: x * x, range(20)) == [x * x for x in range(20)]
        assert shared_map(lambda x: x, []) == [] and shared_map(lambda x: -x, [4]) == [-4]
        assert not busy.done()
    finally:
        release.set()
        busy.result()


def test_shared_map_raises_a_task_error():
    def task(x):
        if x == 3:
            raise ValueError("task 3 failed")
        return x

    with pytest.raises(ValueError, match="task 3 failed"):
        shared_map(task, range(8))

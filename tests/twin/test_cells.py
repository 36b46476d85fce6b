"""Cell list + half Verlet list against brute force; history survives re-sorting."""
import numpy as np
import pytest

from twin.kernels import cells


def build(x, r, lo, length, periodic, skin, ncell, inv_mass=None):
    n = len(x)
    inv_mass = np.ones(n) if inv_mass is None else inv_mass
    ncell = np.array(ncell, np.int64)
    nc = int(np.prod(ncell))
    cell_of, counts = np.zeros(n, np.int64), np.zeros(n, np.int64)
    cell_count, cell_start = np.zeros(nc, np.int64), np.zeros(nc + 1, np.int64)
    cell_beads, start = np.zeros(n, np.int64), np.zeros(n + 1, np.int64)
    x = x.copy()
    cells.wrap_positions(x, lo, length, periodic)
    cells.bin_beads(x, lo, ncell / length, ncell, cell_of, cell_count, cell_start, cell_beads)
    args = (x, r, inv_mass, cell_of, cell_start, cell_beads, ncell, length, periodic, skin)
    cells.neighbours(False, *args, start, counts)
    total = cells.prefix_sum(counts, start)
    nbr = np.zeros(total, np.int64)
    cells.neighbours(True, *args, start, nbr)
    return {(i, int(j)) for i in range(n) for j in nbr[start[i]:start[i + 1]]}, start, nbr


def brute(x, r, length, periodic, skin, inv_mass=None):
    """All pairs i < j closer than r_i + r_j + skin (minimum image), by numpy broadcasting."""
    d = x[:, None, :] - x[None, :, :]
    d -= length * np.round(d / length) * periodic
    close = (d ** 2).sum(-1) < (r[:, None] + r[None, :] + skin) ** 2
    if inv_mass is not None:
        close &= ~((inv_mass[:, None] == 0) & (inv_mass[None, :] == 0))
    i, j = np.nonzero(np.triu(close, 1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, False),
                                      (True, True, True), (False, True, False)])
def test_half_list_equals_brute_force(periodic, rng):
    # Bidisperse beads (size ratio 0.4) in a box, some outside the box on periodic axes.
    n = 400
    lo = np.zeros(3)
    length = np.array([0.02, 0.015, 0.012])
    periodic = np.array(periodic)
    x = rng.uniform(0, 1, (n, 3)) * length
    x[:20] += length * periodic  # unwrapped images must be found too
    r = np.where(rng.uniform(size=n) < 0.5, 0.0015, 0.0006)
    skin = 0.0003
    ncell = np.maximum(1, np.floor(length / (2 * r.max() + skin))).astype(int)
    got, start, nbr = build(x, r, lo, length, periodic, skin, ncell)
    assert got == brute(x, r, length, periodic, skin)
    assert all(j > i for i, j in got)  # a half list: each pair once, in the lower row


@pytest.mark.parametrize("cap", [64, 3])
def test_one_pass_gather_equals_the_two_pass_list(rng, cap):
    # gather + compact (the engine's one-pass build) gives the two-pass list entry for
    # entry; a cap too small for some rows still counts them right (the engine then
    # falls back to the fill pass).
    n = 300
    length = np.array([0.02, 0.015, 0.012])
    periodic = np.array([True, True, False])
    x = rng.uniform(0, 1, (n, 3)) * length
    r = np.where(rng.uniform(size=n) < 0.5, 0.0015, 0.0006)
    ncell = np.maximum(1, np.floor(length / (2 * r.max() + 0.0003))).astype(np.int64)
    _, start, nbr = build(x, r, np.zeros(3), length, periodic, 0.0003, ncell)
    cell_of, cell_count = np.zeros(n, np.int64), np.zeros(int(np.prod(ncell)), np.int64)
    cell_start, cell_beads = np.zeros(cell_count.size + 1, np.int64), np.zeros(n, np.int64)
    cells.bin_beads(x, np.zeros(3), ncell / length, ncell, cell_of, cell_count, cell_start,
                    cell_beads)
    args = (x, r, np.ones(n), cell_of, cell_start, cell_beads, ncell, length, periodic, 0.0003)
    for gather, compact in ((cells.gather_neighbours, cells.compact_neighbours),
                            (cells.gather_neighbours_serial, cells.compact_neighbours_serial)):
        scratch, counts = np.zeros(n * cap, np.int64), np.zeros(n, np.int64)
        gather(*args, scratch, counts)
        np.testing.assert_array_equal(counts, np.diff(start))
        if counts.max() <= cap:
            got = np.zeros(start[-1], np.int64)
            compact(scratch, start, got)
            np.testing.assert_array_equal(got, nbr)
        else:
            assert cap == 3  # some rows of this scene have more than 3 neighbours


def test_frozen_pairs_are_skipped(rng):
    n = 100
    length = np.full(3, 0.01)
    x = rng.uniform(0, 0.01, (n, 3))
    r = np.full(n, 0.001)
    inv_mass = np.where(np.arange(n) < 50, 0.0, 1.0)
    got, _, _ = build(x, r, np.zeros(3), length, np.zeros(3, bool), 0.0002, [3, 3, 3],
                      inv_mass)
    assert got == brute(x, r, length, np.zeros(3, bool), 0.0002, inv_mass)


def test_balance_chunks_splits_work_evenly_and_bounds_the_touched_rows():
    # 1000 rows with 7 neighbours each, j in i+1 .. i+7 (capped at 999)
    start = np.r_[0, np.cumsum(np.full(1000, 7))].astype(np.int64)
    nbr = np.minimum(np.repeat(np.arange(1000), 7) + np.tile(np.arange(1, 8), 1000), 999)
    bounds = np.zeros((4, 3), np.int64)
    cells.balance_chunks(start, nbr, bounds)
    assert bounds[0, 0] == 0 and bounds[-1, 1] == 1000
    np.testing.assert_array_equal(bounds[1:, 0], bounds[:-1, 1])  # contiguous
    assert np.all(np.abs(bounds[:, 1] - bounds[:, 0] - 250) <= 1)
    np.testing.assert_array_equal(bounds[:, 2], np.minimum(bounds[:, 1] + 7, 1000))


def test_permute_moves_history_to_the_new_lower_index():
    n, k = 4, 2
    partner = np.full((n, k), -1, np.int64)
    shear = np.zeros((n, k, 3))
    partner[0, 0], shear[0, 0] = 3, (1.0, 2.0, 3.0)   # pair (0, 3)
    partner[1, 1], shear[1, 1] = 2, (4.0, 5.0, 6.0)   # pair (1, 2)
    perm = np.array([3, 2, 1, 0], np.int64)            # reverse: old 3 -> new 0 ...
    inverse = np.zeros(n, np.int64)
    vec = np.arange(12.0).reshape(n, 3)
    sca = np.arange(4.0)
    ids = np.arange(4, dtype=np.int64)
    wall = np.zeros((n, 1, 3))
    status = cells.permute_beads(perm, inverse, (vec,), (sca,), (ids,), partner, shear, wall,
                                 np.zeros((n, 3)), np.zeros(n), np.zeros(n, np.int64),
                                 np.zeros((n, k), np.int64), np.zeros((n, k, 3)),
                                 np.zeros((n, 1, 3)))
    assert status == 0
    np.testing.assert_array_equal(ids, [3, 2, 1, 0])
    np.testing.assert_array_equal(vec[0], [9.0, 10.0, 11.0])
    # pair (0, 3) is now (3, 0) -> stored in row 0 with partner 3, spring negated
    assert partner[0, 0] == 3 and np.all(shear[0, 0] == (-1.0, -2.0, -3.0))
    assert partner[1, 0] == 2 and np.all(shear[1, 0] == (-4.0, -5.0, -6.0))
    assert (partner >= 0).sum() == 2


def test_binning_compiled_equals_plain(rng):
    x = rng.uniform(0, 0.01, (50, 3))
    out = []
    for fn in (cells.bin_beads, cells.bin_beads.py_func):
        arrs = (np.zeros(50, np.int64), np.zeros(27, np.int64), np.zeros(28, np.int64),
                np.zeros(50, np.int64))
        fn(x, np.zeros(3), np.full(3, 300.0), np.array([3, 3, 3]), *arrs)
        out.append(arrs)
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)

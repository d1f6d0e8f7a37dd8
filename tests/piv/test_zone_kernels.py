"""The body pass's zones (`_body_kernels._paint_rows`, `_zone_min`, `_zone_general`) and its
shortcut for windows of large bodies only (`_no_small_cells`) against NumPy and the pixel
scan they stand for."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import _body_kernels as BK


def _random_runs(rng, n, rows, cols):
    """(3, n) int32 runs (row, first, end) inside rows x cols, some poking out of it."""
    r = rng.integers(-3, rows + 3, n)
    a = rng.integers(-6, cols + 2, n)
    b = a + rng.integers(1, 12, n)
    return np.array([r, a, b], np.int32)


def _pixels(runs, n):
    """The (row, column) pixels of the first n runs."""
    out = [(y, x) for y, a, b in runs[:, :n].T for x in range(a, b)]
    return np.array(out, np.int64).reshape(-1, 2)


@pytest.mark.parametrize("seed", range(6))
def test_painted_row_distances_equal_numpy(seed):
    """``hd`` lowered to each pixel's distance along its row to the runs (capped at rz + 1),
    whatever it held before (values at most rz + 1)."""
    rng = np.random.default_rng(seed)
    rz = int(rng.integers(1, 6))
    nr, nw = int(rng.integers(3, 30)), int(rng.integers(3, 70))
    hr0, zc0 = int(rng.integers(-5, 5)), int(rng.integers(-5, 5))
    runs = _random_runs(rng, 25, nr + hr0, nw + zc0)
    hd = rng.integers(0, rz + 2, (nr, nw)).astype(np.uint8)
    want = hd.astype(np.int64)
    x = np.arange(nw) + zc0
    for y, a, b in runs.T:
        if 0 <= y - hr0 < nr:
            d = np.maximum(np.maximum(a - x, x - b + 1), 0)
            near = (x >= a - rz) & (x < b + rz)
            want[y - hr0] = np.where(near, np.minimum(want[y - hr0], d), want[y - hr0])
    BK._paint_rows(runs, 0, runs.shape[1], hr0, zc0, rz, hd)
    np.testing.assert_array_equal(hd, want)


@pytest.mark.parametrize("seed", range(6))
def test_zone_distances_equal_numpy(seed):
    """``_zone_min``: the least of max(|dy|, h) over the rz rows either side, for all zone
    rows at once."""
    rng = np.random.default_rng(seed)
    rz = int(rng.integers(1, 6))
    nzr, nw = int(rng.integers(1, 40)), int(rng.integers(1, 90))
    hgrid = rng.integers(0, rz + 2, (nzr + 2 * rz, nw)).astype(np.uint8)
    spare = rng.integers(0, 255, 9000).astype(np.uint8)  # scratch larger than needed
    hf = np.concatenate([hgrid.ravel(), spare[:50]])
    d = spare.copy()
    BK._zone_min(hf, nzr, nw, rz, d)
    stack = [np.maximum(abs(dy), hgrid[rz + dy : rz + dy + nzr]) for dy in range(-rz, rz + 1)]
    np.testing.assert_array_equal(d[: nzr * nw].reshape(nzr, nw), np.min(stack, axis=0))
    np.testing.assert_array_equal(d[nzr * nw :], spare[nzr * nw :])  # nothing beyond


@pytest.mark.parametrize("seed", range(8))
def test_zone_runs_equal_the_chessboard_definition(seed):
    """``_zone_general``: the runs of the pixels of the rectangle within chessboard distance
    rz of ``mine`` and strictly nearer to it than to ``other``, from brute-force distances."""
    rng = np.random.default_rng(seed)
    rz = 4
    zr0, zc0 = int(rng.integers(0, 20)), int(rng.integers(0, 20))
    zr1, zc1 = zr0 + int(rng.integers(1, 50)), zc0 + int(rng.integers(1, 60))
    mine = _random_runs(rng, 6, zr1, zc1)
    mine[0] = np.clip(mine[0], zr0 - rz, zr1 + rz)
    other = _random_runs(rng, 10, zr1 + 8, zc1 + 8)
    side = BK.MAX_RECT
    scratch = [np.full((side, side), 77, np.uint8) for _ in range(2)]
    scratch += [np.full(side * side, 77, np.uint8) for _ in range(2)]
    z = np.empty((3, side * side), np.int32)
    nz = BK._zone_general(mine, 0, 6, other, 10, zr0, zr1, zc0, zc1, rz, *scratch, z)
    yy, xx = np.mgrid[zr0:zr1, zc0:zc1]

    def dist(runs):
        p = _pixels(runs, runs.shape[1])
        if len(p) == 0:
            return np.full(yy.shape, rz + 1)
        d = np.maximum(abs(yy[..., None] - p[:, 0]), abs(xx[..., None] - p[:, 1]))
        return np.minimum(d.min(axis=-1), rz + 1)

    dm, do = dist(mine), dist(other)
    take = (dm <= rz) & (dm < do)
    got = np.zeros_like(take)
    for y, a, b in z[:, :nz].T:
        assert zr0 <= y < zr1 and zc0 <= a < b <= zc1
        assert not got[y - zr0, a - zc0 : b - zc0].any()
        got[y - zr0, a - zc0 : b - zc0] = True
    np.testing.assert_array_equal(got, take)
    # maximal runs: no two runs of a row touch
    ends = {(y, b) for y, a, b in z[:, :nz].T}
    assert not any((y, a) in ends for y, a, b in z[:, :nz].T)


@pytest.mark.parametrize("seed", range(4))
def test_empty_cells_mean_large_bodies_only(seed):
    """Where the cells a window overlaps hold no small body, the pixel scan finds none
    either; on random blobs labelled as the body pass labels them, windows of both kinds
    occur."""
    rng = np.random.default_rng(seed)
    h = w = 128
    white = np.zeros((h, w), bool)
    for r, c, s in zip(*rng.integers(0, 120, (2, 40)), rng.integers(1, 10, 40), strict=True):
        white[r : r + s, c : c + rng.integers(1, 8)] = True  # small specks
    for r, c in rng.integers(0, 100, (6, 2)):
        white[r : r + 30, c : c + 30] = True  # large slabs
    lab = np.zeros((h, w), np.int32)
    runs = np.empty((3, h * w), np.int32)
    bodies = np.empty((h * w, 10), np.int64)
    done = np.zeros((h // BK.TILE, w // BK.TILE), bool)
    cells = np.zeros((BK.CELL_SLOTS + 1, h // BK.CELL, w // BK.CELL), np.int32)
    n_runs = n_bodies = 0
    seen = {True: 0, False: 0}
    win, cap, rz = 16, 120, 4
    for r0, c0 in rng.integers(0, h - win, (300, 2)):
        r0, c0 = int(r0) // 8 * 8, int(c0) // 8 * 8
        r1, c1 = r0 + win, c0 + win
        n_runs, nb = BK._label_rect(white, lab, done, runs, n_runs, bodies, n_bodies, r0, r1,
                                    c0, c1, cap, rz)  # fmt: skip
        for t in range(n_bodies, nb):
            BK._register(cells, bodies[t], t)
        n_bodies = nb
        empty = BK._no_small_cells(cells, r0, r1, c0, c1)
        small = white[r0:r1, c0:c1] & (lab[r0:r1, c0:c1] != -1)
        if empty:
            assert not small.any()
            assert BK._large_only(white, lab, r0, r1, c0, c1)
        seen[empty] += 1
    assert seen[True] > 10 and seen[False] > 10


@pytest.mark.parametrize("seed", range(3))
def test_refit_fields_at_the_rejected_windows(seed):
    """``_kernels.refit_fields``: at the rejected windows the re-fits' u, v, lambda, q (from
    the fit rows, u = dc, v = -dr), the first fit's where it is taken again, NaN elsewhere;
    every other entry untouched."""
    from granpiv.piv import _kernels

    rng = np.random.default_rng(seed)
    ny, nx = 9, 13
    first = tuple(rng.normal(size=(ny, nx)) for _ in range(4))
    bad = np.sort(rng.choice(ny * nx, 40, replace=False))
    pick = rng.permutation(bad)
    idx, same = np.sort(pick[:15]), np.sort(pick[15:25])  # the rest: no finite median
    res = rng.normal(size=(idx.size, 6))
    f = rng.normal(size=(4, ny * nx))
    want = f.copy()
    want[:, bad] = np.nan
    want[:, idx] = [res[:, 1], -res[:, 0], res[:, 2], res[:, 5]]
    want[:, same] = [a.ravel()[same] for a in first]
    _kernels.refit_fields(res, idx, same, bad, first, f)
    np.testing.assert_array_equal(f, want)


@pytest.mark.parametrize("seed", range(4))
def test_zone_sums_on_transposed_images_equal_the_row_major_ones(seed):
    """``_zone_sums`` on transposed images (eight runs of consecutive rows side by side,
    ``_rows_sums8``, where the processor fuses multiply-adds: ``_simd.HAS_FMA``) against
    the same zone on the row-major images (run by run, scalar): the same seven numbers,
    bit for bit, for zones of consecutive rows, rows with two runs, empty runs, runs cut
    by the margin and offsets up to 3 px."""
    rng = np.random.default_rng(seed)
    h, w = 61, 73
    a, b = (rng.random((h, w)).astype(np.float32) for _ in range(2))
    at, bt = np.ascontiguousarray(a.T).ravel(), np.ascontiguousarray(b.T).ravel()
    grouped = 0
    for _ in range(200):
        z = np.zeros((3, 64), np.int32)
        n, y = 0, int(rng.integers(-2, 30))
        while n < int(rng.integers(1, 40)):
            x0 = int(rng.integers(-3, w))
            z[:, n] = (y, x0, x0 + int(rng.integers(0, 30)))
            n += 1
            y += int(rng.random() < 0.9)  # mostly one run a row
        grouped += n >= 8
        ir, ic = (int(v) for v in rng.integers(-3, 4, 2))
        margin = int(rng.integers(2, 6))
        got = BK._zone_sums(at, bt, h, w, 1, h, z, n, ir, ic, margin)
        want = BK._zone_sums(a.ravel(), b.ravel(), h, w, w, 1, z, n, ir, ic, margin)
        assert got == want
    assert grouped > 50  # (the vector path where HAS_FMA)

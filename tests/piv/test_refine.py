"""The gradient-fit kernels against a slow, obvious NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import _kernels
from granpiv.piv.passes import PIVSettings
from granpiv.piv.prepare import prepare_frame
from tests.helpers.scenes import translation_pair

TOL = 1e-4  # px: float32 sums in the kernels, float64 in the reference


def gradients(img):
    """4th-order central differences along rows and columns, NumPy, float64 (edges replicated)."""
    f = np.pad(img.astype(float), 2, mode="edge")
    d_r = (f[:-4, 2:-2] - 8 * f[1:-3, 2:-2] + 8 * f[3:-1, 2:-2] - f[4:, 2:-2]) / 12
    d_c = (f[2:-2, :-4] - 8 * f[2:-2, 1:-3] + 8 * f[2:-2, 3:-1] - f[2:-2, 4:]) / 12
    return d_r, d_c


def reference_refine(a, b, r0, c0, win, d0, n_iter, margin):
    """Symmetric Lucas-Kanade with integer window offsets, one window at a time, in NumPy."""
    gra, gca = gradients(a)
    grb, gcb = gradients(b)
    h, w = a.shape
    est = np.array(d0, float)
    for _ in range(n_iter):
        ir, ic = (int(np.floor(t + 0.5)) for t in est)
        lr, lc = ir // 2, ic // 2
        hr, hc = ir - lr, ic - lc
        rows = np.arange(r0, r0 + win)
        cols = np.arange(c0, c0 + win)
        ya, yb = rows - lr, rows + hr
        xa, xb = cols - lc, cols + hc
        keep_r = (ya >= margin) & (ya < h - margin) & (yb >= margin) & (yb < h - margin)
        keep_c = (xa >= margin) & (xa < w - margin) & (xb >= margin) & (xb < w - margin)
        ya, yb, xa, xb = ya[keep_r], yb[keep_r], xa[keep_c], xb[keep_c]
        sa = np.ix_(ya, xa)
        sb = np.ix_(yb, xb)
        g_r = 0.5 * (gra[sa].astype(float) + grb[sb])
        g_c = 0.5 * (gca[sa].astype(float) + gcb[sb])
        it = b[sb].astype(float) - a[sa]
        grc = np.sum(g_r * g_c)
        G = np.array([[np.sum(g_r * g_r), grc], [grc, np.sum(g_c * g_c)]])
        rhs = -np.array([np.sum(g_r * it), np.sum(g_c * it)])
        if np.linalg.det(G) <= 1e-12 * np.trace(G) ** 2 or np.trace(G) <= 0:
            return np.array([np.nan, np.nan])  # an empty window: no gradient, no fit
        e = np.clip(np.linalg.solve(G, rhs), -2.0, 2.0)
        est = np.array([ir, ic]) + e
        if np.all(np.abs(e) <= 0.5):
            break
    return est


@pytest.fixture(scope="module")
def frames():
    a, b = translation_pair(np.random.default_rng(9), (112, 144), (2.6, -1.3))
    st = PIVSettings()
    return prepare_frame(a, st), prepare_frame(b, st)


def test_kernels_match_the_reference(frames):
    pa, pb = frames
    imgs = (pa.smooth, pb.smooth)
    r0 = np.repeat(np.arange(0, 112 - 31, 16), 7)
    c0 = np.tile(np.arange(0, 144 - 31, 16), 6)[: r0.size]
    r0 = r0[: c0.size]
    rng = np.random.default_rng(1)
    d0 = np.c_[1.3 + rng.uniform(-1, 1, r0.size), 2.6 + rng.uniform(-1, 1, r0.size)]
    out = np.empty((r0.size, 5))
    _kernels.lk_refine(*imgs, r0, c0, 32, d0[:, 0].copy(), d0[:, 1].copy(), 6, 5, out)
    blk = np.empty((r0.size, 5))
    _kernels.lk_refine_blocks(
        *imgs, r0, c0, 32, 16, 0, 0, d0[:, 0].copy(), d0[:, 1].copy(), 6, 5, blk
    )
    for k in range(r0.size):
        want = reference_refine(*imgs, r0[k], c0[k], 32, d0[k], 6, 5)
        np.testing.assert_allclose(out[k, :2], want, atol=TOL, equal_nan=True)
        np.testing.assert_allclose(blk[k, :2], want, atol=TOL, equal_nan=True)
    # predictors within a pixel: every fit with a gradient converges (last residual within 1 px)
    fitted = np.isfinite(out[:, 0])
    assert fitted.mean() > 0.5
    assert np.all(out[fitted, 4] == 1.0) and np.all(blk[fitted, 4] == 1.0)
    # frame b is frame a moved right 2.6 px and down 1.3 px: rows +1.3, columns +2.6
    assert np.allclose(np.nanmedian(out[:, :2], axis=0), [1.3, 2.6], atol=0.05)


def _pair_fits(window, step, seed):
    """Prepared frames of a drifting pair, the windows of its grid and two sets of starts
    (rows, columns: px) a pixel apart."""
    from granpiv.piv.grid import make_grid

    a, b = translation_pair(np.random.default_rng(seed), (160, 176), (2.6, -1.3))
    st = PIVSettings(window=window, step=step)
    pa, pb = prepare_frame(a, st), prepare_frame(b, st)
    grid = make_grid(a.shape, window, step)
    r0 = np.repeat(grid.r0, grid.n[1])
    c0 = np.tile(grid.c0, grid.n[0])
    rng = np.random.default_rng(seed)
    d1 = np.c_[1.3 + rng.uniform(-1, 1, r0.size), 2.6 + rng.uniform(-1, 1, r0.size)]
    d2 = d1 + rng.choice([-1.0, 0.0, 1.0], d1.shape)
    return pa, pb, r0, c0, d1, d2


@pytest.mark.parametrize("window, step", [(16, 8), (32, 16), (32, 32)])
def test_the_block_cache_shared_by_a_pairs_fits_gives_the_same_numbers(window, step):
    """The fits of one pair share the thread's block cache under the pair's stamp
    (passes._lk): a second fit of some windows from other starts, windows in any order,
    and a fit of another pair after it give bit for bit what fresh fits give."""
    from granpiv.piv import passes

    pa, pb, r0, c0, d1, d2 = _pair_fits(window, step, 3)
    qa, qb, *_ = _pair_fits(window, step, 4)  # another pair, the same grid

    def fit(a, b, sel, d, stamp=None):
        out = passes._lk(a, b, r0[sel], c0[sel], window, d[sel, 0], d[sel, 1], 6, 5, step, stamp)
        return np.array(out, dtype=np.float64)

    every = np.arange(r0.size)
    some = np.random.default_rng(0).permutation(r0.size)[: r0.size // 3]
    stamp = passes._new_stamp()
    first = fit(pa, pb, every, d1, stamp)
    again = fit(pa, pb, some, d2, stamp)  # many blocks from the first fit's entries
    other = fit(qa, qb, every, d1)  # the same cache, another pair's stamp
    np.testing.assert_array_equal(first, fit(pa, pb, every, d1))
    np.testing.assert_array_equal(again, fit(pa, pb, some, d2))
    np.testing.assert_array_equal(other, fit(qa, qb, every, d1, passes._new_stamp()))
    # and as the kernel that makes its own cache, windows in grid order
    g = np.gcd(window, step)
    kern = _kernels.lk_refine_blocks_t if g <= 16 else _kernels.lk_refine_blocks
    imgs = (pa.smooth_t, pb.smooth_t) if g <= 16 else (pa.smooth, pb.smooth)
    out = np.empty((some.size, 6))
    org = (int(r0[0] % g), int(c0[0] % g))
    kern(*imgs, r0[some], c0[some], window, g, *org, d2[some, 0], d2[some, 1], 6, 5, out)
    want = np.array([out[:, 0], out[:, 1], out[:, 2], out[:, 4] > 0, out[:, 5]])
    np.testing.assert_array_equal(again, want)
    assert np.isfinite(first[0]).mean() > 0.5  # the windows were fitted

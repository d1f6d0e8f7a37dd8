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

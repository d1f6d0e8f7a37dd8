"""The fine fit's block sums on transposed images (8 rows a vector, `_kernels._lane_sums8`)
against the row-major kernel they replace, bit for bit, and against NumPy."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import _kernels


def _images(rng, h, w):
    """Two float32 images like the fit's (smooth blobs in [0, 1] plus a little noise), and
    frame b a shifted, noisier copy of a."""
    y, x = np.mgrid[:h, :w]
    a = np.zeros((h, w))
    for _ in range(12):
        cy, cx, s = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(2, 6)
        a += np.exp(-((y - cy) ** 2 + (x - cx) ** 2) / (2 * s * s))
    a = np.clip(a, 0, 1) + rng.normal(0, 0.01, (h, w))
    b = np.roll(a, (1, -2), (0, 1)) + rng.normal(0, 0.02, (h, w))
    return a.astype(np.float32), b.astype(np.float32)


def _numpy_sums(a, b, r, c, g, ir, ic, margin):
    """The seven sums of a block in float64 NumPy (what the kernels compute in float32)."""
    h, w = a.shape
    lr, lc = ir // 2, ic // 2
    hr, hc = ir - lr, ic - lc
    rows, cols = np.arange(r, r + g), np.arange(c, c + g)
    ya, yb, xa, xb = rows - lr, rows + hr, cols - lc, cols + hc
    kr = (ya >= margin) & (ya < h - margin) & (yb >= margin) & (yb < h - margin)
    kc = (xa >= margin) & (xa < w - margin) & (xb >= margin) & (xb < w - margin)
    ya, yb, xa, xb = ya[kr], yb[kr], xa[kc], xb[kc]
    f, q = a.astype(float), b.astype(float)

    def d(img, y, x, dy, dx):  # 4th-order central difference
        def at(k):
            return img[np.ix_(y + k * dy, x + k * dx)]

        return (at(-2) - 8 * at(-1) + 8 * at(1) - at(2)) / 12

    gr = 0.5 * (d(f, ya, xa, 1, 0) + d(q, yb, xb, 1, 0))
    gc = 0.5 * (d(f, ya, xa, 0, 1) + d(q, yb, xb, 0, 1))
    it = q[np.ix_(yb, xb)] - f[np.ix_(ya, xa)]
    return np.array(
        [(gr * gr).sum(), (gr * gc).sum(), (gc * gc).sum(), (gr * it).sum(), (gc * it).sum(),
         gr.size, (it * it).sum()]
    )  # fmt: skip


@pytest.mark.parametrize("g", [8, 12, 16])
def test_transposed_block_sums_equal_the_row_major_kernel(g):
    """Every block position of a small frame, from the corners (rows and columns cut by the
    margin: the scalar path and the vector path with fewer than 8 columns) to the inside (8
    or 16 whole rows: 1 or 2 vectors a column), at offsets up to 3 px either way: the same
    seven numbers as `_block_sums` on the row-major images, and NumPy's to float32
    round-off."""
    rng = np.random.default_rng(g)
    h, w = 53, 67
    a, b = _images(rng, h, w)
    at, bt = np.ascontiguousarray(a.T).ravel(), np.ascontiguousarray(b.T).ravel()
    af, bf = a.ravel(), b.ravel()
    got, want = np.empty(7), np.empty(7)
    acc = np.zeros(96, np.float32)
    paths = set()
    for r in range(0, h - g + 1, 3):
        for c in range(0, w - g + 1, 2):
            ir, ic = (int(v) for v in rng.integers(-3, 4, 2))
            margin = int(rng.integers(2, 6))
            _kernels._block_sums_t(at, bt, h, w, r, c, g, ir, ic, margin, got, acc)
            _kernels._block_sums(af, bf, h, w, r, c, g, ir, ic, margin, want)
            np.testing.assert_array_equal(got, want)
            ref = _numpy_sums(a, b, r, c, g, ir, ic, margin)
            np.testing.assert_allclose(got, ref, rtol=2e-5, atol=2e-5 * np.abs(ref).max())
            n_rows, n_cols = _kept(r, g, ir, margin, h), _kept(c, g, ic, margin, w)
            assert got[5] == n_rows * n_cols
            paths.add((n_rows in (8, 16), n_cols == 8))
    # (8-px blocks: 8 whole columns, the unrolled loop; 12 rows are never whole vectors)
    want_paths = {8: {(True, True), (True, False), (False, True)}, 12: {(False, False)}}
    assert paths >= want_paths.get(g, {(True, False), (False, False)})


def _kept(start, g, d, margin, size):
    """The rows (or columns) of a block at ``start`` that the margin leaves at the integer
    offset ``d`` (frame a moved back by d // 2, b forward by the rest)."""
    pa, pb = start - d // 2, start + d - d // 2
    return max(0, min(g, size - margin - pa, size - margin - pb) - max(0, margin - pa, margin - pb))


def test_the_vector_sums_see_every_term():
    """A change of any one pixel of either frame inside a block's reach changes its sums:
    no lane or column left out (the row-major kernel agrees on each)."""
    rng = np.random.default_rng(5)
    h = w = 40
    a, b = _images(rng, h, w)
    got, want = np.empty(7), np.empty(7)
    acc = np.zeros(96, np.float32)
    r = c = 16
    base = np.empty(7)
    at, bt = np.ascontiguousarray(a.T).ravel(), np.ascontiguousarray(b.T).ravel()
    _kernels._block_sums_t(at, bt, h, w, r, c, 8, 0, 0, 2, base, acc)
    for img in (0, 1):
        for y in range(r - 2, r + 10):
            for x in range(c - 2, c + 10):
                if not ((r <= y < r + 8) or (c <= x < c + 8)):
                    continue  # (a corner of the halo: no stencil reaches it)
                imgs = [a.copy(), b.copy()]
                imgs[img][y, x] += 0.25
                ta, tb = (np.ascontiguousarray(f.T).ravel() for f in imgs)
                _kernels._block_sums_t(ta, tb, h, w, r, c, 8, 0, 0, 2, got, acc)
                _kernels._block_sums(imgs[0].ravel(), imgs[1].ravel(), h, w, r, c, 8, 0, 0, 2, want)
                np.testing.assert_array_equal(got, want)
                assert not np.array_equal(got, base), (img, y, x)


def test_vector_loads_through_a_data_pointer_read_the_array():
    """`_simd.data_ptr` (what the block sums are given instead of arrays): eight lanes
    loaded, stored and indexed through the pointer are the array's values at those
    places, at any offset."""
    from numba import njit

    from granpiv.piv._simd import data_ptr, load8, store8

    @njit
    def copy_both_ways(src, dst_arr, dst_ptr, off):
        p = data_ptr(src)
        q = data_ptr(dst_ptr)
        for i in range(off, src.size - 7, 8):
            store8(dst_arr, np.uint64(i), load8(src, np.uint64(i)))
            store8(q, np.uint64(i), load8(p, np.uint64(i)))
        return p[off + 3], src[off + 3]

    src = np.random.default_rng(0).normal(size=67).astype(np.float32)
    for off in (0, 3):
        a, b = np.zeros_like(src), np.zeros_like(src)
        via_ptr, via_arr = copy_both_ways(src, a, b, off)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(b[off : off + 64], src[off : off + 64])
        assert via_ptr == via_arr == src[off + 3]


@pytest.mark.parametrize(
    ("env", "want"),
    [({"NUMBA_CPU_NAME": "generic"}, False), ({"NUMBA_CPU_FEATURES": "+sse2,+fma"}, True)],
)
def test_the_vector_kernels_fuse_as_the_target_numba_compiles_for(env, want):
    """`_simd.HAS_FMA` follows numba's target, not the host: under NUMBA_CPU_NAME=generic
    the scalar sums are not contracted, so the vector sums must not fuse either."""
    import os
    import subprocess
    import sys

    code = "from granpiv.piv import _simd; print(_simd.HAS_FMA)"
    out = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(want)

"""Correlation engines against a slow, obvious NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.piv.correlate import correlation_planes, fit_peaks

TOL = 1e-4


def reference_planes(a, b, r0, c0, win, radius, oa, ob):
    """Direct loops: zero outside the image, normalized by both windows' energies."""
    h, w = a.shape

    def patch(img, r, c):
        out = np.zeros((win, win))
        for i in range(win):
            for j in range(win):
                if 0 <= r + i < h and 0 <= c + j < w:
                    out[i, j] = img[r + i, c + j]
        return out

    m = 2 * radius + 1
    res = np.zeros((len(r0), m, m))
    for k in range(len(r0)):
        wa = patch(a, r0[k] - oa[k, 0], c0[k] - oa[k, 1])
        for si in range(m):
            for sj in range(m):
                wb = patch(b, r0[k] + ob[k, 0] + si - radius, c0[k] + ob[k, 1] + sj - radius)
                den = np.sum(wa**2) * np.sum(wb**2)
                res[k, si, sj] = np.sum(wa * wb) / np.sqrt(den) if den > 0 else 0.0
    return res


@pytest.mark.parametrize("engine", ["direct", "fft"])
def test_engines_match_reference_including_borders(engine, rng):
    a = rng.random((23, 31)).astype(np.float32)  # odd sizes
    b = rng.random((23, 31)).astype(np.float32)
    # windows inside, on every border and partly outside; with window offsets
    r0 = np.array([0, 5, 15, -3, 10, 18])
    c0 = np.array([0, 7, 24, 2, -4, 27])
    oa = np.array([[0, 0], [1, -1], [0, 2], [1, 1], [-2, 0], [0, 0]])
    ob = np.array([[0, 0], [2, 1], [-1, 0], [0, 3], [1, 1], [2, 2]])
    got = correlation_planes(a, b, r0, c0, 8, 3, oa, ob, engine=engine)
    want = reference_planes(a, b, r0, c0, 8, 3, oa, ob)
    np.testing.assert_allclose(got, want, atol=TOL)


def test_16px_windows_7x7_search_match_reference(rng):
    """The specialised kernel of the default coarse pass (16 px windows, radius 3), with
    windows on the borders, offsets, and empty windows (all-zero planes)."""
    a = rng.random((40, 45)).astype(np.float32)
    b = rng.random((40, 45)).astype(np.float32)
    a[20:, :20] = 0.0  # windows here are empty in frame a
    r0 = np.array([0, 5, 24, -3, 12, 30, 22])
    c0 = np.array([0, 7, 29, 2, -4, 33, 1])
    oa = np.array([[0, 0], [1, -1], [0, 2], [1, 1], [-2, 0], [0, 0], [0, 0]])
    ob = np.array([[0, 0], [2, 1], [-1, 0], [0, 3], [1, 1], [2, 2], [0, 0]])
    got = correlation_planes(a, b, r0, c0, 16, 3, oa, ob, engine="direct")
    want = reference_planes(a, b, r0, c0, 16, 3, oa, ob)
    np.testing.assert_allclose(got, want, atol=TOL)
    assert np.all(got[-1] == 0.0)  # the empty window


def test_no_wraparound_at_the_border():
    # a bright block at the right edge of frame a must not match anything at the left edge
    a = np.zeros((16, 16), np.float32)
    b = np.zeros((16, 16), np.float32)
    a[4:8, 12:16] = 1.0
    b[4:8, 0:4] = 1.0  # what a periodic correlation would see at a shift of +4 columns
    for engine in ("direct", "fft"):
        p = correlation_planes(a, b, np.array([0]), np.array([8]), 8, 4, engine=engine)
        assert np.all(p == 0.0), engine


def test_peak_of_a_known_shift_and_gaussian_subpixel():
    y, x = np.mgrid[-3:4, -3:4]
    s = (0.3, -0.2)
    plane = np.exp(-((y - s[0]) ** 2 + (x - s[1]) ** 2) / 2.0)[None].astype(np.float32)
    r = fit_peaks(plane)[0]
    # a Gaussian peak is recovered exactly by the 3-point Gaussian fit
    assert abs(r[0] - s[0]) < 1e-3 and abs(r[1] - s[1]) < 1e-3
    assert np.isinf(r[3])  # a single peak: no secondary


def test_peak_ratio_is_primary_over_secondary():
    plane = np.zeros((1, 9, 9), np.float32)
    plane[0, 2, 2] = 1.0
    plane[0, 6, 7] = 0.4
    r = fit_peaks(plane)[0]
    assert (r[0], r[1]) == (-2.0, -2.0)
    assert r[3] == pytest.approx(2.5)


def test_bad_input_is_refused():
    a = np.zeros((8, 8))
    with pytest.raises(InputError):
        correlation_planes(a, np.zeros((8, 9)), np.array([0]), np.array([0]), 4, 1, engine="direct")
    with pytest.raises(InputError):
        correlation_planes(a, a, np.array([0]), np.array([0]), 4, 1, engine="magic")
    with pytest.raises(InputError):
        fit_peaks(np.zeros((2, 4, 4)))

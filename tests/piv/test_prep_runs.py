"""The preparation's run kernels (granpiv.piv._prep_kernels): the threshold with its tiles, the
white runs, the minimum area dropped on them and the integral image made from them, each
against an independent reference (numpy, cv2's labelling and integral), bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from granpiv.image.morphology import remove_small
from granpiv.piv import _prep_kernels as K

T = 32  # the active-region tile (prepare.ACTIVE_TILE)


def _tiles_ref(white, t=T):
    """Which t px tiles hold a white pixel (numpy)."""
    h, w = white.shape
    out = np.zeros((-(-h // t), -(-w // t)), bool)
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = white[i * t : (i + 1) * t, j * t : (j + 1) * t].any()
    return out


def _blobs(rng, shape, n):
    """Random rectangles, diagonal chains and single pixels, many at the borders."""
    h, w = shape
    m = np.zeros(shape, bool)
    for _ in range(n):
        kind = rng.integers(0, 4)
        r, c = int(rng.integers(-3, h)), int(rng.integers(-3, w))
        if kind == 0:  # a rectangle (cut by the border where it reaches it)
            dr, dc = int(rng.integers(1, 9)), int(rng.integers(1, 9))
            m[max(r, 0) : r + dr, max(c, 0) : c + dc] = True
        elif kind == 1:  # a diagonal chain: 8-connected only
            for k in range(int(rng.integers(2, 30))):
                if 0 <= r + k < h and 0 <= c + k < w:
                    m[r + k, c + k] = True
        elif kind == 2:  # an anti-diagonal chain
            for k in range(int(rng.integers(2, 30))):
                if 0 <= r + k < h and 0 <= c - k < w:
                    m[r + k, c - k] = True
        else:
            m[min(max(r, 0), h - 1), min(max(c, 0), w - 1)] = True
    return m


def _frames(rng):
    """Random and edge-case binary frames: empty, all white, border blobs, noise, odd widths
    (the 8-pixel loads' tails), one row, one column."""
    out = [np.zeros((40, 70), bool), np.ones((37, 45), bool), np.ones((1, 1), bool),
           np.zeros((1, 9), bool), np.ones((9, 1), bool)]  # fmt: skip
    for shape in [(64, 64), (50, 77), (33, 129), (1, 203), (97, 1), (130, 100)]:
        out.append(_blobs(rng, shape, int(rng.integers(1, 60))))
        out.append(rng.random(shape) < rng.uniform(0.05, 0.6))
    border = np.zeros((70, 90), bool)
    border[0, :], border[:, 0], border[-1, 5:9], border[10:12, -1] = True, True, True, True
    out.append(border)
    return out


def _runs_image(starts, ends, first, shape):
    img = np.zeros(shape, bool)
    for r in range(shape[0]):
        for q in range(first[r], first[r + 1]):
            assert starts[q] <= ends[q]  # (a dropped component's runs are empty)
            img[r, starts[q] : ends[q]] = True
    return img


def _marked(rng, white):
    """The tiles holding white, plus some empty ones (scanning them must change nothing)."""
    return _tiles_ref(white) | (rng.random(_tiles_ref(white).shape) < 0.3)


@pytest.mark.parametrize("seed", range(3))
def test_runs_in_tiles_are_exactly_the_white_pixels(seed):
    rng = np.random.default_rng(seed)
    for white in _frames(rng):
        white = np.ascontiguousarray(white)
        for tiles, t in ((_marked(rng, white), T), (np.ones((1, 1), bool), max(white.shape))):
            starts, ends, first = K.runs_in_tiles(white, tiles, t)
            assert np.all(np.diff(first) >= 0) and first[0] == 0
            np.testing.assert_array_equal(_runs_image(starts, ends, first, white.shape), white)
            for r in range(white.shape[0]):  # in column order, separated by black
                s, e = starts[first[r] : first[r + 1]], ends[first[r] : first[r + 1]]
                assert np.all(e > s) and np.all(s[1:] > e[:-1])


@pytest.mark.parametrize("seed", range(4))
def test_drop_runs_equals_labelling_every_component(seed):
    """Against cv2.connectedComponentsWithStats (8-connected), in place and into a copy, with
    the runs of the dropped components emptied."""
    rng = np.random.default_rng(seed)
    for white in _frames(rng):
        white = np.ascontiguousarray(white)
        for min_area in (2, 3, 7, 20, 64):
            want = remove_small(white, min_area)
            runs = K.runs_in_tiles(white, _marked(rng, white), T)
            out = white.copy()
            removed = K.drop_runs(*runs, min_area, out)
            np.testing.assert_array_equal(out, want, err_msg=f"min_area {min_area}")
            assert removed == int(white.sum() - want.sum())
            n = runs[2][-1]  # (the arrays may hold more room than runs)
            assert int((runs[1][:n] - runs[0][:n]).sum()) == int(want.sum())
            np.testing.assert_array_equal(_runs_image(*runs, white.shape), want)
            inplace = white.copy()
            assert K.drop_small_runs(inplace, min_area, inplace, _marked(rng, white), T) == removed
            np.testing.assert_array_equal(inplace, want)


def test_the_minimum_area_boundary_keeps_a_component_of_exactly_min_area():
    """Components of min_area - 1, min_area and min_area + 1 pixels, straight, diagonal and
    U-shaped (joined only in a later row), at the borders and in the middle."""
    min_area = 20
    for size in (min_area - 1, min_area, min_area + 1):
        white = np.zeros((60, 90), bool)
        white[0, :size] = True  # along the top border
        for k in range(size):  # a diagonal
            white[10 + k, 30 + k] = True
        white[59, 90 - size :] = True  # along the bottom border, into the corner
        u = np.zeros((60, 90), bool)  # a U: two arms that meet only in its last row
        arm = (size - 3) // 2
        u[20 : 20 + arm, 5] = True
        u[20 : 20 + arm, 7] = True
        u[20 + arm, 5:8] = True
        u[20 + arm + 1 : 20 + arm + 1 + (size - 3 - 2 * arm), 6] = True  # the rest: a tail
        assert u.sum() == size
        white |= u
        out = white.copy()
        removed = K.drop_small(white, min_area, out)
        np.testing.assert_array_equal(out, remove_small(white, min_area))
        assert removed == (4 * size if size < min_area else 0)


@pytest.mark.parametrize("seed", range(3))
def test_integral_of_runs_is_cv2s_integral_image_whole_and_at_a_lattice(seed):
    """On the random and edge-case frames (empty, all white, borders, one row or column),
    after a minimum area: the whole image, and at lattices of every pitch 1-17 and origin (0,
    at the far border, random), to the frame's end or short of it."""
    rng = np.random.default_rng(seed)
    for white in _frames(rng):
        white = np.ascontiguousarray(white)
        runs = K.runs_in_tiles(white, _marked(rng, white), T)
        kept = white.copy()
        K.drop_runs(*runs, 5, kept)  # (emptied runs are skipped)
        h, w = white.shape
        want = cv2.integral(kept.view(np.uint8), sdepth=cv2.CV_32S)
        buf = np.full((h + 1, w + 1), 12345, np.int32)  # a recycled buffer: every value rewritten
        got = K.integral_of_runs(*runs, buf)
        assert got is buf
        np.testing.assert_array_equal(got, want)
        for g in [1, 4, 8, 16, int(rng.integers(1, 18))]:
            inside = (int(rng.integers(0, h + 1)), int(rng.integers(0, w + 1)))
            for r0, c0 in [(0, 0), (h, w), inside]:
                m, n = (h - r0) // g + 1, (w - c0) // g + 1
                out = np.full((m, n), -12345, np.int32)  # every value written
                assert K.lattice_of_runs(*runs, r0, c0, g, out) is out
                np.testing.assert_array_equal(out, want[r0::g, c0::g])
                if m > 1 and n > 1:  # a lattice ending before the frame's last row / column
                    part = K.lattice_of_runs(*runs, r0, c0, g, np.empty((m - 1, n - 1), np.int32))
                    np.testing.assert_array_equal(part, want[r0::g, c0::g][:-1, :-1])


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_threshold_tiles_is_the_comparison_and_its_tiles(dtype):
    """A frame, its bottom-up view (flipped), thresholds at 0 and at the dtype's top, sizes
    not multiples of the tile or of 8."""
    rng = np.random.default_rng(4)
    top = np.iinfo(dtype).max
    for shape in [(64, 64), (70, 45), (1, 1), (33, 97), (200, 130)]:
        frame = rng.integers(0, top, shape, endpoint=True).astype(dtype)
        frame[rng.random(shape) < 0.7] = 0
        for thr in (0, 1, top // 2, top - 1, top):
            want = frame > thr
            for src, flipped in ((frame, False), (np.ascontiguousarray(frame[::-1]), True)):
                grey = np.empty(shape, dtype)
                white = np.empty(shape, bool)
                tiles = K.threshold_tiles(src, flipped, dtype(thr), grey, white, T)
                np.testing.assert_array_equal(grey, frame)
                np.testing.assert_array_equal(white, want)
                np.testing.assert_array_equal(tiles, _tiles_ref(want))
            np.testing.assert_array_equal(K.tiles_of(want, T), _tiles_ref(want))
            np.testing.assert_array_equal(K.tiles_of(want, 5), _tiles_ref(want, 5))

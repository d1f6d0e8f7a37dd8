"""Image preparation (granpiv.piv.prepare): the fast clean-up equals granpiv.image's."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.image.morphology import remove_small
from granpiv.piv import _prep_kernels
from granpiv.piv.prepare import _clean


def _specks(rng, shape, density):
    """Random white pixels, grown into blobs of a few to a few hundred pixels."""
    import cv2

    m = (rng.random(shape) < density).astype(np.uint8)
    k = rng.integers(1, 4)
    m = cv2.dilate(m, np.ones((k, k), np.uint8))
    return (m > 0) & (rng.random(shape) < 0.9)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("min_area", [2, 5, 20, 80])
def test_drop_small_equals_connected_components(seed, min_area):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(20, 120)), int(rng.integers(20, 120)))
    white = _specks(rng, shape, float(rng.uniform(0.01, 0.3)))
    out = white.copy()
    removed = _prep_kernels.drop_small(white, min_area, out)
    want = remove_small(white, min_area)  # the reference: label every component
    np.testing.assert_array_equal(out, want)
    assert removed == int(white.sum() - want.sum())


def test_clean_falls_back_to_binarize_for_other_options():
    rng = np.random.default_rng(3)
    white = _specks(rng, (80, 90), 0.05)
    from granpiv.image import binarize

    for opts in ({"min_area": 20}, {"min_area": 20, "opening_radius": 1}, {"fill_holes": True}):
        keys = ("opening_radius", "fill_holes", "max_hole_area", "min_area")
        want = binarize(white, **{k: v for k, v in opts.items() if k in keys})
        np.testing.assert_array_equal(_clean(white, opts), want)
    assert _clean(white, {}) is white
    clean = np.zeros((30, 30), bool)
    clean[5:15, 5:15] = True
    assert _clean(clean, {"min_area": 20}) is clean  # nothing dropped: the same array
    with pytest.raises(Exception, match="min_area"):
        _clean(white, {"min_area": -3})


def test_outside_covers_exactly_the_old_rectangle_minus_the_new():
    from granpiv.piv.prepare import _outside

    rng = np.random.default_rng(0)
    for _ in range(500):
        old = [*np.sort(rng.integers(0, 20, 2)), *np.sort(rng.integers(0, 20, 2))]
        new = [*np.sort(rng.integers(0, 20, 2)), *np.sort(rng.integers(0, 20, 2))]
        want = np.zeros((20, 20), int)
        want[old[0] : old[1], old[2] : old[3]] = 1
        want[new[0] : new[1], new[2] : new[3]] = 0
        got = np.zeros((20, 20), int)
        for r0, r1, c0, c1 in _outside(old, new):
            got[r0:r1, c0:c1] += 1  # each pixel once: the pieces do not overlap
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("value", [0.0, 0.4, 1.0])
def test_a_uniform_float_frame_is_a_step_not_an_error(value):
    """No grey level between the floor and the level: the soft image is the binary step, and a
    pair of such frames gives no velocity (no mass) rather than a TypeError."""
    from granpiv.piv import piv_pair
    from granpiv.piv.prepare import soft_image

    a = np.full((64, 64), value)
    s = soft_image(a, level=value)
    assert s.dtype == np.float32 and not s.any()  # nothing above the level
    s = soft_image(a, level=value - 0.1, floor=value - 0.1)  # level == floor, all above it
    assert np.all(s == 1.0)
    field = piv_pair(a, a)
    assert not np.isfinite(field.u).any()


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("seed", range(4))
def test_binary_frame_equals_binarize_at_the_videos_level(dtype, seed):
    """The contact scan's fast binarization (threshold, small components dropped in place,
    then the ROI, on a bottom-up view) gives binarize's pixels; options it does not do are
    left to binarize (None)."""
    from granpiv.image import Rectangle, binarize
    from granpiv.piv.prepare import binary_frame

    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(40, 160)), int(rng.integers(40, 160)))
    top = 255 if dtype == np.uint8 else 4095
    grey = np.where(_specks(rng, shape, 0.08), rng.integers(top // 2, top + 1, shape), 3)
    frame = grey.astype(dtype)[::-1]  # as a .cine frame: a view with a negative row stride
    level = float(rng.uniform(0.3, 0.6) * top)
    roi = Rectangle(5, 7, shape[1] - 20, shape[0] - 15)  # cuts components: drop, then ROI
    for opts in ({}, {"min_area": 1}, {"min_area": 20}, {"min_area": 60, "roi": roi}):
        want = binarize(frame, method="fixed", threshold=level, **opts)
        got = binary_frame(frame, level, opts)
        np.testing.assert_array_equal(got, want, err_msg=str(opts))
    for other in ({"opening_radius": 1, "min_area": 20}, {"fill_holes": True},
                  {"background": np.zeros(shape)}):  # fmt: skip
        assert binary_frame(frame, level, other) is None
    assert binary_frame(frame.astype(np.float32), level, {}) is None


def test_outside_all_covers_exactly_the_old_rectangles_minus_every_new_one():
    from granpiv.piv.prepare import _outside_all

    rng = np.random.default_rng(1)
    for _ in range(300):
        old = [[*np.sort(rng.integers(0, 20, 2)), *np.sort(rng.integers(0, 20, 2))]
               for _ in range(int(rng.integers(1, 4)))]  # fmt: skip
        new = [[*np.sort(rng.integers(0, 20, 2)), *np.sort(rng.integers(0, 20, 2))]
               for _ in range(int(rng.integers(0, 5)))]  # fmt: skip
        want = np.zeros((20, 20), bool)
        for r0, r1, c0, c1 in old:
            want[r0:r1, c0:c1] = True
        for r0, r1, c0, c1 in new:
            want[r0:r1, c0:c1] = False
        got = np.zeros((20, 20), bool)
        for r0, r1, c0, c1 in _outside_all(old, new):
            assert not got[r0:r1, c0:c1].any() or len(old) > 1  # one old rectangle: no overlap
            got[r0:r1, c0:c1] = True
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_coarse_of_grey_equals_the_reduced_soft_image(dtype):
    """The coarse image made straight from the grey frame equals, bit for bit, OpenCV's 4x
    area reduction of the soft image made over the same rectangles (zero elsewhere)."""
    from granpiv.piv._prep_kernels import coarse_of_grey
    from granpiv.piv.prepare import _reduce, _soft_in, _soft_lut, _soft_map

    rng = np.random.default_rng(4)
    top = np.iinfo(dtype).max
    for _ in range(60):
        h, w = (int(x) for x in rng.integers(4, 203, 2))
        frame = rng.integers(0, top, (h, w), endpoint=True).astype(dtype)
        frame[rng.random((h, w)) < 0.3] = 0
        spans = np.array(
            [[*np.sort(rng.integers(0, h + 1, 2)), *np.sort(rng.integers(0, w + 1, 2))]
             for _ in range(int(rng.integers(1, 5)))], np.int64)  # fmt: skip
        level, floor = float(rng.uniform(0.2, 0.8) * top), float(rng.integers(0, top // 10))
        lut = _soft_lut(np.dtype(dtype), level, floor)
        mapping = _soft_map(np.dtype(dtype), level, floor)
        assert mapping is not None  # (the map the blur reads a grey frame with)
        want = _reduce(_soft_in(frame, lut, spans), 4)
        got = coarse_of_grey(frame, spans, *mapping)
        assert got.dtype == np.float32 and got.shape == want.shape == (h // 4, w // 4)
        np.testing.assert_array_equal(got, want)

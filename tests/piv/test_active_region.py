"""prepare_frame's active-region path (video frames: a level and a floor known) against
full frames: the soft and smoothed images only near white pixels give the same fields."""

from __future__ import annotations

import numpy as np

from granpiv.piv.passes import PIVSettings, piv_prepared
from granpiv.piv.prepare import frame_level, prepare_frame, soft_floor
from tests.helpers.scenes import render

SHAPE = (256, 384)


def _frames(n=6):
    """Two small hexagonal clusters approaching each other on a dark plate (sparse frame)."""
    d = 21.0
    pts = np.array([(x * d + (y % 2) * d / 2, y * d * 0.87) for y in range(4) for x in range(3)])
    left = pts + (40.0, 60.0)
    right = pts + (280.0, 130.0)
    frames = []
    for k in range(n):
        c = np.concatenate([left + (3.4 * k, 0.6 * k), right + (-2.7 * k, -0.4 * k)])
        frames.append(np.round(20 + 200 * render(c, 10.0, SHAPE)).astype(np.uint8))
    return frames


def test_active_region_fields_equal_full_frame_fields():
    frames = _frames()
    st = PIVSettings(window=16, step=8)
    level, floor = frame_level(frames[0]), soft_floor(frames[0])
    prev_fast = prepare_frame(frames[0], st, None, level, floor=floor)
    prev_full = prepare_frame(frames[0], st, None, level)
    spare = None
    for k in range(1, len(frames)):
        fast = prepare_frame(frames[k], st, None, level, reuse=spare, floor=floor, near=prev_fast)
        full = prepare_frame(frames[k], st, None, level)
        assert full.spans is None and fast.spans is not None
        covered = np.zeros(SHAPE, bool)
        for r0, r1, c0, c1 in fast.spans:
            covered[r0:r1, c0:c1] = True
        assert covered.mean() < 0.9  # the frame is sparse: the path skips part of it
        assert not fast.smooth[~covered].any()  # recycled buffers were cleared
        np.testing.assert_array_equal(fast.binary, full.binary)
        f_fast = piv_prepared(prev_fast, fast, st)
        f_full = piv_prepared(prev_full, full, st)
        np.testing.assert_array_equal(f_fast.mass, f_full.mass)
        np.testing.assert_array_equal(f_fast.valid, f_full.valid)
        np.testing.assert_allclose(f_fast.u, f_full.u, atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(f_fast.v, f_full.v, atol=1e-6, equal_nan=True)
        spare, prev_fast, prev_full = prev_fast, fast, full


def test_a_particle_dimmed_below_the_level_in_frame_b_is_still_read():
    """Frame b's region includes frame a's particles (``near``): a cluster that dims below
    the binarization level in frame b is fitted as on full frames."""
    frames = _frames(2)
    a, b = frames[0], frames[1].astype(float)
    b[:, SHAPE[1] // 2 :] = 20 + 0.45 * (b[:, SHAPE[1] // 2 :] - 20)  # right cluster dims
    b = np.round(b).astype(np.uint8)
    st = PIVSettings(window=16, step=8)
    level, floor = frame_level(a), soft_floor(a)
    fa = prepare_frame(a, st, None, level, floor=floor)
    fb = prepare_frame(b, st, None, level, floor=floor, near=fa)
    ga, gb = prepare_frame(a, st, None, level), prepare_frame(b, st, None, level)
    f_fast, f_full = piv_prepared(fa, fb, st), piv_prepared(ga, gb, st)
    np.testing.assert_array_equal(f_fast.valid, f_full.valid)
    np.testing.assert_allclose(f_fast.u, f_full.u, atol=1e-6, equal_nan=True)
    without = piv_prepared(fa, prepare_frame(b, st, None, level, floor=floor), st)
    assert not np.allclose(without.u, f_full.u, atol=1e-3, equal_nan=True)  # what near fixes

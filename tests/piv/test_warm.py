"""Warm start: the previous pair's field as the predictor (the video path) against the cold path."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io import ArrayFrames
from granpiv.piv.passes import PIVSettings, piv_prepared
from granpiv.piv.prepare import frame_level, prepare_frame
from granpiv.piv.video import piv_video
from tests.helpers.scenes import RADIUS, random_disks, render

SHAPE = (192, 224)
N_FRAMES = 7
#: the warm and cold fields agree to this (px) on the windows both validate ...
SAME_PX = 0.05
#: ... on at least this share of them (the rest differ by a replaced vector)
SAME_SHARE = 0.99
TRUTH_RMS = 0.10  # px, both paths against the displacement at the window centre (rotating)


def _motion(k):
    """Centre offset (px, x right / y up) and rotation (rad) of frame k: accelerating
    translation (2.0 -> 3.8 px/frame in x) and a slow, speeding-up rotation."""
    shift = np.array([2.0 * k + 0.15 * k * k, -1.1 * k + 0.05 * k * k])
    return shift, 0.004 * k + 0.0005 * k * k


def _positions(pts, k):
    c = np.array([SHAPE[1] / 2, SHAPE[0] / 2])
    shift, ang = _motion(k)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    return (pts - c) @ rot.T + c + shift


@pytest.fixture(scope="module")
def video():
    rng = np.random.default_rng(17)
    h, w = SHAPE
    pts = random_disks(rng, 150, (h + 160, w + 160)) - 80.0
    frames = np.stack(
        [
            np.round(200 * render(_positions(pts, k), RADIUS, SHAPE) + 25).astype(np.uint8)
            for k in range(N_FRAMES)
        ]
    )
    return pts, frames


def _truth(pts, k, field):
    """Displacement of the pair (k, k+1) at the window centres (the motion is rigid)."""
    c = np.array([SHAPE[1] / 2, SHAPE[0] / 2])
    xx, yy = np.meshgrid(field.x, field.y)
    p = np.stack([xx.ravel(), yy.ravel()], axis=1)
    # a point at p in frame k: undo frame k's motion, apply frame k+1's
    s0, a0 = _motion(k)
    s1, a1 = _motion(k + 1)
    back = np.array([[np.cos(-a0), -np.sin(-a0)], [np.sin(-a0), np.cos(-a0)]])
    fwd = np.array([[np.cos(a1), -np.sin(a1)], [np.sin(a1), np.cos(a1)]])
    q0 = (p - c - s0) @ back.T
    p1 = q0 @ fwd.T + c + s1
    d = (p1 - p).reshape(len(field.y), len(field.x), 2)
    return d[..., 0], d[..., 1]


def test_warm_start_gives_the_cold_field(video):
    pts, frames = video
    st = PIVSettings()
    level = frame_level(frames[0])
    prep = [prepare_frame(f, st, None, level) for f in frames]
    prev = None
    n_warm = 0
    for k in range(N_FRAMES - 1):
        cold = piv_prepared(prep[k], prep[k + 1], st)
        stats: dict = {}
        pred = None if prev is None else (prev.u, prev.v)
        warm = piv_prepared(prep[k], prep[k + 1], st, pred, stats=stats)
        n_warm += stats["warm"]
        both = cold.valid & warm.valid
        assert both.sum() >= 0.95 * (cold.mass > 0).sum()
        d = np.hypot(warm.u - cold.u, warm.v - cold.v)[both]
        assert np.mean(d <= SAME_PX) >= SAME_SHARE
        tu, tv = _truth(pts, k, cold)
        inner = np.zeros(cold.u.shape, bool)
        inner[1:-1, 1:-1] = True
        for f in (cold, warm):
            m = f.valid & inner
            e = np.hypot(f.u - tu, f.v - tv)[m]
            assert np.sqrt(np.mean(e**2)) <= TRUTH_RMS
        np.testing.assert_array_equal(warm.mass, cold.mass)
        prev = warm
    # the accelerating motion is still close enough to the previous pair's field
    assert n_warm == N_FRAMES - 2


def test_a_wrong_predictor_falls_back_to_the_cold_path(video):
    _, frames = video
    st = PIVSettings()
    level = frame_level(frames[0])
    pa, pb = (prepare_frame(f, st, None, level) for f in frames[2:4])
    cold = piv_prepared(pa, pb, st)
    stats: dict = {}
    # 20 px off: beyond what the fit's iterations (at most 2 px each) can pull back, and the
    # same error everywhere, so the median test alone would pass the wrong field
    warm = piv_prepared(pa, pb, st, (cold.u + 20.0, cold.v), stats=stats)
    assert not stats["warm"]
    assert stats["rejected_predictor"] > 0.5
    np.testing.assert_allclose(warm.u, cold.u, equal_nan=True)
    np.testing.assert_array_equal(warm.valid, cold.valid)
    with pytest.raises(InputError, match="predictor"):
        piv_prepared(pa, pb, st, (cold.u[:-1], cold.v[:-1]))


def test_piv_video_warm_and_cold_agree(video):
    _, frames = video
    src = ArrayFrames(frames, fps=100.0)
    cfg = {"pipeline": {"jobs": 1, "chunk_pairs": 8}}
    warm = piv_video(src, cfg)
    cold = piv_video(src, {"pipeline": {"jobs": 1, "chunk_pairs": 8}, "run": {"warm_start": False}})
    both = warm.valid & cold.valid
    assert both.mean() >= 0.95 * cold.valid.mean()
    d = np.hypot(warm.u - cold.u, warm.v - cold.v)[both] / 100.0  # px/s -> px per frame
    assert np.mean(d <= SAME_PX) >= SAME_SHARE
    # warm pairs carry no correlation peak ratio; the chunk's first pair does
    assert not np.isnan(warm.peak_ratio[0]).any()
    assert np.isnan(warm.peak_ratio[1:]).all()
    assert not np.isnan(cold.peak_ratio).any()

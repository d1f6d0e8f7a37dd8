"""The video stream's definitions (granpiv/piv/video.py), by hand.

* One binarization level for the whole range: the median of the sampled frames' levels, so
  one odd frame (a flash) does not set it.
* Warm start on an uneven clock: the previous pair's field is scaled by the ratio of the two
  pairs' time steps (``dt_i / dt_{i-1}``), so every pair after a chunk's first is accepted
  from its predictor (its ``peak_ratio`` is NaN: no correlation computed).
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.config import merge
from granpiv.image.background import sample_indices
from granpiv.io import ArrayFrames
from granpiv.piv.prepare import frame_level
from granpiv.piv.video import PIV_SCHEMA, piv_video, video_binarization
from tests.helpers.scenes import random_disks, render

SHAPE = (128, 160)
#: px/s, x right / y up
VEL = np.array([300.0, -120.0])
#: frame intervals alternating 1 : 4 (s): displacements of 3 and 12 px; a predictor not scaled
#: by their ratio is 3 dt VEL (9 px, most of a disk's diameter) off, an inverted ratio up to
#: 15 dt VEL: beyond the fine fit's reach (it re-centres on a disk's edge within its radius)
DTS = (0.010, 0.040)
#: the coarse search covers the long intervals' 12 px
MAX_DISPLACEMENT = 16.0
#: pairs per chunk (the first pair of each chunk is cold)
CHUNK = 4


def _video(n=9, flash=False):
    rng = np.random.default_rng(5)
    h, w = SHAPE
    pts = random_disks(rng, 90, (h + 120, w + 120)) - 60.0
    dts = np.resize(DTS, n - 1)
    times = np.r_[0.0, np.cumsum(dts)]
    frames = np.stack(
        [np.round(200 * render(pts + VEL * t, 10.0, SHAPE) + 20).astype(np.uint8) for t in times]
    )
    if flash:  # the first frame brighter: plate at 90, particles at 250
        frames[0] = np.round(90 + 160 * render(pts, 10.0, SHAPE)).astype(np.uint8)
    return ArrayFrames(frames, times=times)


def test_the_level_is_the_median_of_the_sampled_frames_levels():
    src = _video(flash=True)
    cfg = merge(PIV_SCHEMA, {})
    idx = sample_indices(len(src), cfg["binarize"]["level_frames"])
    assert 0 in idx and len(idx) >= 3  # the flash is sampled, and outvoted
    levels = [frame_level(src.read(int(i))) for i in idx]
    b = video_binarization(src, cfg, 0, len(src))
    assert b.level == pytest.approx(float(np.median(levels)), abs=1e-9)
    assert abs(levels[0] - b.level) > 10  # the fixture tells the median from the first frame


def test_warm_start_scales_the_predictor_by_the_ratio_of_the_time_steps():
    src = _video()
    cfg = {
        "pipeline": {"jobs": 1, "chunk_pairs": CHUNK},
        "piv": {"max_displacement": MAX_DISPLACEMENT},
    }
    run = piv_video(src, cfg)
    first_of_chunk = np.arange(run.u.shape[0]) % CHUNK == 0
    has_mass = run.mass > 0
    for k in range(run.u.shape[0]):
        warm = np.isnan(run.peak_ratio[k][has_mass[k]]).all()  # (a cold ratio may be inf)
        assert warm != first_of_chunk[k], k
    med_u = np.nanmedian(run.u, axis=(1, 2))
    np.testing.assert_allclose(med_u, VEL[0], rtol=0.03)


def test_a_frame_b_dimmed_below_the_level_is_fitted_as_on_full_frames():
    """A video's frame b is prepared around frame a's particles too: the second frame dims
    below the binarization level (a flicker), and the pair's field is still that of the full
    frames at the video's level and floor."""
    from granpiv.piv.passes import PIVSettings, piv_prepared
    from granpiv.piv.prepare import prepare_frame

    src = _video(n=3)
    frames = np.stack([src.read(i) for i in range(3)])
    dim = 20 + 0.45 * (frames[1].astype(float) - 20)  # particles at 20 + 0.45 * 200 = 110
    frames[1] = np.round(dim).astype(np.uint8)
    src = ArrayFrames(frames, times=src.times)
    cfg = merge(PIV_SCHEMA, {"pipeline": {"jobs": 1}})
    b = video_binarization(src, cfg, 0, len(src))
    assert 110 < b.level < 220 and not (frames[1] > b.level).any()
    run = piv_video(src, cfg)
    st = PIVSettings()
    pa, pb = (
        prepare_frame(f.astype(np.float32), st, None, b.level, floor=b.floor) for f in frames[:2]
    )
    ref = piv_prepared(pa, pb, st)
    assert np.isfinite(ref.u).mean() > 0.5  # the dim frame still holds the particles' edges
    dt = run.dt[0]
    np.testing.assert_allclose(run.u[0] * dt, ref.u, atol=1e-3, equal_nan=True)
    np.testing.assert_allclose(run.v[0] * dt, ref.v, atol=1e-3, equal_nan=True)

"""The image preparation's definitions (granpiv/piv/prepare.py), by hand.

* The soft image maps the plate's grey value (``floor``) to 0, the binarization level to 1/2
  and ``2 level - floor`` to 1, clipped to [0, 1], on every path (lookup table for 8/16-bit
  frames, arithmetic for float frames).
* The floor is the plate's 1st percentile (every 4th pixel each way).
* A pixel is a particle when it is brighter than the level (``> level``, as
  :func:`granpiv.image.binarize`): a pixel exactly at the level is plate, on the full-frame
  path and on the active-region path of a video.
* The binarization's minimum area drops specks on the way.
* On a noisy plate the active-region path (soft images only near white pixels) gives the
  full frame's fields: its region covers everything a window's fit reads.
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.image import binarize
from granpiv.piv.passes import PIVSettings, piv_prepared
from granpiv.piv.prepare import _soft_lut, prepare_frame, soft_floor, soft_image
from tests.helpers.scenes import render

#: a level and a floor whose span 2 (level - floor) = 128 is a power of two: the soft values
#: of whole grey levels are exact in float32, so "exactly at the level" means soft == 1/2
LEVEL, FLOOR = 84.0, 20.0
#: the grey levels and their soft values by the definition
GREYS = np.array([0, 19, 20, 52, 84, 85, 116, 148, 200, 255])
SOFT = np.clip((GREYS - FLOOR) / (2 * (LEVEL - FLOOR)), 0.0, 1.0)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_soft_image_maps_floor_level_and_twice_level_to_0_half_1(dtype):
    frame = np.tile(GREYS.astype(dtype), (3, 1))
    soft = soft_image(frame, LEVEL, floor=FLOOR)
    np.testing.assert_array_equal(soft, np.tile(SOFT.astype(np.float32), (3, 1)))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_the_lookup_table_of_the_video_path_is_the_same_map(dtype):
    lut = _soft_lut(np.dtype(dtype), LEVEL, FLOOR)
    np.testing.assert_array_equal(lut[GREYS], SOFT.astype(np.float32))


def test_soft_floor_is_the_plates_first_percentile(rng):
    """A noisy plate (grey 10..60) under 30 % particles (220)."""
    frame = rng.integers(10, 61, size=(200, 240)).astype(np.uint8)
    frame[rng.random(frame.shape) < 0.3] = 220
    want = np.percentile(frame[::4, ::4], 1.0)
    # the 8-bit path counts a histogram: whole grey levels, within one of the percentile
    assert abs(soft_floor(frame) - want) <= 1.0
    assert soft_floor(frame.astype(np.float32)) == pytest.approx(want)


def _at_level_frame():
    """A 16-bit plate at FLOOR with a block exactly at LEVEL and a block one grey above."""
    frame = np.full((64, 96), FLOOR, np.uint16)
    frame[8:24, 8:40] = LEVEL
    frame[40:56, 48:80] = LEVEL + 1
    return frame


def test_a_pixel_exactly_at_the_level_is_plate_on_every_path():
    frame = _at_level_frame()
    want = frame > LEVEL  # binarize's convention: particles are brighter than the level
    np.testing.assert_array_equal(binarize(frame, method="fixed", threshold=LEVEL), want)
    full = prepare_frame(frame, PIVSettings(blur=0.0), None, LEVEL, floor=FLOOR)
    assert full.spans is None  # the full-frame path
    np.testing.assert_array_equal(full.binary, want)
    active = prepare_frame(frame, PIVSettings(), None, LEVEL, floor=FLOOR)
    assert active.spans is not None  # the active-region path of a video
    np.testing.assert_array_equal(active.binary, want)


def test_the_minimum_area_drops_specks_on_the_way():
    frame = _at_level_frame()
    frame[30:33, 60:63] = 200  # a 9-px speck
    opts = {"method": "fixed", "threshold": LEVEL, "min_area": 30}
    want = binarize(frame, **opts)
    assert not want[31, 61] and want[48, 60]
    for st in (PIVSettings(blur=0.0), PIVSettings()):  # full-frame and active-region paths
        p = prepare_frame(frame, st, opts, LEVEL, floor=FLOOR)
        np.testing.assert_array_equal(p.binary, want)


#: grey levels of the noisy plate: the soft image is not zero on it, so a fit that read
#: beyond the active region would see zeros where the full frame has noise
PLATE = (15, 40)
#: the disks' displacement per frame (px): most of max_displacement (10)
SHIFT = (8.0, -6.0)


def _noisy_pair(rng):
    """Isolated disks (each its own active region) on a noisy plate, moving SHIFT."""
    c = np.array([(40.0, 40.0), (150.0, 110.0), (260.0, 180.0), (60.0, 190.0)])
    shape = (224, 320)
    frames = []
    for k in range(2):
        img = render(c + np.multiply(SHIFT, k), 10.0, shape)
        plate = rng.integers(*PLATE, size=shape)
        frames.append(np.round(np.maximum(plate, 20 + 200 * img)).astype(np.uint8))
    return frames


def test_active_region_covers_what_the_fit_reads_on_a_noisy_plate(rng):
    a, b = _noisy_pair(rng)
    st = PIVSettings(window=32, step=16)
    level = 120.5
    floor = soft_floor(a)
    fa = prepare_frame(a, st, None, level, floor=floor)
    fb = prepare_frame(b, st, None, level, floor=floor, near=fa)
    assert fa.spans is not None
    # float frames take the full-frame path (same level, floor and soft map)
    full_a = prepare_frame(a.astype(np.float32), st, None, level, floor=floor)
    full_b = prepare_frame(b.astype(np.float32), st, None, level, floor=floor)
    assert full_a.spans is None
    f_fast, f_full = piv_prepared(fa, fb, st), piv_prepared(full_a, full_b, st)
    np.testing.assert_array_equal(f_fast.mass, f_full.mass)
    np.testing.assert_allclose(f_fast.u, f_full.u, atol=1e-5, equal_nan=True)
    np.testing.assert_allclose(f_fast.v, f_full.v, atol=1e-5, equal_nan=True)

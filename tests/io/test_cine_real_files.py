"""The four real Phantom files in ../shared/cine, read exactly as pims (an independent reader)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from granpiv.io import open_frames
from granpiv.io.cine import bayer_to_gray, p10_linearization_table

pytestmark = pytest.mark.realdata

MONO = ["pims_cine_781", "dice_packed_raw_12bpp", "dice_phantom_v9_raw_16bpp"]
TIME64_TOL = 1e-9  # s


def _pims(path):
    pims = pytest.importorskip("pims")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pims.Cine(str(path))


@pytest.mark.parametrize("name", MONO)
def test_mono_files_equal_pims_frame_for_frame(shared_cine, name):
    path = shared_cine / f"{name}.cine"
    ref = _pims(path)
    with open_frames(path) as src:
        assert len(src) == len(ref)
        assert src.shape == tuple(ref.frame_shape)[::-1]  # pims gives (w, h)
        block = src.read_range(0, len(src))
        for i in range(len(src)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                expected = np.asarray(ref[i])
            np.testing.assert_array_equal(src.read(i), expected)
            np.testing.assert_array_equal(block[i], expected)
        assert src.first_image_number == ref.header_dict["first_image_no"]


@pytest.mark.parametrize("name", MONO + ["dice_invalid_color"])
def test_timestamps_and_exposures_match_pims_tagged_blocks(shared_cine, name):
    path = shared_cine / f"{name}.cine"
    ref = _pims(path)
    stamps = np.array([d.timestamp() + frac for d, frac in ref.frame_time_stamps])
    with open_frames(path) as src:
        assert src.meta["time_source"] == "timestamps"
        np.testing.assert_allclose(np.diff(src.times), np.diff(stamps), atol=1e-6)
        np.testing.assert_allclose(src.exposures, ref.all_exposures, rtol=1e-12)


EXPECTED = {
    # name: (camera, bit_depth, packing, fps, colour)
    "pims_cine_781": ("Phantom v2012", 12, None, 9000.0, "mono"),
    "dice_packed_raw_12bpp": ("Phantom v1610", 10, "P10", 100.0, "mono"),
    "dice_phantom_v9_raw_16bpp": ("Phantom v9.1", 8, None, 300.0, "mono"),
    "dice_invalid_color": ("Phantom v10", 8, None, 100.0, "raw bayer"),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_headers_not_file_names_decide_depth_packing_rate(shared_cine, name):
    camera, bits, packing, fps, colour = EXPECTED[name]
    with open_frames(shared_cine / f"{name}.cine") as src:
        assert src.meta["camera"] == camera
        assert src.bit_depth == bits and src.packing == packing
        assert src.fps == pytest.approx(fps)
        assert src.meta["colour"] == colour
        # the nominal rate agrees with the camera's own image clock to better than 0.1 %
        assert np.median(np.diff(src.times)) == pytest.approx(1 / fps, rel=1e-3)
        assert src.meta["trigger_time"].endswith("Z")
        assert src.meta["serial"] > 0 and src.meta["exposure_s"] > 0


def test_decimated_file_uses_saved_rate_not_the_saturated_16_bit_field(shared_cine):
    with open_frames(shared_cine / "pims_cine_781.cine") as src:
        assert src.header.setup["FrameRate16"] == 65535
        assert src.meta["recorded_fps"] == 90000.0 and src.meta["decimation"] == 10.0
        assert src.first_image_number < 0
        assert src.times[0] == pytest.approx(src.first_image_number / src.fps)


def test_packed_10_bit_real_file_linearizes_through_the_table(shared_cine):
    path = shared_cine / "dice_packed_raw_12bpp.cine"
    lut = p10_linearization_table()
    with open_frames(path) as raw, open_frames(path, linearize=True) as lin:
        for i in range(len(raw)):
            np.testing.assert_array_equal(lin.read(i), lut[raw.read(i)])
        assert lin.bit_depth == 12 and raw.bit_depth == 10


def test_raw_bayer_mosaic_equals_the_stored_bytes_bottom_up(shared_cine):
    """pims refuses raw colour; check against the bytes at pims' own image pointers instead."""
    path = shared_cine / "dice_invalid_color.cine"
    ref = _pims(path)
    data = np.fromfile(path, dtype=np.uint8)
    with open_frames(path) as mosaic, open_frames(path, bayer="gray") as gray:
        h, w = mosaic.shape
        for i, p in enumerate(ref.image_locations):
            ann = int(data[p : p + 4].view("<u4")[0])
            stored = data[p + ann : p + ann + h * w].reshape(h, w)[::-1]
            np.testing.assert_array_equal(mosaic.read(i), stored)
            np.testing.assert_array_equal(gray.read(i), bayer_to_gray(stored))

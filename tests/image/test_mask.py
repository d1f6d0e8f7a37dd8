"""granpiv.io.mask.read_mask: a mask image file -> boolean ROI, errors in one line."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from granpiv.errors import FormatError, InputError
from granpiv.image import binarize, white_mass
from granpiv.io.mask import read_mask


def test_mask_round_trip_and_use_as_roi(tmp_path):
    m = np.zeros((40, 60), np.uint8)
    m[10:30, 5:25] = 255
    path = tmp_path / "roi.png"
    cv2.imwrite(str(path), m)
    got = read_mask(path, (40, 60))
    assert np.array_equal(got, m > 0)
    colour = tmp_path / "roi_rgb.png"
    cv2.imwrite(str(colour), np.dstack([m * 0, m, m * 0]))
    assert np.array_equal(read_mask(colour), m > 0)
    frame = np.full((40, 60), 200, np.uint8)
    assert white_mass(binarize(frame, "fixed", threshold=100, roi=got)) == 400


def test_mask_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_mask(tmp_path / "nope.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(FormatError):
        read_mask(bad)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.full((4, 4), 255, np.uint8))
    with pytest.raises(InputError, match="the frames"):
        read_mask(small, (40, 60))
    empty = tmp_path / "empty.png"
    cv2.imwrite(str(empty), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="empty"):
        read_mask(empty)

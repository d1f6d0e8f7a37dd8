"""Region-of-interest mask images: any grey or colour image file, non-zero = inside."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granpiv.errors import FormatError, InputError


def read_mask(path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Read a mask image (PNG, TIFF, BMP, JPEG) as a boolean array, True where non-zero.

    Parameters
    ----------
    path : str or Path
    shape : (h, w), optional
        Expected frame size; a mask of another size is refused.

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError(f"mask image not found: {p}")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FormatError(f"{p}: not an image OpenCV can read")
    if img.ndim == 3:
        img = img[..., :3].max(axis=2)
    mask = img != 0
    if shape is not None and mask.shape != tuple(shape):
        h, w = shape
        raise InputError(f"mask {p} is {mask.shape[1]} x {mask.shape[0]} px, the frames {w} x {h}")
    if not mask.any():
        raise InputError(f"mask {p} is empty (no non-zero pixel)")
    return mask

"""Clean-up of binary frames: opening, hole filling, minimum particle area."""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError


def _as_u8(mask) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise InputError(f"binary frame must be 2-D, got shape {m.shape}")
    return np.ascontiguousarray(m != 0, dtype=np.uint8)


def opening(mask, radius: int) -> np.ndarray:
    """Morphological opening with a disk of ``radius`` px (removes specks and thin bridges).

    Parameters
    ----------
    mask : array_like of shape (h, w), bool
    radius : int, px (0 returns the mask unchanged)

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    import cv2

    if isinstance(radius, bool) or not isinstance(radius, int | np.integer) or radius < 0:
        raise InputError(f"opening radius must be a whole number >= 0, got {radius!r}")
    m = _as_u8(mask)
    if radius == 0:
        return m.astype(bool)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.morphologyEx(
        m, cv2.MORPH_OPEN, k, borderType=cv2.BORDER_CONSTANT, borderValue=0
    ).astype(bool)


def fill_holes(mask, max_area: int | None = None) -> np.ndarray:
    """Fill the holes of a binary frame: dark regions not connected (4-connectivity) to the
    image border become white, if their area is at most ``max_area`` px (None: any size).

    A partially transparent particle seen as a bright ring is then counted with its full area;
    but in a dense packing the interstices between touching particles are holes too, which is
    why :func:`granpiv.image.binarize` does not fill by default and why ``max_area`` exists.

    Parameters
    ----------
    mask : array_like of shape (h, w), bool
    max_area : int, px, optional

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    import cv2

    m = _as_u8(mask)
    h, w = m.shape
    pad = np.zeros((h + 2, w + 2), np.uint8)
    pad[1:-1, 1:-1] = m
    ff = np.zeros((h + 4, w + 4), np.uint8)
    # flood the outside (the padded border is dark and connected to every border pixel)
    cv2.floodFill(pad, ff, (0, 0), 2, flags=4)
    filled = pad[1:-1, 1:-1] != 2
    if max_area is None:
        return filled
    if isinstance(max_area, bool) or not isinstance(max_area, int | np.integer) or max_area < 0:
        raise InputError(f"max_area must be a whole number of pixels >= 0, got {max_area!r}")
    holes = (filled & (m == 0)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] <= max_area
    small[0] = False
    return (m != 0) | small[labels]


def remove_small(mask, min_area: int) -> np.ndarray:
    """Drop white connected components (8-connectivity) of fewer than ``min_area`` pixels.

    Parameters
    ----------
    mask : array_like of shape (h, w), bool
    min_area : int, px (0 or 1 keeps everything)

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    import cv2

    if isinstance(min_area, bool) or not isinstance(min_area, int | np.integer) or min_area < 0:
        raise InputError(f"min_area must be a whole number of pixels >= 0, got {min_area!r}")
    m = _as_u8(mask)
    if min_area <= 1:
        return m.astype(bool)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_area
    keep[0] = False
    return keep[labels]

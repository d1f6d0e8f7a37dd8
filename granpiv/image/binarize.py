"""Binary frames: particles = True (DESIGN section 2).  The mass of a region is its count of
white pixels."""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError
from granpiv.image.morphology import fill_holes as _fill_holes
from granpiv.image.morphology import opening, remove_small
from granpiv.image.roi import ROI, roi_mask
from granpiv.image.settings import METHODS, BinarizeSettings
from granpiv.image.threshold import (
    check_frame,
    local_mean,
    threshold_otsu,
    threshold_triangle,
)

__all__ = ["METHODS", "binarize", "threshold_level", "white_mass"]

#: the keyword defaults below are the ``[binarize]`` settings' (one source: BinarizeSettings)
_B = BinarizeSettings()

#: default adaptive offset, as a fraction of the frame's robust grey range (0.5 to 99.5 %)
ADAPTIVE_OFFSET = 0.1


def _prepared(frame, background) -> np.ndarray:
    arr = check_frame(frame)
    if background is None:
        return arr
    bg = np.asarray(background)
    if bg.shape != arr.shape:
        raise InputError(f"background of shape {bg.shape} does not match the frame {arr.shape}")
    return arr.astype(np.float32) - bg.astype(np.float32)


def threshold_level(
    frame,
    method: str = _B.method,
    *,
    threshold: float | None = None,
    background=None,
    block_size: int = _B.block_size,
    offset: float | None = None,
):
    """The grey level above which a pixel is a particle.

    Parameters
    ----------
    frame : array_like of shape (h, w)
        Grey frame (any integer or float dtype).
    method : {"otsu", "fixed", "triangle", "adaptive"}
        ``fixed`` uses ``threshold``; ``adaptive`` compares each pixel with its Gaussian local
        mean over ``block_size`` px plus ``offset``.
    threshold : float, optional
        The level for ``fixed`` (grey units of the frame after background subtraction).
    background : array_like of shape (h, w), optional
        Subtracted from the frame first (see :func:`granpiv.image.estimate_background`).
    block_size : int
        Odd kernel size of the adaptive local mean, px; larger than a particle.
    offset : float, optional
        Adaptive offset in grey units; default ``0.1`` of the frame's robust grey range.

    Returns
    -------
    float, or ndarray of shape (h, w) float32 for ``adaptive``
    """
    if method not in METHODS:
        raise InputError(f"unknown binarization method {method!r}; choose one of {METHODS}")
    img = _prepared(frame, background)
    if method == "fixed":
        if threshold is None:
            raise InputError("method 'fixed' needs a threshold")
        t = float(threshold)
        if not np.isfinite(t):
            raise InputError(f"threshold must be finite, got {threshold!r}")
        return t
    if method == "otsu":
        return threshold_otsu(img)
    if method == "triangle":
        return threshold_triangle(img)
    if offset is None:
        lo, hi = np.percentile(img[::2, ::2], [0.5, 99.5])
        offset = ADAPTIVE_OFFSET * float(hi - lo)
    return local_mean(img, block_size) + np.float32(offset)


def binarize(
    frame,
    method: str = _B.method,
    *,
    threshold: float | None = None,
    background=None,
    block_size: int = _B.block_size,
    offset: float | None = None,
    opening_radius: int = _B.opening_radius,
    fill_holes: bool = _B.fill_holes,
    max_hole_area: int | None = None,
    min_area: int = _B.min_area,
    roi: ROI | None = None,
) -> np.ndarray:
    """Make a frame binary: particles True, background False.

    Steps, in order: background subtraction, threshold (``method``), opening with a disk of
    ``opening_radius`` px, hole filling, removal of particles smaller than ``min_area`` px,
    and the region of interest (outside = False).  A boolean frame skips the threshold.

    The defaults cope with partially transparent, unevenly bright particles: Otsu's level (the
    mean of the two class means) sits between the dark plate and the dimmest particle bodies, so
    a dim, partly transparent particle is still white (tested on the synthetic ``paper``
    realism: white mass within 3 % of the true area).  Hole filling is off by default: in a
    dense packing the interstices between touching particles are enclosed dark regions, and
    filling them adds ~10 % of mass; turn it on (with ``max_hole_area`` below a particle's
    area) only for particles whose centres let the plate show through as a bright ring.

    Parameters
    ----------
    frame : array_like of shape (h, w)
        Grey frame (row 0 = top), or a boolean frame.
    method, threshold, background, block_size, offset
        See :func:`threshold_level`.
    opening_radius : int, px
        Disk radius of a morphological opening (0 = none).
    fill_holes : bool
        Fill dark holes enclosed by white.
    max_hole_area : int, px, optional
        Only holes up to this area are filled (None: any size).
    min_area : int, px
        Smallest particle kept (0 = all).
    roi : Rectangle, Circle, Polygon or ndarray of shape (h, w), optional
        Region of interest; pixels outside are background.

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    arr = np.asarray(frame)
    if arr.dtype == bool:
        if arr.ndim != 2:
            raise InputError(f"frame must be a 2-D image, got shape {arr.shape}")
        mask = arr.copy()
    else:
        level = threshold_level(
            arr,
            method,
            threshold=threshold,
            background=background,
            block_size=block_size,
            offset=offset,
        )
        mask = _prepared(arr, background) > level
    if opening_radius:
        mask = opening(mask, opening_radius)
    if fill_holes:
        mask = _fill_holes(mask, max_hole_area)
    if min_area:
        mask = remove_small(mask, min_area)
    if roi is not None:
        mask &= roi_mask(roi, mask.shape)
    return mask


def white_mass(mask) -> int:
    """Number of white pixels (the mass, in px) of a binary frame."""
    return int(np.count_nonzero(np.asarray(mask)))

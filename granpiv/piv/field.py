"""The velocity field of one frame pair (DESIGN section 2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class VelocityField:
    """PIV result for one frame pair, in pixel units.

    Attributes
    ----------
    x : ndarray of shape (nx,), px
        Window-centre columns, measured from the left edge of the image.
    y : ndarray of shape (ny,), px
        Window-centre heights, measured up from the **bottom** edge
        (``y = H - r0 - window/2`` for a window whose first row is ``r0``).
    u, v : ndarray of shape (ny, nx), px per frame
        Displacement; ``u > 0`` to the right, ``v > 0`` upward.  NaN where a
        window has no mass.
    mass : ndarray of shape (ny, nx), white pixels
        White-pixel count of the window in frame a.
    peak_ratio : ndarray of shape (ny, nx)
        Primary to secondary correlation-peak height ratio.
    valid : ndarray of shape (ny, nx), bool
        False where the vector was rejected by validation (and replaced).
    weight : ndarray of shape (ny, nx), white pixels, optional
        Mass share of each window such that every white pixel is counted once
        over all windows (equals ``mass`` when windows do not overlap).
    """

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    mass: np.ndarray
    peak_ratio: np.ndarray
    valid: np.ndarray
    weight: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.u.shape

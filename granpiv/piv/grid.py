"""The interrogation-window grid (DESIGN section 2 coordinates)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError


@dataclass(frozen=True)
class Grid:
    """Square windows of ``window`` px every ``step`` px, centred in an (h, w) image.

    Attributes
    ----------
    r0 : ndarray of shape (ny,), int
        First row of each window row (row 0 = top of the image).
    c0 : ndarray of shape (nx,), int
        First column of each window column.
    x : ndarray of shape (nx,), px
        Window-centre columns from the left edge: ``c0 + window / 2``.
    y : ndarray of shape (ny,), px
        Window-centre heights from the bottom edge: ``h - r0 - window / 2``.
    """

    shape: tuple[int, int]
    window: int
    step: int
    r0: np.ndarray
    c0: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return self.c0 + self.window / 2.0

    @property
    def y(self) -> np.ndarray:
        return self.shape[0] - self.r0 - self.window / 2.0

    @property
    def n(self) -> tuple[int, int]:
        return len(self.r0), len(self.c0)


def make_grid(shape: tuple[int, int], window: int, step: int) -> Grid:
    """Window grid for an image of ``shape`` (h, w); the unused margin is split evenly."""
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 4:
        raise InputError(f"window must be a whole number of pixels >= 4, got {window!r}")
    if isinstance(step, bool) or not isinstance(step, int | np.integer) or step < 1:
        raise InputError(f"step must be a whole number of pixels >= 1, got {step!r}")
    h, w = int(shape[0]), int(shape[1])
    if h < window or w < window:
        raise InputError(f"image of {w} x {h} px is smaller than one {window} px window")

    def starts(size: int) -> np.ndarray:
        n = (size - window) // step + 1
        off = (size - (n - 1) * step - window) // 2
        return off + step * np.arange(n, dtype=np.int64)

    return Grid((h, w), int(window), int(step), starts(h), starts(w))

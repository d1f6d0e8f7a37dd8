"""Regions of interest: rectangle, polygon, circle or a mask array -> boolean mask.

Shapes are given in the image's pixel coordinates of DESIGN section 2: ``x`` = column from the
left edge, ``y`` = height from the **bottom** edge (px).  A pixel belongs to a shape when its
centre ``(c + 0.5, h - r - 0.5)`` does.  Nothing here reads files: a mask image on disk is read by
:func:`granpiv.io.mask.read_mask` and passed in as an array.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from granpiv.errors import ConfigError, InputError


@dataclass(frozen=True)
class Rectangle:
    """Axis-aligned rectangle ``x0 <= x < x1``, ``y0 <= y < y1`` (px)."""

    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class Circle:
    """Disk of centre ``(x, y)`` and ``radius`` (px)."""

    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class Polygon:
    """Simple polygon with vertices ``[(x, y), ...]`` (px)."""

    vertices: tuple[tuple[float, float], ...]


ROI = Rectangle | Circle | Polygon | np.ndarray


def _centres(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    x = np.arange(w) + 0.5
    y = h - np.arange(h) - 0.5
    return x[None, :], y[:, None]


def roi_mask(roi: ROI | None, shape: tuple[int, int]) -> np.ndarray:
    """Boolean mask of shape ``shape`` (h, w): True inside the region of interest.

    ``roi`` is a :class:`Rectangle`, :class:`Circle`, :class:`Polygon`, a boolean/0-1 array of
    shape ``shape`` (non-zero = inside), or None (everything).
    """
    h, w = int(shape[0]), int(shape[1])
    if roi is None:
        return np.ones((h, w), bool)
    if isinstance(roi, np.ndarray):
        if roi.shape != (h, w):
            raise InputError(f"ROI mask of shape {roi.shape} does not match the frame {(h, w)}")
        return roi != 0
    x, y = _centres((h, w))
    if isinstance(roi, Rectangle):
        if not (roi.x1 > roi.x0 and roi.y1 > roi.y0):
            raise InputError(f"empty rectangle ROI {roi}")
        return (x >= roi.x0) & (x < roi.x1) & (y >= roi.y0) & (y < roi.y1)
    if isinstance(roi, Circle):
        if not roi.radius > 0:
            raise InputError(f"circle ROI needs a positive radius, got {roi.radius}")
        return (x - roi.x) ** 2 + (y - roi.y) ** 2 <= roi.radius**2
    if isinstance(roi, Polygon):
        v = np.asarray(roi.vertices, float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise InputError("polygon ROI needs at least 3 finite (x, y) vertices")
        inside = np.zeros((h, w), bool)
        xx = np.broadcast_to(x, (h, w))
        yy = np.broadcast_to(y, (h, w))
        # even-odd rule, one edge at a time (vectorised over pixels)
        for (xa, ya), (xb, yb) in zip(v, np.roll(v, -1, axis=0), strict=True):
            if ya == yb:
                continue
            crosses = (ya > yy) != (yb > yy)
            xi = xa + (yy - ya) * (xb - xa) / (yb - ya)
            inside ^= crosses & (xx < xi)
        return inside
    raise InputError(f"unsupported ROI of type {type(roi).__name__}")


def roi_from_config(cfg: Mapping | None) -> Rectangle | Circle | Polygon | None:
    """Build a shape from a config table.

    Accepted forms: ``{}`` or None (no ROI); ``{rectangle = [x0, y0, x1, y1]}``;
    ``{circle = [x, y, radius]}``; ``{polygon = [[x, y], ...]}``.  A mask image (``mask = "file"``)
    is read by the io layer, not here.
    """
    if not cfg:
        return None
    keys = [k for k in ("rectangle", "circle", "polygon") if cfg.get(k)]
    unknown = set(cfg) - {"rectangle", "circle", "polygon", "mask"}
    if unknown:
        raise ConfigError(
            f"unknown ROI key(s) {sorted(unknown)}; use rectangle, circle, polygon or mask"
        )
    if len(keys) > 1:
        raise ConfigError(f"give only one ROI shape, got {keys}")
    if not keys:
        return None
    key = keys[0]
    val = cfg[key]
    try:
        if key == "rectangle":
            x0, y0, x1, y1 = (float(t) for t in val)
            return Rectangle(x0, y0, x1, y1)
        if key == "circle":
            cx, cy, r = (float(t) for t in val)
            return Circle(cx, cy, r)
        verts = tuple((float(p[0]), float(p[1])) for p in val)
        if len(verts) < 3 or any(len(p) != 2 for p in val):
            raise ValueError
        return Polygon(verts)
    except (TypeError, ValueError):
        form = {
            "rectangle": "[x0, y0, x1, y1]",
            "circle": "[x, y, radius]",
            "polygon": "[[x, y], [x, y], [x, y], ...]",
        }[key]
        raise ConfigError(f"ROI {key} must be {form} in px, got {val!r}") from None

"""The preview panel of ``granpiv preview``: raw | binary | overlay, with the settings on it.

Drawn with OpenCV (no matplotlib needed): the panel is an 8-bit RGB array.
"""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError


def to_display(frame, bit_depth: int | None = None) -> np.ndarray:
    """A grey frame stretched to 8 bits (0.1-99.9 percentile range), shape (h, w) uint8."""
    arr = np.asarray(frame)
    if arr.dtype == bool:
        return arr.astype(np.uint8) * 255
    f = arr.astype(np.float32)
    lo, hi = np.percentile(f[::2, ::2], [0.1, 99.9])
    if hi <= lo:
        hi = lo + 1.0
    return np.clip((f - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)


def preview_panel(frame, binary, *, lines: list[str], scale: float = 1.0) -> np.ndarray:
    """Raw | binary | overlay side by side with text lines at the top.

    Parameters
    ----------
    frame : ndarray of shape (h, w)
        Raw grey frame.
    binary : ndarray of shape (h, w), bool
        Its binarization.
    lines : list of str
        Text written on the panel (threshold, white mass, ...).
    scale : float
        Output scale (e.g. 0.5 for a 1200 px frame).

    Returns
    -------
    ndarray of shape (H, 3 W, 3), uint8, RGB
    """
    import cv2

    raw = to_display(frame)
    b = np.asarray(binary, bool)
    if raw.shape != b.shape:
        raise InputError("frame and binary image differ in shape")
    if not 0.05 <= scale <= 4:
        raise InputError(f"scale must be in [0.05, 4], got {scale}")
    h, w = raw.shape
    raw_rgb = np.repeat(raw[..., None], 3, axis=2)
    bin_rgb = np.repeat((b.astype(np.uint8) * 255)[..., None], 3, axis=2)
    over = raw_rgb.copy()
    tint = np.array([255, 60, 40], np.float32)
    over[b] = (0.55 * over[b] + 0.45 * tint).astype(np.uint8)
    contours, _ = cv2.findContours(b.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(over, contours, -1, (40, 255, 80), 1)
    gap = np.full((h, max(2, w // 200), 3), 128, np.uint8)
    panel = np.concatenate([raw_rgb, gap, bin_rgb, gap, over], axis=1)
    if scale != 1.0:
        panel = cv2.resize(panel, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    titles = ["raw", "binary", "overlay"]
    pw = panel.shape[1]
    font = cv2.FONT_HERSHEY_SIMPLEX
    size = max(0.4, min(1.2, pw / 2400))
    thick = 1 if size < 0.8 else 2
    lh = int(28 * size) + 6
    bar = np.zeros((lh * (len(lines) + 1) + 6, pw, 3), np.uint8)
    third = pw / 3
    for k, t in enumerate(titles):
        cv2.putText(bar, t, (int(k * third) + 6, lh), font, size, (255, 255, 0), thick, cv2.LINE_AA)
    for k, t in enumerate(lines):
        cv2.putText(bar, t, (6, lh * (k + 2)), font, size, (255, 255, 255), thick, cv2.LINE_AA)
    return np.concatenate([bar, panel], axis=0)


def save_png(path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 array as a PNG (the preview is a figure, not data)."""
    import cv2

    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise InputError(f"cannot write {path}")

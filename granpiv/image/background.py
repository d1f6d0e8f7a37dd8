"""Static background of a video: what is left when the moving particles are taken away."""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError

METHODS = ("median", "mean", "min")


def estimate_background(frames, method: str = "median") -> np.ndarray:
    """Per-pixel background of a stack of frames.

    Parameters
    ----------
    frames : array_like of shape (n, h, w)
        A sample of the video's frames (e.g. every k-th frame; 10-50 frames are enough).
        The particles must move between the frames for the median to see the background.
    method : {"median", "mean", "min"}
        ``median`` is robust to particles present in fewer than half of the frames.

    Returns
    -------
    ndarray of shape (h, w), float32, same grey units as the frames
    """
    if method not in METHODS:
        raise InputError(f"unknown background method {method!r}; choose one of {METHODS}")
    arr = np.asarray(frames)
    if arr.ndim != 3 or arr.shape[0] < 1:
        raise InputError(f"background needs a stack of frames (n, h, w), got shape {arr.shape}")
    if arr.dtype.kind not in "biuf":
        raise InputError(f"frames must hold numbers, got dtype {arr.dtype}")
    if method == "median":
        out = np.median(arr, axis=0)
    elif method == "mean":
        out = arr.mean(axis=0, dtype=np.float64)
    else:
        out = arr.min(axis=0)
    return np.asarray(out, dtype=np.float32)


def sample_indices(n_frames: int, n_sample: int = 25) -> np.ndarray:
    """Evenly spaced frame indices for a background estimate."""
    if n_frames < 1:
        raise InputError("the video has no frames")
    k = max(1, min(int(n_sample), n_frames))
    return np.unique(np.linspace(0, n_frames - 1, k).round().astype(np.int64))

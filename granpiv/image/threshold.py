"""Global and local threshold levels of a grey frame (white particles on a dark background)."""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError

#: histogram bins used by the global methods (exact for 8-bit frames)
N_BINS = 256
#: frames larger than this many pixels are subsampled (every other row and column) for the
#: histogram: the level moves by much less than one grey level and it is 4x faster
SUBSAMPLE_ABOVE = 250_000


def check_frame(frame, name: str = "frame") -> np.ndarray:
    """A 2-D, finite, real frame as an ndarray (colour frames are refused, not guessed)."""
    arr = np.asarray(frame)
    if arr.ndim != 2:
        raise InputError(f"{name} must be a 2-D grey image, got shape {arr.shape}")
    if arr.size == 0:
        raise InputError(f"{name} is empty")
    if arr.dtype.kind not in "biuf":
        raise InputError(f"{name} must hold numbers, got dtype {arr.dtype}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    return arr


def _histogram(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(counts, bin centres) over [min, max] of the frame."""
    sample = frame[::2, ::2] if frame.size > SUBSAMPLE_ABOVE else frame
    if sample.dtype == np.uint8:  # count each grey value once, then bin the 256 values
        raw = np.bincount(sample.ravel(), minlength=256)
        values = np.flatnonzero(raw)
        lo, hi = float(values[0]), float(values[-1])
        grey = np.arange(256, dtype=np.uint8)
    else:
        lo = float(sample.min())
        hi = float(sample.max())
    if hi <= lo:
        return np.array([sample.size]), np.array([lo])
    scale = (N_BINS - 1) / (hi - lo)
    if sample.dtype == np.uint8:
        # the same float32 expression as below, on each grey value: the same bins (issue 17)
        idx = ((grey.astype(np.float32) - lo) * scale + 0.5).astype(np.intp)
        counts = np.bincount(idx[values], weights=raw[values], minlength=N_BINS)[:N_BINS]
    else:
        idx = ((sample.astype(np.float32) - lo) * scale + 0.5).astype(np.intp)
        counts = np.bincount(idx.ravel(), minlength=N_BINS)[:N_BINS]
    centres = lo + np.arange(N_BINS) / scale
    return counts.astype(np.float64), centres


def threshold_otsu(frame) -> float:
    """Otsu's level: maximises the between-class variance of the grey histogram.

    Returns the grey level ``t`` such that pixels ``> t`` are particles: the mean of the two
    class means at the optimal split (Otsu's stationarity condition).
    """
    counts, centres = _histogram(check_frame(frame))
    if counts.size == 1:
        return float(centres[0])
    w0 = np.cumsum(counts)
    w1 = w0[-1] - w0
    m0 = np.cumsum(counts * centres)
    mt = m0[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        mu0 = m0 / w0
        mu1 = (mt - m0) / w1
        between = w0 * w1 * (mu0 - mu1) ** 2
    between[~np.isfinite(between)] = -1.0
    k = int(np.argmax(between[:-1]))
    # At an interior optimum of the between-class variance the level is the mean of the two
    # class means; returning that (rather than the first bin of the optimum) keeps the level
    # in the middle of an empty gap between well-separated modes, where the variance is flat.
    return float(0.5 * (mu0[k] + mu1[k]))


def threshold_triangle(frame) -> float:
    """Zack's triangle level: the histogram bin farthest from the line joining the histogram's
    peak to the end of its longer tail.  Suited to a large dark background with few particles."""
    counts, centres = _histogram(check_frame(frame))
    if counts.size == 1:
        return float(centres[0])
    nz = np.flatnonzero(counts)
    lo, hi = nz[0], nz[-1]
    peak = int(np.argmax(counts))
    flip = (peak - lo) > (hi - peak)
    if flip:  # the long tail is on the dark side: mirror so it is on the right
        counts = counts[::-1]
        lo, hi, peak = counts.size - 1 - hi, counts.size - 1 - lo, counts.size - 1 - peak
    end = hi
    if end <= peak:
        k = peak
    else:
        xs = np.arange(peak, end + 1)
        height = counts[peak]
        # distance (up to a constant) from each bin to the line (peak, height) -> (end, 0)
        dist = height * (xs - peak) / (end - peak) + counts[xs] - height
        k = int(xs[np.argmin(dist)])
    if flip:
        k = counts.size - 1 - k
    return float(centres[min(k, centres.size - 1)])


def local_mean(frame, block_size: int) -> np.ndarray:
    """Gaussian-weighted local mean with a kernel of about ``block_size`` px (odd, >= 3)."""
    import cv2

    if isinstance(block_size, bool) or not isinstance(block_size, int | np.integer):
        raise InputError(f"block_size must be a whole number of pixels, got {block_size!r}")
    if block_size < 3 or block_size % 2 == 0:
        raise InputError(f"block_size must be odd and >= 3, got {block_size}")
    img = check_frame(frame).astype(np.float32)
    sigma = (block_size - 1) / 6.0
    return cv2.GaussianBlur(
        img, (int(block_size), int(block_size)), sigma, borderType=cv2.BORDER_REFLECT
    )

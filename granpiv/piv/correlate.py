"""Correlation planes of interrogation windows, behind an ``engine=`` switch.

Both engines compute the same normalized correlation, for window k and search shift
``s = (sr, sc)`` in ``[-radius, radius]^2``::

    C_k(s) = sum_x A(x) B(x + o_k + s) / sqrt(sum_x A(x)^2 * sum_x B(x + o_k + s)^2)

where the frame-a window starts at ``(r0, c0) - oa`` and the frame-b window at
``(r0, c0) + ob`` (integer window offsets, so ``o = oa + ob``).  Pixels outside the image count as
zero: nothing wraps around the image borders.

``direct`` is a numba loop (fast for small windows and search radii); ``fft`` is a batched
NumPy/SciPy FFT of zero-padded windows (the classical way, faster for large windows).
"""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError

ENGINES = ("direct", "fft")


def _extract(img: np.ndarray, r: np.ndarray, c: np.ndarray, size: int) -> np.ndarray:
    """Stack of (size, size) patches with top-left corners (r, c); zero outside the image."""
    h, w = img.shape
    pad = size
    padded = np.zeros((h + 2 * pad, w + 2 * pad), np.float32)
    padded[pad:-pad, pad:-pad] = img
    rr = np.clip(r + pad, 0, h + pad)
    cc = np.clip(c + pad, 0, w + pad)
    idx_r = rr[:, None] + np.arange(size)[None, :]
    idx_c = cc[:, None] + np.arange(size)[None, :]
    return padded[idx_r[:, :, None], idx_c[:, None, :]]


def _fft_planes(a, b, r0, c0, oa_r, oa_c, ob_r, ob_c, win, radius):
    import scipy.fft as sfft

    m = 2 * radius + 1
    wa = _extract(a, r0 - oa_r, c0 - oa_c, win)
    wb = _extract(b, r0 + ob_r - radius, c0 + ob_c - radius, win + 2 * radius)
    p = sfft.next_fast_len(win + 2 * radius, real=True)
    fa = sfft.rfft2(wa, s=(p, p), workers=1)
    fb = sfft.rfft2(wb, s=(p, p), workers=1)
    num = sfft.irfft2(np.conj(fa) * fb, s=(p, p), workers=1)[:, :m, :m]
    ones = np.zeros((p, p), np.float32)
    ones[:win, :win] = 1.0
    fo = sfft.rfft2(ones, workers=1)
    fb2 = sfft.rfft2(wb * wb, s=(p, p), workers=1)
    sbb = sfft.irfft2(np.conj(fo)[None] * fb2, s=(p, p), workers=1)[:, :m, :m]
    saa = np.einsum("kij,kij->k", wa, wa)[:, None, None]
    # FFT round-off leaves ~1e-7 of the patch energy where a shifted window is really empty
    floor = 1e-5 * np.einsum("kij,kij->k", wb, wb)[:, None, None]
    sbb = np.where(sbb > floor, sbb, 0.0)
    den = saa * sbb
    out = np.zeros(num.shape, np.float32)
    ok = den > 0
    out[ok] = num[ok] / np.sqrt(den[ok])
    return out


def correlation_planes(
    a: np.ndarray,
    b: np.ndarray,
    r0: np.ndarray,
    c0: np.ndarray,
    window: int,
    radius: int,
    offset_a: np.ndarray | None = None,
    offset_b: np.ndarray | None = None,
    *,
    engine: str,
) -> np.ndarray:
    """Normalized correlation planes of n windows.

    Parameters
    ----------
    a, b : ndarray of shape (h, w)
        Frames n and n+1 (any real dtype; used as float32).
    r0, c0 : ndarray of shape (n,), int
        Top-left corner (row, column) of each window.
    window : int
        Window size, px.
    radius : int
        Search radius, px: shifts ``-radius .. radius`` in rows and columns.
    offset_a, offset_b : ndarray of shape (n, 2), int, optional
        Window offsets (rows, columns): frame-a window at ``(r0, c0) - offset_a``, frame-b window
        at ``(r0, c0) + offset_b``.  Default zero.
    engine : {"direct", "fft"}

    Returns
    -------
    ndarray of shape (n, 2 radius + 1, 2 radius + 1), float32
        ``[k, sr + radius, sc + radius]`` is the correlation at row shift ``sr`` and column shift
        ``sc`` (in [0, 1] for non-negative images).
    """
    if engine not in ENGINES:
        raise InputError(f"unknown correlation engine {engine!r}; choose one of {ENGINES}")
    a = np.ascontiguousarray(a, dtype=np.float32)
    b = np.ascontiguousarray(b, dtype=np.float32)
    if a.shape != b.shape or a.ndim != 2:
        raise InputError(f"frames must be 2-D and of equal shape, got {a.shape} and {b.shape}")
    r0 = np.ascontiguousarray(r0, dtype=np.int64)
    c0 = np.ascontiguousarray(c0, dtype=np.int64)
    n = r0.shape[0]
    if c0.shape != (n,):
        raise InputError("r0 and c0 must have the same length")
    if radius < 0 or window < 1:
        raise InputError(f"need window >= 1 and radius >= 0, got {window}, {radius}")
    oa = np.zeros((n, 2), np.int64) if offset_a is None else np.asarray(offset_a, np.int64)
    ob = np.zeros((n, 2), np.int64) if offset_b is None else np.asarray(offset_b, np.int64)
    if oa.shape != (n, 2) or ob.shape != (n, 2):
        raise InputError("window offsets must have shape (n, 2)")
    if engine == "fft":
        return _fft_planes(a, b, r0, c0, oa[:, 0], oa[:, 1], ob[:, 0], ob[:, 1], window, radius)
    from granpiv.piv import _kernels

    m = 2 * radius + 1
    out = np.empty((n, m, m), np.float32)
    if n == 0:
        return out
    h, w = a.shape
    ra, ca = r0 - oa[:, 0], c0 - oa[:, 1]
    rb, cb = r0 + ob[:, 0], c0 + ob[:, 1]
    lo = min(int(ra.min()), int(ca.min()), int(rb.min()) - radius, int(cb.min()) - radius)
    hi = max(
        int(ra.max()) - h, int(ca.max()) - w, int(rb.max()) + radius - h, int(cb.max()) + radius - w
    )
    pad = max(0, -lo, hi + window)
    if pad > 4 * max(h, w):
        raise InputError("window offsets reach far outside the image")
    ap = np.pad(a, pad) if pad else a
    bp = np.pad(b, pad) if pad else b
    _kernels.corr_planes(
        ap,
        bp,
        r0,
        c0,
        np.ascontiguousarray(oa[:, 0]),
        np.ascontiguousarray(oa[:, 1]),
        np.ascontiguousarray(ob[:, 0]),
        np.ascontiguousarray(ob[:, 1]),
        int(window),
        int(radius),
        pad,
        out,
    )
    return out


def fit_peaks(planes: np.ndarray) -> np.ndarray:
    """Peak of each correlation plane with a 3-point Gaussian sub-pixel fit.

    Parameters
    ----------
    planes : ndarray of shape (n, m, m), m odd

    Returns
    -------
    ndarray of shape (n, 4): row shift, column shift (px, from the plane centre), peak height,
    peak ratio (primary over the highest other local maximum; inf when there is none).
    """
    from granpiv.piv import _kernels

    p = np.ascontiguousarray(planes, dtype=np.float32)
    if p.ndim != 3 or p.shape[1] != p.shape[2] or p.shape[1] % 2 == 0:
        raise InputError(f"planes must have shape (n, m, m) with m odd, got {p.shape}")
    out = np.empty((p.shape[0], 4), np.float64)
    _kernels.peak_fit(p, out)
    return out

"""Outlier detection and replacement of PIV vectors."""

from __future__ import annotations

import numpy as np

from granpiv.errors import InputError

#: Westerweel & Scarano (2005) defaults: residual threshold and noise level (px)
MEDIAN_THRESHOLD = 2.0
MEDIAN_EPS = 0.1


def _neighbours(f: np.ndarray, radius: int = 1) -> np.ndarray:
    """(ny, nx, k) stack of the neighbours of each point (centre excluded), NaN outside."""
    ny, nx = f.shape
    p = np.pad(f, radius, constant_values=np.nan)
    out = []
    for di in range(-radius, radius + 1):
        for dj in range(-radius, radius + 1):
            if di == 0 and dj == 0:
                continue
            out.append(p[radius + di : radius + di + ny, radius + dj : radius + dj + nx])
    return np.stack(out, axis=-1)


def normalized_median_test_reference(
    u: np.ndarray,
    v: np.ndarray,
    *,
    threshold: float = MEDIAN_THRESHOLD,
    eps: float = MEDIAN_EPS,
    where: np.ndarray | None = None,
) -> np.ndarray:
    """Normalized median test (Westerweel & Scarano 2005) on the 3 x 3 neighbourhood.

    For each component, ``r = |f - median(nb)| / (median(|nb - median(nb)|) + eps)``; a vector is
    an outlier when ``sqrt(r_u^2 + r_v^2) > threshold``.  NaN vectors and NaN neighbours are
    ignored; a vector with fewer than 2 neighbours is kept.

    Parameters
    ----------
    u, v : ndarray of shape (ny, nx), px
    threshold : float
    eps : float, px
    where : ndarray of shape (ny, nx), bool, optional
        Test only these vectors (the others are reported as passing).

    Returns
    -------
    ndarray of shape (ny, nx), bool: True where the vector passes.
    """
    import warnings

    res2 = np.zeros(u.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods
        for f in (u, v):
            nb = _neighbours(f)
            med = np.nanmedian(nb, axis=-1)
            fluct = np.nanmedian(np.abs(nb - med[..., None]), axis=-1)
            r = np.abs(f - med) / (fluct + eps)
            res2 += np.where(np.isfinite(r), r, 0.0) ** 2
    count = np.sum(np.isfinite(_neighbours(u)), axis=-1)
    ok = (np.sqrt(res2) <= threshold) | (count < 2)
    ok &= np.isfinite(u) & np.isfinite(v)
    return ok if where is None else ok | ~np.asarray(where, dtype=bool)


def replace_outliers_reference(u: np.ndarray, v: np.ndarray, bad: np.ndarray, max_radius: int = 3):
    """Replace ``bad`` vectors by the median of their good neighbours.

    The neighbourhood grows from 3 x 3 up to ``(2 max_radius + 1)^2`` until it holds a good
    vector; vectors with none stay NaN.

    Returns
    -------
    (u, v) : ndarrays of shape (ny, nx), px (copies)
    """
    import warnings

    u = u.copy()
    v = v.copy()
    todo = bad.copy()
    gu = np.where(bad, np.nan, u)
    gv = np.where(bad, np.nan, v)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for rad in range(1, max_radius + 1):
            if not todo.any():
                break
            mu = np.nanmedian(_neighbours(gu, rad), axis=-1)
            mv = np.nanmedian(_neighbours(gv, rad), axis=-1)
            fill = todo & np.isfinite(mu) & np.isfinite(mv)
            u[fill] = mu[fill]
            v[fill] = mv[fill]
            todo &= ~fill
    u[todo] = np.nan
    v[todo] = np.nan
    return u, v


def normalized_median_test(
    u: np.ndarray,
    v: np.ndarray,
    *,
    threshold: float = MEDIAN_THRESHOLD,
    eps: float = MEDIAN_EPS,
    where: np.ndarray | None = None,
) -> np.ndarray:
    """Normalized median test (Westerweel & Scarano 2005) on the 3 x 3 neighbourhood.

    For each component, ``r = |f - median(nb)| / (median(|nb - median(nb)|) + eps)`` over the
    finite neighbours ``nb``; a vector is an outlier when ``sqrt(r_u^2 + r_v^2) > threshold``.
    NaN vectors fail; a vector with fewer than 2 finite neighbours passes.

    Parameters
    ----------
    u, v : ndarray of shape (ny, nx), px
    threshold : float
    eps : float, px
    where : ndarray of shape (ny, nx), bool, optional
        Test only these vectors (the others are reported as passing).

    Returns
    -------
    ndarray of shape (ny, nx), bool: True where the vector passes.
    """
    from granpiv.piv import _kernels

    uu = np.ascontiguousarray(u, dtype=np.float64)
    vv = np.ascontiguousarray(v, dtype=np.float64)
    if uu.shape != vv.shape or uu.ndim != 2:
        raise InputError(f"u and v must be 2-D of equal shape, got {uu.shape}, {vv.shape}")
    if not (threshold > 0 and eps >= 0):
        raise InputError("median test needs threshold > 0 and eps >= 0")
    mask = np.ones(uu.shape, bool) if where is None else np.asarray(where, dtype=bool)
    if mask.shape != uu.shape:
        raise InputError(f"where must have the shape {uu.shape} of u and v, got {mask.shape}")
    out = np.empty(uu.shape, bool)
    _kernels.median_test(uu, vv, float(threshold), float(eps), np.ascontiguousarray(mask), out)
    return out


def replace_outliers(u: np.ndarray, v: np.ndarray, bad: np.ndarray, max_radius: int = 3):
    """Replace ``bad`` vectors by the median of their good finite neighbours.

    The neighbourhood grows from 3 x 3 up to ``(2 max_radius + 1)^2`` until it holds a good
    vector; vectors with none become NaN.

    Returns
    -------
    (u, v) : ndarrays of shape (ny, nx), px (new arrays)
    """
    from granpiv.piv import _kernels

    uu = np.ascontiguousarray(u, dtype=np.float64)
    vv = np.ascontiguousarray(v, dtype=np.float64)
    bb = np.ascontiguousarray(bad, dtype=bool)
    if not (uu.shape == vv.shape == bb.shape) or uu.ndim != 2:
        raise InputError("u, v and bad must be 2-D of equal shape")
    if not 1 <= max_radius <= 3:
        raise InputError(f"max_radius must be 1, 2 or 3, got {max_radius}")
    ou = np.empty_like(uu)
    ov = np.empty_like(vv)
    _kernels.replace_median(uu, vv, bb, int(max_radius), ou, ov)
    return ou, ov

"""Least-squares fits with confidence intervals: straight lines and power laws.

Power laws are fitted as straight lines in log-log space.  Intervals are the
two-sided Student-t intervals of ordinary least squares (``n - 2`` degrees of
freedom), so they are honest for few points and widen as ``n`` shrinks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError

CONFIDENCE = 0.95


@dataclass(frozen=True)
class LinearFit:
    """``y = slope * x + intercept`` with two-sided confidence intervals.

    Attributes
    ----------
    slope, intercept : float
    slope_ci, intercept_ci : tuple of float
        ``(lo, hi)`` at ``confidence``; infinite when only two points were fitted.
    n : int
        Number of points fitted.
    rms : float
        Root-mean-square residual.
    confidence : float
    """

    slope: float
    intercept: float
    slope_ci: tuple[float, float]
    intercept_ci: tuple[float, float]
    n: int
    rms: float
    confidence: float = CONFIDENCE


@dataclass(frozen=True)
class PowerLawFit:
    """``y = prefactor * x ** exponent`` fitted in log-log space.

    Attributes
    ----------
    exponent : float
    exponent_ci : tuple of float
        ``(lo, hi)`` at ``confidence``.
    prefactor : float
    n : int
        Points fitted (after range selection and dropping y <= 0).
    x_range : tuple of float
        Smallest and largest x actually fitted.
    rms_log : float
        RMS residual of ``log10 y``.
    """

    exponent: float
    exponent_ci: tuple[float, float]
    prefactor: float
    n: int
    x_range: tuple[float, float]
    rms_log: float
    confidence: float = CONFIDENCE

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.prefactor * np.asarray(x, dtype=float) ** self.exponent


NAN_POWER_LAW = PowerLawFit(
    exponent=float("nan"),
    exponent_ci=(float("nan"), float("nan")),
    prefactor=float("nan"),
    n=0,
    x_range=(float("nan"), float("nan")),
    rms_log=float("nan"),
)


def _t_quantile(confidence: float, dof: int) -> float:
    """Two-sided Student-t quantile: ``scipy.special.stdtrit(dof, 0.5 + confidence / 2)``,
    from scipy's own values tabulated at the default level (no scipy import on analyze's
    path, issue 17), else from scipy (``scipy.special``, not ``scipy.stats``: the latter
    takes seconds to import)."""
    from granpiv.analysis import _t_table

    if dof <= 0:
        return float("inf")
    if confidence == _t_table.LEVEL and dof <= _t_table.DOF_MAX and int(dof) == dof:
        return _t_table.T975[int(dof) - 1]
    from scipy.special import stdtrit

    return float(stdtrit(dof, 0.5 + confidence / 2.0))


def linear_fit(x: np.ndarray, y: np.ndarray, *, confidence: float = CONFIDENCE) -> LinearFit:
    """Ordinary least squares of ``y`` on ``x`` with t-intervals.

    Parameters
    ----------
    x, y : ndarray of shape (n,)
        Finite values; at least two distinct x.
    confidence : float
        Two-sided confidence level of the intervals, in (0, 1).

    Raises
    ------
    InputError
        Fewer than two points, non-finite values, or all x equal.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise InputError(f"x and y differ in length ({x.size} vs {y.size})")
    if not (0.0 < confidence < 1.0):
        raise InputError(f"confidence must be in (0, 1), got {confidence}")
    if x.size < 2:
        raise InputError(f"a line needs at least 2 points, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError("fit data contain NaN or infinite values")
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    if sxx == 0.0:
        raise InputError("all x values are equal: the slope is undefined")
    slope = float(np.sum((x - xm) * (y - ym)) / sxx)
    intercept = float(ym - slope * xm)
    resid = y - (slope * x + intercept)
    n = x.size
    dof = n - 2
    if dof > 0:
        s2 = float(np.sum(resid**2) / dof)
        se_slope = np.sqrt(s2 / sxx)
        se_int = np.sqrt(s2 * (1.0 / n + xm**2 / sxx))
        q = _t_quantile(confidence, dof)
        half_s, half_i = q * se_slope, q * se_int
    else:
        half_s = half_i = float("inf")
    return LinearFit(
        slope=slope,
        intercept=intercept,
        slope_ci=(slope - half_s, slope + half_s),
        intercept_ci=(intercept - half_i, intercept + half_i),
        n=n,
        rms=float(np.sqrt(np.mean(resid**2))),
        confidence=confidence,
    )


def log_bin(x: np.ndarray, y: np.ndarray, *, per_decade: int) -> tuple[np.ndarray, np.ndarray]:
    """Geometric means of (x, y) in logarithmic x bins (positive data only).

    Dense late-time samples would otherwise dominate a log-log fit; binning
    gives each decade the same weight.  Empty bins are dropped.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    keep = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size == 0:
        return x, y
    lx, ly = np.log10(x), np.log10(y)
    lo, hi = lx.min(), lx.max()
    nb = max(1, int(np.ceil((hi - lo) * per_decade)))
    idx = np.minimum(((lx - lo) / max(hi - lo, 1e-300) * nb).astype(int), nb - 1)
    cnt = np.bincount(idx, minlength=nb)
    sx = np.bincount(idx, weights=lx, minlength=nb)
    sy = np.bincount(idx, weights=ly, minlength=nb)
    ok = cnt > 0
    return 10 ** (sx[ok] / cnt[ok]), 10 ** (sy[ok] / cnt[ok])


def power_law_fit(
    x: np.ndarray,
    y: np.ndarray,
    *,
    x_range: tuple[float, float] | None = None,
    confidence: float = CONFIDENCE,
    per_decade: int | None = None,
) -> PowerLawFit:
    """Fit ``y = c x**p`` by least squares of ``log10 y`` on ``log10 x``.

    Parameters
    ----------
    x, y : ndarray of shape (n,)
        Points; those with x <= 0, y <= 0 or non-finite values are dropped.
    x_range : (lo, hi), optional
        Keep only ``lo <= x <= hi``.
    confidence : float
        Level of the exponent's two-sided interval.
    per_decade : int, optional
        If given, average the points in this many logarithmic bins per decade
        before fitting (see :func:`log_bin`).

    Raises
    ------
    InputError
        Fewer than 2 usable points (the message says how many were in range).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise InputError(f"x and y differ in length ({x.size} vs {y.size})")
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if x_range is not None:
        lo, hi = x_range
        keep &= (x >= lo) & (x <= hi)
    x, y = x[keep], y[keep]
    if per_decade:
        x, y = log_bin(x, y, per_decade=per_decade)
    if x.size < 2:
        where = f" in [{x_range[0]:g}, {x_range[1]:g}]" if x_range is not None else ""
        raise InputError(f"a power-law fit needs 2 or more positive points{where}, got {x.size}")
    fit = linear_fit(np.log10(x), np.log10(y), confidence=confidence)
    return PowerLawFit(
        exponent=fit.slope,
        exponent_ci=fit.slope_ci,
        prefactor=float(10**fit.intercept),
        n=fit.n,
        x_range=(float(x.min()), float(x.max())),
        rms_log=fit.rms,
        confidence=confidence,
    )

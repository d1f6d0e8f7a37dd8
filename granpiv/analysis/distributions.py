"""Mass-weighted single-component velocity distributions P(v_x), P(v_y).

Velocities are normalized by v0 (the clusters' initial speed), so the
densities are per unit of ``v / v0`` and integrate to 1 over the bins.  The
*one-particle floor* is the density one particle's mass makes alone in one
bin; below it the histogram counts fragments of single particles, not a
distribution (the paper's grey band).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.fits import linear_fit
from granpiv.errors import InputError


def velocity_histogram(
    values: np.ndarray, weights: np.ndarray, edges: np.ndarray
) -> tuple[np.ndarray, float]:
    """Mass-weighted probability density of ``values`` on ``edges``.

    Parameters
    ----------
    values : ndarray, v / v0
    weights : ndarray of the same shape, mass
        Non-positive weights and non-finite values are ignored.
    edges : ndarray of shape (k + 1,)
        Increasing bin edges.

    Returns
    -------
    P : ndarray of shape (k,)
        Density: ``sum(P * diff(edges)) == 1`` over the mass inside the edges.
    mass_in : float
        Total weight that fell inside the edges.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    w = np.asarray(weights, dtype=np.float64).ravel()
    edges = np.asarray(edges, dtype=np.float64)
    if v.shape != w.shape:
        raise InputError("values and weights differ in shape")
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise InputError("histogram edges must be increasing, at least two")
    ok = np.isfinite(v) & (w > 0)
    h, _ = np.histogram(v[ok], bins=edges, weights=w[ok])
    total = float(h.sum())
    if total <= 0:
        return np.zeros(edges.size - 1), 0.0
    return h / (total * np.diff(edges)), total


def _weighted(values: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The finite values with positive weight, and their weights (float64, flat)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    w = np.asarray(weights, dtype=np.float64).ravel()
    ok = np.isfinite(v) & (w > 0)
    return v[ok], w[ok]


def weighted_kurtosis(values: np.ndarray, weights: np.ndarray) -> float:
    """Mass-weighted fourth standardized moment (3 for a Gaussian, 6 for an exponential)."""
    v, w = _weighted(values, weights)
    if w.sum() <= 0:
        return float("nan")
    mu = np.average(v, weights=w)
    var = np.average((v - mu) ** 2, weights=w)
    if var <= 0:
        return float("nan")
    return float(np.average((v - mu) ** 4, weights=w) / var**2)


def kurtosis_support(values: np.ndarray, weights: np.ndarray) -> float:
    """How many windows carry the mass-weighted fourth central moment of ``values``:
    ``(sum t)^2 / sum t^2`` of the terms ``t = w (v - mean)^4`` (n for n equal terms, 1 when one
    window makes it all).  A kurtosis carried by a few windows is their shape, not the
    distribution's (:data:`granpiv.analysis.warnings.MIN_KURTOSIS_WINDOWS`)."""
    v, w = _weighted(values, weights)
    if w.sum() <= 0:
        return float("nan")
    t = w * (v - np.average(v, weights=w)) ** 4
    t2 = float(np.sum(t * t))
    return float(np.sum(t) ** 2 / t2) if t2 > 0 else float("nan")


def one_particle_floor(particle_mass: float, total_mass: float, bin_width: float) -> float:
    """Density that a single particle's mass makes in one bin."""
    if total_mass <= 0 or bin_width <= 0:
        return float("nan")
    return float(particle_mass / (total_mass * bin_width))


@dataclass(frozen=True)
class TailFits:
    """Fits of the tails ``|v| >= tail_min`` (both sides pooled) above the floor.

    Attributes
    ----------
    exp_slope, exp_slope_ci : float, (float, float)
        d ln P / d|v| of ``P ∝ exp(slope |v|)`` (negative; per unit v/v0).
    exp_rms, gauss_rms : float
        RMS residual of ln P for each form (the smaller fits better).
    gauss_width : float
        sigma of ``P ∝ exp(-v^2 / (2 sigma^2))``, in units of v0.
    n : int
        Bins used.
    """

    exp_slope: float
    exp_slope_ci: tuple[float, float]
    exp_rms: float
    gauss_width: float
    gauss_rms: float
    n: int


NAN_TAILS = TailFits(
    float("nan"), (float("nan"), float("nan")), float("nan"), float("nan"), float("nan"), 0
)


def tail_fits(
    centers: np.ndarray, P: np.ndarray, *, tail_min: float, floor: float, center: float = 0.0
) -> TailFits:
    """Exponential and Gaussian fits of a distribution's tails.

    Parameters
    ----------
    centers : ndarray of shape (k,), v / v0
        Bin centres.
    P : ndarray of shape (k,)
        Density.
    tail_min : float
        Only bins with ``|centers - center| >= tail_min``.
    floor : float
        Only bins with P above this (the one-particle floor).
    center : float
        Centre of the distribution (0 after the collision).
    """
    c = np.asarray(centers, dtype=np.float64) - center
    P = np.asarray(P, dtype=np.float64)
    sel = (np.abs(c) >= tail_min) & (P > max(floor, 0.0)) & np.isfinite(P)
    if sel.sum() < 3:
        return NAN_TAILS
    ac, lp = np.abs(c[sel]), np.log(P[sel])
    try:
        e = linear_fit(ac, lp)
        g = linear_fit(ac**2, lp)
    except InputError:
        return NAN_TAILS
    width = float(np.sqrt(-0.5 / g.slope)) if g.slope < 0 else float("nan")
    return TailFits(
        exp_slope=e.slope,
        exp_slope_ci=e.slope_ci,
        exp_rms=e.rms,
        gauss_width=width,
        gauss_rms=g.rms,
        n=int(sel.sum()),
    )


def nearest_indices(t: np.ndarray, wanted: list[float]) -> list[int]:
    """Index of the pair nearest each wanted time (duplicates removed, order kept).

    ``-inf`` in ``wanted`` means the last pair before contact (t < 0).
    """
    t = np.asarray(t, dtype=np.float64)
    out: list[int] = []
    for w in wanted:
        if w == -np.inf:
            pre = np.flatnonzero(t < 0)
            k = int(pre[-1]) if pre.size else 0
        else:
            k = int(np.argmin(np.abs(t - w)))
        if k not in out:
            out.append(k)
    return out

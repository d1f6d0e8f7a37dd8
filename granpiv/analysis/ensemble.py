"""Averages over repeated experiments (the paper's Figs. 4, 6a, 7 and 8: means +- sd).

Pure functions on arrays; reading result files and writing the ensemble file are
:mod:`granpiv.campaign.ensemble`'s.  Each member is one analysed video: its curves are put
on one common grid over the range every member covers (linear interpolation, no
extrapolation), then averaged point by point.  The ensemble's Sigma exponent and late-decay
gamma are fitted to the *mean* curves with the same fits as one video
(:func:`granpiv.analysis.fits.power_law_fit`, :func:`granpiv.analysis.decay.late_decay`),
so the ensemble of identical members gives the member's numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from granpiv.analysis.decay import DecayFit, late_decay
from granpiv.analysis.fits import PowerLawFit, power_law_fit
from granpiv.errors import InputError

#: grid points within this fraction of a step of the common range's end are kept (float
#: round-off of ``start + k step`` must not drop the last sample of identical members)
GRID_TOL = 1e-6


@dataclass(frozen=True)
class EnsembleStats:
    """Point-by-point statistics of the members' curves on one grid.

    Attributes
    ----------
    grid : ndarray of shape (G,)
    mean, sd, min, max : ndarrays of shape (G,)
        ``sd`` is the sample standard deviation (ddof = 1); 0 where one member has a value.
    n : ndarray of shape (G,), int
        Members with a finite value at each grid point.
    """

    grid: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    min: np.ndarray
    max: np.ndarray
    n: np.ndarray


def _clean(x, y) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise InputError(f"a member's x and y differ in length ({x.size} vs {y.size})")
    ok = np.isfinite(x)
    x, y = x[ok], y[ok]
    o = np.argsort(x, kind="stable")
    return x[o], y[o]


def common_grid(xs: Sequence[np.ndarray], *, step: float | None = None, lo=None) -> np.ndarray:
    """A uniform grid over the range every member covers.

    Parameters
    ----------
    xs : sequence of 1-D arrays
        Each member's abscissa (e.g. s from its own t0).
    step : float, optional
        Grid spacing; default the median over members of each one's median spacing.
    lo : float, optional
        Start at the first grid point ``>= lo`` (e.g. 0 for t - t_jam > 0); the points stay
        on the lattice ``common start + k step``.

    Raises
    ------
    InputError
        No members, a member with fewer than 2 finite points, or no common range.
    """
    if len(xs) == 0:
        raise InputError("an ensemble needs at least one member")
    starts, ends, steps = [], [], []
    for i, x in enumerate(xs):
        x = np.sort(np.asarray(x, dtype=np.float64)[np.isfinite(x)])
        if x.size < 2:
            raise InputError(f"member {i} has fewer than 2 finite points")
        starts.append(x[0])
        ends.append(x[-1])
        steps.append(float(np.median(np.diff(x))))
    a, b = max(starts), min(ends)
    h = float(np.median(steps)) if step is None else float(step)
    if not (np.isfinite(h) and h > 0):
        raise InputError(f"the grid step must be positive, got {h}")
    if lo is not None and float(lo) > a:  # on the lattice from the common start, so the
        a += h * np.ceil((float(lo) - a) / h * (1 - 1e-12))  # grid hits a member's samples
    if not b > a:
        raise InputError(
            f"the members cover no common range (latest start {a:.4g}, earliest end {b:.4g})"
        )
    n = int(np.floor((b - a) / h + GRID_TOL)) + 1
    return np.minimum(a + h * np.arange(n), b)  # a last point rounded past b is b


def on_grid(x: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``y(x)`` linearly interpolated onto ``grid``; NaN outside the member's range.

    NaN values of ``y`` stay NaN on the grid points next to them (no interpolation across).
    """
    x, y = _clean(x, y)
    grid = np.asarray(grid, dtype=np.float64)
    out = np.full(grid.shape, np.nan)
    if x.size < 2:
        return out
    inside = (grid >= x[0]) & (grid <= x[-1])
    out[inside] = np.interp(grid[inside], x, y)
    bad = ~np.isfinite(y)
    if bad.any():  # a grid point whose neighbouring samples include a NaN is NaN
        j = np.clip(np.searchsorted(x, grid[inside]), 1, x.size - 1)
        nb = bad[j] | bad[j - 1]
        vals = out[inside]
        vals[nb] = np.nan
        out[inside] = vals
    return out


def stack_stats(stack: np.ndarray, grid: np.ndarray | None = None) -> EnsembleStats:
    """Mean, sd (ddof = 1), min, max and count over members (axis 0), NaNs ignored.

    Parameters
    ----------
    stack : ndarray of shape (n_members, G)
    grid : ndarray of shape (G,), optional
    """
    s = np.asarray(stack, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] == 0:
        raise InputError(f"stack must be (members, points) with a member, got {s.shape}")
    n = np.sum(np.isfinite(s), axis=0)
    g = s.shape[1]
    mean, sd, lo, hi = (np.full(g, np.nan) for _ in range(4))
    ok, many = n > 0, n > 1
    if ok.any():
        sub = s[:, ok]
        mean[ok] = np.nanmean(sub, axis=0)
        lo[ok] = np.nanmin(sub, axis=0)
        hi[ok] = np.nanmax(sub, axis=0)
    if many.any():
        dev = s[:, many] - mean[many]
        sd[many] = np.sqrt(np.nansum(dev**2, axis=0) / (n[many] - 1))
    sd[ok & ~many] = 0.0
    grid = np.arange(g, dtype=np.float64) if grid is None else np.asarray(grid, np.float64)
    return EnsembleStats(grid=grid, mean=mean, sd=sd, min=lo, max=hi, n=n)


def curve_stats(
    xs: Sequence[np.ndarray],
    ys: Sequence[np.ndarray],
    *,
    step: float | None = None,
    lo: float | None = None,
) -> EnsembleStats:
    """Members' curves ``ys[i](xs[i])`` on their :func:`common_grid`, with their statistics."""
    if len(xs) != len(ys):
        raise InputError(f"{len(xs)} abscissae for {len(ys)} curves")
    grid = common_grid(xs, step=step, lo=lo)
    stack = np.stack([on_grid(x, y, grid) for x, y in zip(xs, ys, strict=True)])
    return stack_stats(stack, grid)


def sigma_exponent(
    tau: np.ndarray, sigma_mean: np.ndarray, *, fit_tau: tuple[float, float]
) -> PowerLawFit:
    """The ensemble's Sigma exponent: ``Sigma ∝ tau**exponent`` fitted to the mean curve
    over ``fit_tau`` (as one video's, :func:`granpiv.analysis.jamming.analyze_sigma`)."""
    return power_law_fit(tau, sigma_mean, x_range=tuple(fit_tau))


def decay_gamma(
    t_after: np.ndarray,
    e_norm_mean: np.ndarray,
    *,
    t_jam: float,
    dt: float,
    fit_range: tuple[float, float] | None = None,
) -> DecayFit:
    """The ensemble's late-decay gamma: ``E_T/E0 ∝ (t - t_jam)**-gamma`` fitted to the mean
    curve against ``t_after = t - t_jam`` (s); ``t_jam`` (s, the members' mean) sets the
    automatic range as for one video (:func:`granpiv.analysis.decay.late_decay`)."""
    t_after = np.asarray(t_after, dtype=np.float64)
    return late_decay(t_after + t_jam, e_norm_mean, t_jam=t_jam, dt=dt, fit_range=fit_range)


def pooled_distribution(hists: Sequence[np.ndarray], edges: np.ndarray) -> EnsembleStats:
    """Members' normalised histograms (same ``edges``) pooled: each member weighs the same.

    Parameters
    ----------
    hists : sequence of arrays of shape (k,)
        Densities per unit of the binned variable (each integrates to 1 or is all zero).
    edges : ndarray of shape (k + 1,)

    Returns
    -------
    EnsembleStats
        On the bin centres; ``mean`` integrates to 1 when every member does.
    """
    edges = np.asarray(edges, dtype=np.float64)
    stack = np.stack([np.asarray(h, dtype=np.float64).ravel() for h in hists])
    if stack.shape[1] != edges.size - 1:
        raise InputError(f"{stack.shape[1]} bins for {edges.size - 1} bin edges")
    return stack_stats(stack, 0.5 * (edges[1:] + edges[:-1]))


__all__ = [
    "EnsembleStats",
    "common_grid",
    "curve_stats",
    "decay_gamma",
    "on_grid",
    "pooled_distribution",
    "sigma_exponent",
    "stack_stats",
]

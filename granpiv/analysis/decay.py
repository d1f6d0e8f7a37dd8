"""Regime II: the late-time decay ``E_T / E0 ∝ (t - t_jam) ** -gamma``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.fits import PowerLawFit, power_law_fit
from granpiv.errors import InputError

PER_DECADE = 8  # log bins per decade, so that each decade weighs the same in the fit


@dataclass(frozen=True)
class DecayFit:
    """Late-decay exponent.

    Attributes
    ----------
    gamma : float
        ``E_T / E0 ∝ (t - t_jam) ** -gamma``.
    gamma_ci : (float, float)
        95 % interval of gamma.
    fit_range : (float, float), s
        Range of ``t - t_jam`` used.
    fit : PowerLawFit
        The underlying fit (exponent = -gamma).
    automatic : bool
        Whether the range was chosen automatically.
    """

    gamma: float
    gamma_ci: tuple[float, float]
    fit_range: tuple[float, float]
    fit: PowerLawFit
    automatic: bool


def automatic_range(t_after: np.ndarray, t_jam: float, dt: float) -> tuple[float, float]:
    """Default fit range of ``t - t_jam``: from ``max(t_jam, 3 dt)`` to the last pair.

    The first ``t_jam`` after jamming is excluded because the cluster is still
    rearranging from the front's passage; by then the energy follows the slow
    decay.  A user with a long video who sees boundary collisions set in later
    gives ``[decay] fit_range`` explicitly.
    """
    t_after = np.asarray(t_after, dtype=np.float64)
    pos = t_after[t_after > 0]
    if pos.size == 0:
        raise InputError("no frame pair after t_jam: the video ends before the late decay")
    lo = max(float(t_jam), 3.0 * float(dt))
    hi = float(pos.max())
    if lo >= hi:
        lo = float(pos.min())
    return lo, hi


def late_decay(
    t: np.ndarray,
    e_norm: np.ndarray,
    *,
    t_jam: float,
    dt: float,
    fit_range: tuple[float, float] | None = None,
) -> DecayFit:
    """Fit the late-time power law.

    Parameters
    ----------
    t : ndarray of shape (m,), s from contact
    e_norm : ndarray of shape (m,)
        ``E_T / E0``.
    t_jam : float, s
    dt : float, s
        Frame interval (sets the shortest usable delay).
    fit_range : (lo, hi), optional
        ``t - t_jam`` range in s; automatic (:func:`automatic_range`) if None.
    """
    if not (np.isfinite(t_jam) and t_jam > 0):
        raise InputError("t_jam is undefined, so the late decay cannot be fitted")
    after = np.asarray(t, dtype=np.float64) - t_jam
    auto = fit_range is None
    rng = automatic_range(after, t_jam, dt) if auto else tuple(map(float, fit_range))
    fit = power_law_fit(after, e_norm, x_range=rng, per_decade=PER_DECADE)
    lo, hi = fit.exponent_ci
    return DecayFit(
        gamma=-fit.exponent, gamma_ci=(-hi, -lo), fit_range=rng, fit=fit, automatic=auto
    )

"""Warnings: what a result's numbers cannot support, as plain sentences naming the quantity.

A number is never shown as a measurement when the input cannot support it.  These pure
functions look at the fitted values, their 95 % intervals, fit ranges and the settings, and
return a list of strings (empty when all is well); the pipeline stores the list in the result
(root attribute ``warnings``, JSON), ``analyze`` and ``report`` print it under the summary and
``report --json`` gives it as ``"warnings"``.  Settings the method cannot work with at all are
errors instead (:func:`settings_errors`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

#: the late decay is a power law only if its fit range spans at least this factor in t - t_jam
MIN_DECAY_FACTOR = 3.0
#: and holds at least this many (log-binned) points
MIN_DECAY_POINTS = 8
#: a PIV window narrower than this many particle diameters can lie inside one featureless grain
#: (uniform white: nothing to correlate), so its velocity cannot be right.  Issue 10 proposed 2;
#: granpiv/configs/paper.toml deliberately uses window = 16 px for 20 px grains (0.8 diameters:
#: E_T after contact within 10 %, 32 px windows 20 % low, measured on synthetic video), so 2
#: would refuse the paper's own validated settings.  Half a diameter is where it breaks.
MIN_WINDOW_DIAMETERS = 0.5
#: a kurtosis is a measurement of a distribution only if at least this many windows carry its
#: fourth moment (:func:`granpiv.analysis.distributions.kurtosis_support`): an exponential
#: distribution's is carried by ~1/70 of its windows, a Gaussian's by ~1/12 (so ~20 and ~120
#: of the ~1500 windows with mass of a paper-like frame at 16/8); the pre-contact P(v_y) of the
#: experiment film, a spike at 0 with one window off it, by 1.0 (kurtosis 4.4e3)
MIN_KURTOSIS_WINDOWS = 10.0


def _finite(*values) -> bool:
    try:
        return all(v is not None and math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False


def fit_warnings(name: str, value, ci: Sequence | None) -> list[str]:
    """Warnings on a fitted value and its 95 % interval ``ci = (lo, hi)``.

    Warns when the interval contains 0 (the sign itself is not measured) or is wider than the
    value's magnitude (the value is not known to within itself).  Nothing for a value that is
    NaN (the fit failed; the notes say why) or an interval that is unknown.
    """
    if not _finite(value) or ci is None or len(ci) != 2 or not _finite(*ci):
        return []
    v, lo, hi = float(value), float(min(ci)), float(max(ci))
    shown = f"{name} = {v:.3g} [{lo:.3g}, {hi:.3g}] (95 %)"
    if lo <= 0.0 <= hi:
        return [f"{shown}: the interval contains 0, so this is not a measurement"]
    if hi - lo > abs(v):
        return [f"{shown}: the interval is wider than the value, so it is not a measurement"]
    return []


def decay_warnings(gamma, fit_range: Sequence | None, n_points: int) -> list[str]:
    """Warnings on the late-decay fit: its range of ``t - t_jam`` (s) and its point count."""
    out: list[str] = []
    if not _finite(gamma):
        return out
    if fit_range is not None and len(fit_range) == 2 and _finite(*fit_range):
        lo, hi = float(fit_range[0]), float(fit_range[1])
        factor = hi / lo if lo > 0 else math.inf
        if factor < MIN_DECAY_FACTOR:
            out.append(
                f"late decay gamma: the fit range t - t_jam in [{lo:.3g}, {hi:.3g}] s spans a "
                f"factor {factor:.2g}, less than {MIN_DECAY_FACTOR:g} (a longer video is needed "
                "for a power law)"
            )
    if int(n_points) < MIN_DECAY_POINTS:
        out.append(
            f"late decay gamma: fitted on {int(n_points)} points, fewer than {MIN_DECAY_POINTS}"
        )
    if float(gamma) <= 0:
        out.append(
            f"late decay gamma = {float(gamma):.3g} <= 0: the energy does not decay over the "
            "fit range"
        )
    return out


def distribution_time_warnings(
    requested: Iterable[float], pair_times: Sequence[float], dt: float
) -> list[str]:
    """Warnings for distribution times (s from contact) outside the analysed pairs.

    Each requested time is replaced by the nearest of ``pair_times`` (s from contact); a
    finite request more than half a frame step ``dt`` outside the pairs' span is said, with
    the time used (``-inf``, "the last pair before contact", is never warned about).
    """
    t = [float(v) for v in pair_times]
    if not t:
        return []
    lo, hi = min(t), max(t)
    tol = 0.5 * float(dt) if _finite(dt) else 0.0
    out: list[str] = []
    for want in requested:
        w = float(want)
        if not math.isfinite(w) or lo - tol <= w <= hi + tol:
            continue
        got = min(t, key=lambda v: abs(v - w))
        out.append(
            f"distribution time {w:g} s is outside the video (pairs at t - t0 in "
            f"[{lo:.3g}, {hi:.3g}] s): the distribution at {got:.3g} s was used instead"
        )
    return out


def tail_warnings(times: Sequence[float], slopes: Mapping[str, Sequence[float]]) -> list[str]:
    """Warnings on the exponential tail slopes ``d lnP / d|v/v0|`` of the distributions.

    ``times`` (s from contact) of each distribution; ``slopes`` maps a component ("vx",
    "vy") to one slope per time.  Before contact the distribution is that of two clusters
    moving as wholes (two peaks at +-v0), which has no tail to fit; a slope >= 0 is no
    decaying tail at all.
    """
    out: list[str] = []
    for i, t in enumerate(times):
        for comp, values in slopes.items():
            s = values[i]
            if not _finite(s):
                continue
            label = f"tail slope of P({comp}) at t = {float(t):+.3g} s ({float(s):+.3g})"
            if float(t) < 0:
                out.append(
                    f"{label}: a pre-contact distribution (two clusters moving as wholes) has "
                    "no tail; this slope is not a measurement"
                )
            elif float(s) >= 0:
                out.append(f"{label}: a slope >= 0 is not a decaying tail")
    return out


def kurtosis_warnings(
    times: Sequence[float],
    kurtosis: Mapping[str, Sequence[float]],
    support: Mapping[str, Sequence[float]],
) -> list[str]:
    """Warnings on the kurtoses of the distributions that a few windows make.

    ``times`` (s from contact) of each distribution; ``kurtosis`` and ``support`` map a
    component ("vx", "vy") to one value per time: the kurtosis and the number of windows that
    carry its fourth moment (:func:`granpiv.analysis.distributions.kurtosis_support`).  Under
    :data:`MIN_KURTOSIS_WINDOWS` the number is the shape of those few windows' velocities (a
    window at a cluster's edge, before contact when P(v_y) is a spike at 0), not of the
    distribution.
    """
    out: list[str] = []
    for i, t in enumerate(times):
        for comp, values in kurtosis.items():
            k, n = values[i], support.get(comp, [math.nan] * len(times))[i]
            if _finite(k, n) and float(n) < MIN_KURTOSIS_WINDOWS:
                out.append(
                    f"kurtosis of P({comp}) at t = {float(t):+.3g} s ({float(k):.3g}) is carried "
                    f"by {float(n):.1f} window(s) (fewer than {MIN_KURTOSIS_WINDOWS:g}): it is "
                    "the shape of those few velocities, not of the distribution"
                )
    return out


def analysis_warnings(
    *,
    sigma_exponent=None,
    sigma_exponent_ci=None,
    gamma=None,
    gamma_ci=None,
    decay_fit_range=None,
    decay_n: int = 0,
    front_speeds: Mapping[str, tuple] | None = None,
    requested_times: Sequence[float] = (),
    pair_times: Sequence[float] = (),
    dt: float = math.nan,
    tail_times: Sequence[float] = (),
    tail_slopes: Mapping[str, Sequence[float]] | None = None,
    tail_kurtosis: Mapping[str, Sequence[float]] | None = None,
    kurtosis_support: Mapping[str, Sequence[float]] | None = None,
) -> list[str]:
    """Every warning of one analysed video (see the module docstring), in a fixed order.

    Parameters
    ----------
    sigma_exponent, sigma_exponent_ci : float, (lo, hi)
        The Sigma(tau) power-law exponent and its 95 % interval.
    gamma, gamma_ci : float, (lo, hi)
        The late-decay exponent and its 95 % interval.
    decay_fit_range : (lo, hi), s after t_jam
    decay_n : int
        Points in the late-decay fit.
    front_speeds : mapping name -> (value, (lo, hi)), cm/s
    requested_times : sequence of s from contact
        Distribution times asked for.
    pair_times : sequence of s from contact
        Every analysed pair's time.
    dt : float, s
        The frame interval.
    tail_times : sequence of s from contact
        The time of each distribution fitted.
    tail_slopes : mapping component -> slopes, one per ``tail_times``
    tail_kurtosis, kurtosis_support : mappings component -> kurtoses and the windows
        carrying their fourth moments, one per ``tail_times``
    """
    out: list[str] = []
    out += fit_warnings("Sigma exponent", sigma_exponent, sigma_exponent_ci)
    out += fit_warnings("late decay gamma", gamma, gamma_ci)
    out += decay_warnings(gamma, decay_fit_range, decay_n)
    for name, (value, ci) in (front_speeds or {}).items():
        out += fit_warnings(name, value, ci)
    out += distribution_time_warnings(requested_times, pair_times, dt)
    out += tail_warnings(list(tail_times), tail_slopes or {})
    out += kurtosis_warnings(list(tail_times), tail_kurtosis or {}, kurtosis_support or {})
    return out


def settings_errors(
    *, window: int, step: int, particle_diameter_px: float | None = None
) -> list[str]:
    """PIV settings the method cannot work with (each a reason to refuse the run).

    ``step > window`` leaves pixels between windows that no window sees, so mass is lost and
    the energy is not the video's; a window under :data:`MIN_WINDOW_DIAMETERS` particle
    diameters can sit inside one uniformly white grain, where there is nothing to correlate.
    """
    out: list[str] = []
    if step > window:
        out.append(
            f"[piv] step = {step} px is larger than window = {window} px: the pixels between "
            "windows are never measured (use step <= window)"
        )
    if _finite(particle_diameter_px) and particle_diameter_px > 0:
        need = MIN_WINDOW_DIAMETERS * float(particle_diameter_px)
        if window < need:
            out.append(
                f"[piv] window = {window} px is below {MIN_WINDOW_DIAMETERS:g} particle "
                f"diameter  ({need:.1f} px for particles of {float(particle_diameter_px):.1f} "
                "px): use a larger window"
            )
    return out

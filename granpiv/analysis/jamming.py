"""The jamming front (regime I): jammed windows, front positions, t_jam, Sigma(tau).

A window is *jammed* when its velocity along its cluster's original direction
of motion (toward the other cluster) has dropped below ``velocity_fraction``
times v0.  Velocities are taken in the frame of the two clusters' centre of
mass (for the paper's symmetric collisions that is the lab frame).  Windows
left of the contact plane belong to the left cluster, the others to the right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.fits import PowerLawFit, linear_fit, power_law_fit
from granpiv.errors import InputError

PHI_J = float(np.pi / np.sqrt(12.0))  # densest 2-D packing of equal disks
PREFACTOR = 4.0 * np.sqrt(2.0) / (3.0 * np.pi)
DENSITY_EXPONENTS = (1.0, 1.5)  # as printed in the paper, and as derived (DESIGN section 6)


def jammed_share(
    u_along: np.ndarray, mass: np.ndarray, v0: float, velocity_fraction: float
) -> float:
    """Mass share of jammed windows (or particles).

    Parameters
    ----------
    u_along : ndarray, cm/s
        Velocity along the owner cluster's original direction of motion.
    mass : ndarray of the same shape
        Mass of each window or particle; entries with zero mass or NaN velocity
        are ignored.
    v0 : float, cm/s
        Initial speed.
    velocity_fraction : float
        Jammed when ``u_along < velocity_fraction * v0``.
    """
    u = np.asarray(u_along, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64)
    ok = (m > 0) & np.isfinite(u)
    total = m[ok].sum()
    if total <= 0:
        return float("nan")
    return float(m[ok & (u < velocity_fraction * v0)].sum() / total)


@dataclass(frozen=True)
class JammingState:
    """One frame pair's jamming state.

    Attributes
    ----------
    share : float
        Jammed share of the clusters' mass.
    front_left, front_right : float, cm
        x of each side's jamming front (NaN before the front exists).
    """

    share: float
    front_left: float
    front_right: float


def jamming_state(
    u: np.ndarray,
    mass: np.ndarray,
    x: np.ndarray,
    *,
    x_contact: float,
    directions: tuple[float, float],
    v0: float,
    velocity_fraction: float,
    u_cm: float = 0.0,
    in_cluster: np.ndarray | None = None,
) -> JammingState:
    """Jammed share and front positions of one velocity field.

    Parameters
    ----------
    u : ndarray of shape (ny, nx), cm/s
        x velocity (NaN where no vector).
    mass : ndarray of shape (ny, nx)
        Window mass (share); zero-mass windows are ignored.
    x : ndarray of shape (nx,), cm
        Window-centre x, ascending (as on a PIV grid).
    x_contact : float, cm
        x of the contact plane at this pair's time.
    directions : (float, float)
        +1 or -1: the sign of the left and the right cluster's original x motion.
    v0 : float, cm/s
        Initial speed (centre-of-mass frame).
    velocity_fraction : float
    u_cm : float, cm/s
        x velocity of the centre of mass, subtracted first.
    in_cluster : ndarray of shape (ny, nx), bool, optional
        Restrict to these windows (e.g. to exclude a gas).
    """
    u = np.asarray(u, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64)
    if u.shape != m.shape or u.shape[-1] != np.size(x):
        raise InputError(f"u {u.shape}, mass {m.shape} and x ({np.size(x)},) do not match")
    keep = None if in_cluster is None else np.asarray(in_cluster, dtype=bool)[None]
    share, fl, fr = jamming_states(
        u[None], m[None], x, x_contact=np.array([x_contact], np.float64),
        directions=directions, v0=v0, velocity_fraction=velocity_fraction, u_cm=u_cm,
        in_cluster=keep,
    )  # fmt: skip
    return JammingState(share=float(share[0]), front_left=float(fl[0]), front_right=float(fr[0]))


def jamming_states(
    u: np.ndarray,
    mass: np.ndarray,
    x: np.ndarray,
    *,
    x_contact: np.ndarray,
    directions: tuple[float, float],
    v0: float,
    velocity_fraction: float,
    u_cm: float = 0.0,
    in_cluster: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`jamming_state` of many fields at once: ``u``, ``mass`` (and ``in_cluster``) of
    shape (m, ny, nx), ``x_contact`` of shape (m,); returns the jammed shares and the left and
    right front positions, each (m,).  Each field's numbers are :func:`jamming_state`'s (the
    same operations, field by field)."""
    u = np.asarray(u, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64)
    if u.shape != m.shape or u.ndim != 3 or u.shape[-1] != np.size(x):
        raise InputError(f"u {u.shape}, mass {m.shape} and x ({np.size(x)},) do not match")
    xs = np.asarray(x, dtype=np.float64)
    if xs.size > 1 and np.any(np.diff(xs) <= 0):
        raise InputError("window-centre x must be ascending")
    xc = np.asarray(x_contact, dtype=np.float64).reshape(-1)
    keep = np.ones((0, 0, 0), np.bool_)
    if in_cluster is not None:
        keep = np.ascontiguousarray(np.broadcast_to(np.asarray(in_cluster, dtype=bool), u.shape))
    shape = (u.shape[0], u.shape[2])
    mt, mj, fl, fr = np.empty(shape), np.empty(shape), np.empty(shape[0]), np.empty(shape[0])
    thr = velocity_fraction * v0
    d0, d1 = float(directions[0]), float(directions[1])
    from granpiv.analysis._kernels import column_masses

    column_masses(np.ascontiguousarray(u), np.ascontiguousarray(m), keep, xs, xc, d0, d1,
                  float(u_cm), thr, mt, mj, fl, fr)  # fmt: skip
    total = mt.sum(axis=1)  # (NumPy's pairwise sums, as one field's mt.sum() was)
    jam = mj.sum(axis=1)
    share = np.full(u.shape[0], np.nan)
    np.divide(jam, total, out=share, where=total > 0)
    return share, fl, fr


def jamming_time(t: np.ndarray, share: np.ndarray, jammed_fraction: float) -> float:
    """First time (t >= 0) the jammed share reaches ``jammed_fraction``.

    Linear interpolation between the two pairs that bracket the crossing.

    Parameters
    ----------
    t : ndarray of shape (m,), s from the collision instant
    share : ndarray of shape (m,)

    Returns
    -------
    float, s; NaN if the share never gets there.
    """
    t = np.asarray(t, dtype=np.float64)
    s = np.asarray(share, dtype=np.float64)
    idx = np.flatnonzero((t >= 0) & (s >= jammed_fraction))
    if idx.size == 0:
        return float("nan")
    k = int(idx[0])
    if k == 0 or t[k - 1] < 0 or not np.isfinite(s[k - 1]) or s[k - 1] >= s[k]:
        return float(t[k])
    f = (jammed_fraction - s[k - 1]) / (s[k] - s[k - 1])
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


def sigma_prediction(
    t: np.ndarray,
    *,
    v0: float,
    a: float,
    phi0: float,
    density_exponent: float,
    phi_j: float = PHI_J,
) -> np.ndarray:
    """The paper's Sigma(t) (DESIGN section 6) with a chosen density-factor exponent.

    ``Sigma = 4 sqrt(2) / (3 pi) * (phi_J / (phi_J - phi0)) ** p * (v0 t / a) ** 1.5``;
    the paper prints ``p = 1``, the derivation gives ``p = 3/2``.

    Parameters
    ----------
    t : ndarray, s from contact (negative values give 0)
    v0 : float, cm/s
    a : float, cm (semi-axis along the motion)
    phi0 : float, area fraction (< phi_j)
    density_exponent : float
    """
    if not (0 < phi0 < phi_j):
        raise InputError(f"phi0 must be in (0, {phi_j:.3f}), got {phi0}")
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, None)
    factor = (phi_j / (phi_j - phi0)) ** density_exponent
    return PREFACTOR * factor * (v0 * t / a) ** 1.5


@dataclass(frozen=True)
class SigmaAnalysis:
    """Sigma(tau) fit and the two predictions.

    Attributes
    ----------
    fit : PowerLawFit
        Sigma against tau over ``fit_tau``.
    rms_log : dict
        density exponent -> RMS of log10(data / prediction) over the fit range.
    preferred : float
        The density exponent whose prediction is closer to the data.
    """

    fit: PowerLawFit
    rms_log: dict
    preferred: float


def analyze_sigma(
    t: np.ndarray,
    sigma: np.ndarray,
    *,
    t_jam: float,
    fit_tau: tuple,
    v0: float,
    a: float,
    phi0: float,
    phi_j: float = PHI_J,
    exponents: tuple = DENSITY_EXPONENTS,
) -> SigmaAnalysis:
    """Fit Sigma(tau) and compare it with both forms of the prediction.

    Parameters
    ----------
    t : ndarray of shape (m,), s from contact
    sigma : ndarray of shape (m,)
        ``(E0 - E_T) / E0``.
    t_jam : float, s
    fit_tau : (lo, hi)
        Range of ``tau = t / t_jam`` fitted.
    """
    if not (np.isfinite(t_jam) and t_jam > 0):
        raise InputError("t_jam is undefined: the jamming front never swept the clusters")
    tau = np.asarray(t, dtype=np.float64) / t_jam
    fit = power_law_fit(tau, sigma, x_range=tuple(fit_tau))
    sel = (tau >= fit_tau[0]) & (tau <= fit_tau[1]) & (np.asarray(sigma) > 0)
    rms = {}
    for p in exponents:
        if not (0 < phi0 < phi_j):  # no prediction for an over-dense estimate; keep the fit
            rms[float(p)] = float("nan")
            continue
        pred = sigma_prediction(
            np.asarray(t)[sel], v0=v0, a=a, phi0=phi0, density_exponent=p, phi_j=phi_j
        )
        r = np.log10(np.asarray(sigma)[sel] / pred)
        rms[float(p)] = float(np.sqrt(np.mean(r**2))) if r.size else float("nan")
    finite = {p: r for p, r in rms.items() if np.isfinite(r)}
    preferred = min(finite, key=finite.get) if finite else float("nan")
    return SigmaAnalysis(fit=fit, rms_log=rms, preferred=preferred)


def front_speed(
    t: np.ndarray, front: np.ndarray, x_contact: float, *, t_jam: float
) -> tuple[float, tuple[float, float]]:
    """Speed of one front (cm/s, away from the contact plane) over 0 < t <= t_jam.

    Fitted as a straight line of the front's distance from the contact plane
    against time; returns ``(speed, (lo, hi))`` or NaNs with too few points.
    """
    t = np.asarray(t, dtype=np.float64)
    depth = np.abs(np.asarray(front, dtype=np.float64) - x_contact)
    sel = (t > 0) & (t <= t_jam) & np.isfinite(depth)
    if sel.sum() < 2:
        return float("nan"), (float("nan"), float("nan"))
    fit = linear_fit(t[sel], depth[sel])
    return fit.slope, fit.slope_ci


@dataclass(frozen=True)
class FrontJamTime:
    """When the jamming fronts have encompassed the clusters (the paper's t_jam).

    Attributes
    ----------
    t_left, t_right : float, s from contact
        When each front reached its cluster's rear edge (NaN: never, in the data).
    t_jam : float, s
        The later of the two: the front has then encompassed all of the particles.
    """

    t_left: float
    t_right: float
    t_jam: float


def _first_reach(t: np.ndarray, remaining: np.ndarray) -> float:
    """First t >= 0 at which ``remaining`` (front-to-rear distance) drops to <= 0, linearly
    interpolated from the previous finite sample; NaN if never."""
    ok = (t >= 0) & np.isfinite(remaining)
    idx = np.flatnonzero(ok & (remaining <= 0))
    if idx.size == 0:
        return float("nan")
    k = int(idx[0])
    prev = np.flatnonzero(ok[:k])
    if prev.size == 0:
        return float(t[k])
    j = int(prev[-1])
    f = remaining[j] / (remaining[j] - remaining[k])
    return float(t[j] + f * (t[k] - t[j]))


def t_jam_front(
    t: np.ndarray,
    front_left: np.ndarray,
    front_right: np.ndarray,
    *,
    rear_left: float,
    rear_right: float,
    u_left: float,
    u_right: float,
    tolerance: float = 0.0,
) -> FrontJamTime:
    """t_jam as the paper defines it: when the jamming front has encompassed all particles.

    Material the front has not reached still moves as before contact, so a cluster's rear
    edge is at ``rear + u t``; each front has swept its cluster when it is within
    ``tolerance`` of that edge.  The crossing is interpolated linearly between samples.

    Parameters
    ----------
    t : ndarray of shape (m,), s from contact
    front_left, front_right : ndarray of shape (m,), cm
        Measured front positions (NaN where no front).
    rear_left, rear_right : float, cm
        x of each cluster's rear edge at contact (the left cluster's smallest x, the right
        cluster's largest), from the pre-contact geometry.
    u_left, u_right : float, cm/s
        Each cluster's x velocity before contact (lab frame).
    tolerance : float, cm
        A front is a column (window) centre: it has reached the edge when it is this close
        (half a column, for a column that holds the edge).

    Returns
    -------
    FrontJamTime
    """
    t = np.asarray(t, dtype=np.float64)
    fl = np.asarray(front_left, dtype=np.float64)
    fr = np.asarray(front_right, dtype=np.float64)
    if fl.shape != t.shape or fr.shape != t.shape:
        raise InputError(f"t {t.shape} and fronts {fl.shape}, {fr.shape} do not match")
    if not (np.isfinite(rear_left) and np.isfinite(rear_right) and rear_left < rear_right):
        raise InputError(f"rear edges must be finite with left < right: {rear_left}, {rear_right}")
    tl = _first_reach(t, fl - (rear_left + u_left * t) - tolerance)
    tr = _first_reach(t, (rear_right + u_right * t) - fr - tolerance)
    both = max(tl, tr) if np.isfinite(tl) and np.isfinite(tr) else float("nan")
    return FrontJamTime(t_left=tl, t_right=tr, t_jam=both)


def front_speed_prediction(v0: float, phi0: float, phi_j: float = PHI_J) -> float:
    """Lab-frame speed of the jamming front from mass conservation, cm/s.

    Material at φ0 arriving at v0 is brought to rest at φ_J behind the front, so the front
    moves away from the contact plane at ``v0 φ0 / (φ_J − φ0)`` (DESIGN section 6; the paper:
    "the front travels faster than v0").
    """
    if not (0 < phi0 < phi_j):
        return float("nan")
    return float(v0 * phi0 / (phi_j - phi0))


__all__ = [
    "DENSITY_EXPONENTS",
    "FrontJamTime",
    "PHI_J",
    "JammingState",
    "PowerLawFit",
    "SigmaAnalysis",
    "analyze_sigma",
    "front_speed",
    "front_speed_prediction",
    "jammed_share",
    "jamming_state",
    "jamming_states",
    "jamming_time",
    "sigma_prediction",
    "t_jam_front",
]

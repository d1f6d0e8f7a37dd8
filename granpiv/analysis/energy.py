"""Translational kinetic energy of mass-weighted PIV fields, E0 and the collision instant.

Mass is counted in white pixels (the same unit as the synthetic ground truth,
where each disk's mass is its area in pixels), velocities in cm/s, so energies
are in ``white px * cm^2 / s^2``.  Only ratios such as ``E_T / E0`` are
physical; the unit cancels there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError


def window_weights(mass: np.ndarray, weight: np.ndarray | None, overlap: float) -> np.ndarray:
    """The mass share of each window, so that every white pixel counts once.

    Parameters
    ----------
    mass : ndarray of shape (..., ny, nx), white px
        White-pixel count of each window.
    weight : ndarray of the same shape or None
        The PIV's own share (``VelocityField.weight``); used when given.
    overlap : float
        ``(step / window) ** 2``: the fraction of a window that no other window
        covers on a regular grid.  Used only when ``weight`` is None.
    """
    if weight is not None:
        return np.asarray(weight, dtype=np.float64)
    return np.asarray(mass, dtype=np.float64) * float(overlap)


def translational_energy(u: np.ndarray, v: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """``E_T = sum_w 1/2 m_w |v_w|^2`` over the last two axes.

    Parameters
    ----------
    u, v : ndarray of shape (..., ny, nx), cm/s
        Velocity components (NaN where a window has no vector).
    weight : ndarray of shape (..., ny, nx), white px
        Mass share of each window (see :func:`window_weights`).

    Returns
    -------
    ndarray of shape (...), white px cm^2/s^2
        Windows with zero weight or NaN velocity contribute nothing.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)
    if not (u.shape == v.shape == w.shape):
        raise InputError(f"u, v and weight shapes differ: {u.shape}, {v.shape}, {w.shape}")
    e = 0.5 * w * (u * u + v * v)
    e = np.where((w > 0) & np.isfinite(e), e, 0.0)
    return e.sum(axis=(-2, -1))


@dataclass(frozen=True)
class Plateau:
    """The pre-contact energy plateau.

    Attributes
    ----------
    E0 : float
        Mean E_T of the plateau pairs (white px cm^2/s^2).
    E0_std : float
        Their standard deviation (the plateau's spread).
    n : int
        Pairs averaged.
    """

    E0: float
    E0_std: float
    n: int


def energy_plateau(t: np.ndarray, E: np.ndarray, *, n_pairs: int = 10) -> Plateau:
    """E0 as the mean of the last ``n_pairs`` pre-contact energies.

    Parameters
    ----------
    t : ndarray of shape (m,), s
        Pair times measured from the collision instant t0 (pre-contact: t < 0).
    E : ndarray of shape (m,)
        E_T of each pair.
    n_pairs : int
        How many of the last pre-contact pairs to average (0: all of them).

    Raises
    ------
    InputError
        No pair lies before the contact.
    """
    t = np.asarray(t, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    pre = np.flatnonzero((t < 0) & np.isfinite(E))
    if pre.size == 0:
        raise InputError(
            "no frame pair before the clusters touch: start the analysis earlier (--frames)"
        )
    if n_pairs > 0:
        pre = pre[-n_pairs:]
    sel = E[pre]
    std = float(sel.std(ddof=1)) if sel.size > 1 else 0.0
    return Plateau(E0=float(sel.mean()), E0_std=std, n=int(sel.size))


def energy_drop_onset(
    t: np.ndarray, E: np.ndarray, plateau: Plateau, *, n_sigma: float = 3.0, rel: float = 0.02
) -> float:
    """Time of the first sustained drop of E_T below the plateau.

    The onset is the first pair time at which E_T falls below
    ``E0 - max(n_sigma * E0_std, rel * E0)`` and stays below for the next pair
    too.  It cross-checks the contact instant found in the binary frames: the
    two should agree within a frame or two.

    Returns
    -------
    float, s (same origin as ``t``); NaN if E_T never drops.
    """
    t = np.asarray(t, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    thr = plateau.E0 - max(n_sigma * plateau.E0_std, rel * plateau.E0)
    below = E < thr
    sustained = below[:-1] & below[1:] if below.size > 1 else below
    # look only after the plateau pairs started
    idx = np.flatnonzero(sustained & (t[: sustained.size] > t[0]))
    return float(t[idx[0]]) if idx.size else float("nan")

"""E0 (the pre-contact plateau of E_T) and the onset of the energy drop.

E_T itself is :func:`granpiv.piv.translational_energy` of the fields.  Mass is counted in white
pixels (the same unit as the synthetic ground truth,
where each disk's mass is its area in pixels), velocities in cm/s, so energies
are in ``white px * cm^2 / s^2``.  Only ratios such as ``E_T / E0`` are
physical; the unit cancels there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.settings import EnergySettings
from granpiv.errors import InputError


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


def energy_plateau(
    t: np.ndarray, E: np.ndarray, *, n_pairs: int = EnergySettings.plateau_pairs
) -> Plateau:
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
    t: np.ndarray,
    E: np.ndarray,
    plateau: Plateau,
    *,
    n_sigma: float = EnergySettings.onset_sigmas,
    rel: float = 0.02,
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

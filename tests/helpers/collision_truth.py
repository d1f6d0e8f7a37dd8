"""Ground truth of a synthetic two-cluster collision at what a frame pair can see.

Shared by tests/piv/test_collision_energy.py and tests/analysis/test_second_collision.py
(``from tests.helpers.collision_truth import ...``).  Conventions as in
tests/analysis/test_synthetic_collision.py: a pair's truth velocity of a particle is its
displacement between the two frames over their interval, E_T(truth) of the pair is
``1/2 m |dx/dt|^2`` summed over the particles (m = disk area in px, v in cm/s, so it compares
directly with mass-weighted PIV), particles ``0 .. N/2 - 1`` are the left cluster (moving +x).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from granpiv.analysis.jamming import jammed_share, jamming_time
from granpiv.io import ArrayFrames

TOUCH_PX = 0.5  # disks of different clusters within this edge-to-edge gap touch
VELOCITY_FRACTION = 0.5  # the pipeline's [jamming] defaults
JAMMED_FRACTION = 0.95
PLATEAU_PAIRS = 10  # E0 = mean over the last pre-contact pairs, as [energy] plateau_pairs


def read_truth(path) -> dict:
    """The arrays and attributes of a granpiv truth file that the comparisons need."""
    import h5py

    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in ("positions_px", "time", "angle")}
        out.update({k: f.attrs[k] for k in ("radius_px", "px_per_cm", "mass_px")})
        out["camera"] = json.loads(f.attrs["synth"])["camera"]
    return out


@dataclass(frozen=True)
class PairTruth:
    """Per-pair truth of a collision.

    Attributes
    ----------
    energy : ndarray of shape (T - 1,), white px (cm/s)^2
        E_T of each frame pair from the particles' displacements.
    t_mid : ndarray of shape (T - 1,), s
        Midpoint of each pair (video clock).
    contact_frame : int
        First frame in which two disks of different clusters touch (edge gap <= TOUCH_PX).
    t0 : float, s
        Time of that frame.
    share : ndarray of shape (T - 1,)
        Jammed share of the particles (equal masses) in each pair.
    e0 : float
        Mean E_T of the last PLATEAU_PAIRS pairs with midpoint before t0.
    t_jam : float, s from t0
        First crossing of JAMMED_FRACTION by ``share`` (linear interpolation).
    dt : float, s
        Median frame interval.
    """

    energy: np.ndarray
    t_mid: np.ndarray
    contact_frame: int
    t0: float
    share: np.ndarray
    e0: float
    t_jam: float
    dt: float

    @property
    def e_norm(self) -> np.ndarray:
        return self.energy / self.e0


def pair_truth(truth: dict) -> PairTruth:
    """:class:`PairTruth` of a truth dict from :func:`read_truth`."""
    pos, t = truth["positions_px"], truth["time"]
    n = pos.shape[1] // 2
    vel = np.diff(pos, axis=0) / np.diff(t)[:, None, None] / truth["px_per_cm"]
    energy = 0.5 * truth["mass_px"] * np.sum(vel**2, axis=(1, 2))
    gap = np.array(
        [np.min(np.linalg.norm(p[:n, None] - p[None, n:], axis=2)) for p in pos]
    ) - 2 * float(truth["radius_px"])
    k0 = int(np.flatnonzero(gap <= TOUCH_PX)[0])
    dirs = np.r_[np.ones(n), -np.ones(pos.shape[1] - n)]
    v0 = float(np.mean(np.abs(vel[0, :, 0])))
    share = np.array(
        [jammed_share(v[:, 0] * dirs, np.ones(dirs.size), v0, VELOCITY_FRACTION) for v in vel]
    )
    t_mid = 0.5 * (t[1:] + t[:-1])
    t0 = float(t[k0])
    e0 = float(energy[t_mid < t0][-PLATEAU_PAIRS:].mean())
    t_jam = jamming_time(t_mid - t0, share, JAMMED_FRACTION)
    return PairTruth(energy, t_mid, k0, t0, share, e0, t_jam, float(np.median(np.diff(t))))


def MemorySource(frames: np.ndarray, times, bit_depth: int = 8, px_per_cm=None) -> ArrayFrames:
    """granpiv's in-memory source over a (T, H, W) stack of rendered frames."""
    return ArrayFrames(frames, times=times, bit_depth=bit_depth, px_per_cm=px_per_cm)

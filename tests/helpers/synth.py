"""Helpers for the granpiv.synth tests: a hand-made straight-line trajectory (paper units)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from granpiv.synth.camera import MDScale

UNITS = MDScale(sigma_cm=0.8, c_cm_per_s=3.0e5)  # the paper's σ and c (DESIGN §5)


def straight_line_trajectory(camera, n_frames=8, seed=0, speed_cm_s=20.0, box=(40.0, 40.0)):
    """Disks on a grid in a box, moving in straight lines at ~speed, turning at constant ω.

    Returns a Trajectory-like namespace in MD units: time (T,) σ/c, positions (T, N, 2) σ,
    velocities (T, N, 2) c, omega (T, N) c/σ, plus E_T, E_R computed as the engine does
    (m = 1, I = ½).
    """
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(6, box[0] - 5, 6.0), np.arange(6, box[1] - 5, 6.0))
    p0 = np.column_stack([gx.ravel(), gy.ravel()])
    n = p0.shape[0]
    v_md = rng.normal(0, speed_cm_s / UNITS.c_cm_per_s, (n, 2))
    w_md = rng.normal(0, 2 * np.pi * 2 * UNITS.time_s, n)  # ~2 turns per second
    t = camera.md_snapshot_times(n_frames, UNITS)
    pos = p0[None] + v_md[None] * t[:, None, None]
    vel = np.broadcast_to(v_md, (n_frames, n, 2)).copy()
    om = np.broadcast_to(w_md, (n_frames, n)).copy()
    e_t = 0.5 * np.sum(vel**2, axis=(1, 2))
    e_r = 0.5 * 0.5 * np.sum(om**2, axis=1)
    return SimpleNamespace(time=t, positions=pos, velocities=vel, omega=om, E_T=e_t, E_R=e_r)

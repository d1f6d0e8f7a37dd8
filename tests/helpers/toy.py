"""A kinematic toy collision with exact ground truth, rendered with granpiv.synth.

Two lattice clusters of disks approach each other at +-v0 along x.  At t = 0
their facing particles touch; a jamming front then leaves the contact plane at
``front_speed`` (lab frame) on each side, and every particle stops dead when
the front reaches it (the paper's picture of regime I with perfectly
inelastic stopping).  After all have stopped, each keeps a small y drift that
decays as ``(1 + t/t_d) ** -gamma/2`` so that E_T falls off as a power law
(regime II) with a known exponent.  Truth per frame: positions, velocities,
E_T (disk mass = area in px), t0 (the frame of first contact) and t_jam.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.io import ArrayFrames


@dataclass
class Toy:
    frames: np.ndarray  # (n, h, w) uint8
    times: np.ndarray  # (n,) s
    positions: np.ndarray  # (n, N, 2) px, y up
    velocities: np.ndarray  # (n, N, 2) cm/s
    side: np.ndarray  # (N,) -1 left cluster, +1 right
    radius_px: float
    px_per_cm: float
    t_contact: float  # s (video clock)
    contact_frame: int
    t_jam: float  # s from t_contact (the last particle stops)
    gamma: float

    def energy(self) -> np.ndarray:
        m = np.pi * self.radius_px**2
        return 0.5 * m * np.sum(self.velocities**2, axis=(1, 2))


def ArraySource(frames: np.ndarray, times: np.ndarray, meta: dict | None = None) -> ArrayFrames:
    """granpiv's in-memory source over the toy's frames (``meta``: only ``px_per_cm``)."""
    return ArrayFrames(frames, times=times, px_per_cm=(meta or {}).get("px_per_cm"))


def make_toy(
    *,
    size=(240, 400),
    radius_px=6.0,
    spacing=2.5,
    rows=7,
    cols=5,
    v0=40.0,
    front_speed=80.0,
    px_per_cm=12.5,
    fps=100.0,
    n_frames=40,
    pre_frames=8,
    gamma=1.8,
    drift=6.0,
    seed=7,
    vy_all=0.0,
) -> Toy:
    """Build the toy (see the module docstring); lengths in px, speeds in cm/s.

    ``vy_all`` (cm/s) adds a common upward velocity to every particle (for sign checks).
    """
    h, w = size
    rng = np.random.default_rng(seed)
    d = spacing * radius_px  # lattice spacing, px
    # hexagonal patch centred on (0, 0), facing edge at x = 0 (left cluster, x < 0)
    pts = []
    for i in range(rows):
        for j in range(cols):
            x = -(radius_px + j * d + (i % 2) * d / 2)
            y = (i - (rows - 1) / 2) * d * np.sqrt(3) / 2
            pts.append((x, y))
    left = np.array(pts)
    right = left * np.array([-1.0, 1.0])
    p0 = np.concatenate([left, right])  # positions at first contact, relative to contact point
    side = np.concatenate([-np.ones(len(left)), np.ones(len(right))])
    N = p0.shape[0]
    v0_px = v0 * px_per_cm  # px/s
    cf_px = front_speed * px_per_cm
    dist = np.abs(p0[:, 0]) - radius_px  # distance of each particle's front edge from plane
    t_stop = dist / (cf_px + v0_px)  # front at c_f t meets the particle at dist - v0 t
    t_jam = float(t_stop.max())
    dt = 1.0 / fps
    # contact a fraction of a frame after frame pre_frames - 1
    t_contact = (pre_frames - 1) * dt + 0.37 * dt
    times = np.arange(n_frames) * dt
    centre = np.array([w / 2, h / 2])
    vy_dir = rng.choice([-1.0, 1.0], size=N)
    pos = np.empty((n_frames, N, 2))
    vel = np.empty((n_frames, N, 2))
    sgn = -side  # left moves +x, right moves -x
    for k, tk in enumerate(times):
        t = tk - t_contact
        moving = t < t_stop
        tt = np.minimum(t, t_stop)
        x = p0[:, 0] + sgn * v0_px * tt
        # late drift in y after the particle stopped (power-law decaying speed)
        ta = np.clip(t - t_stop, 0.0, None)
        t_d = 0.05
        vdrift = drift * px_per_cm * (1 + ta / t_d) ** (-gamma / 2)
        if abs(1 - gamma / 2) > 1e-9:
            ydisp = (
                drift * px_per_cm * t_d * ((1 + ta / t_d) ** (1 - gamma / 2) - 1) / (1 - gamma / 2)
            )
        else:  # pragma: no cover
            ydisp = drift * px_per_cm * t_d * np.log1p(ta / t_d)
        y = p0[:, 1] + vy_dir * ydisp * (t >= t_stop)
        y = y + vy_all * px_per_cm * tk
        pos[k] = np.stack([x, y], axis=1) + centre
        vx = np.where(moving, sgn * v0, 0.0)
        vy = np.where(moving, 0.0, vy_dir * vdrift / px_per_cm) + vy_all
        vel[k] = np.stack([vx, vy], axis=1)
    from granpiv.synth import render_disks

    frames = np.empty((n_frames, h, w), dtype=np.uint8)
    for k in range(n_frames):
        img = render_disks(pos[k], radius_px, (h, w))
        frames[k] = np.round(20 + 200 * img).astype(np.uint8)
    return Toy(
        frames=frames,
        times=times,
        positions=pos,
        velocities=vel,
        side=side,
        radius_px=radius_px,
        px_per_cm=px_per_cm,
        t_contact=t_contact,
        contact_frame=pre_frames,
        t_jam=t_jam,
        gamma=gamma,
    )

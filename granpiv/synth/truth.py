"""Per-frame ground truth of a synthetic video, in the units PIV results use.

Mass convention: each disk's mass is its area in pixels, m = π r_px² (white px), the same mass
unit as mass-weighted PIV (a window's mass is its count of white pixels).  So

    E_T = Σ ½ m |v|²            [white px · (cm/s)²]
    E_R = Σ ½ I ω², I = ½ m R²  [white px · (cm/s)²]   (R the radius in cm, ω in rad/s)

and PIV's E_T compares with truth's directly.  The engine's energies (reduced units, m = 1,
velocities in c) relate by E_truth = E_md · m_px · c², c in cm/s.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from granpiv.errors import InputError
from granpiv.synth.camera import Camera, md_scale

ENERGY_UNITS = "white px * (cm/s)^2"


@dataclasses.dataclass
class FrameTruth:
    """Ground truth for a run of frames (T frames of N particles).

    Attributes
    ----------
    frame_index : ndarray (T,), int64
        Index of each frame in the video.
    time : ndarray (T,), s
        Frame times.
    time_md : ndarray (T,), σ/c
        The same times in MD units.
    positions_px : ndarray (T, N, 2), px
        Centres, x right, y up from the image's bottom edge (DESIGN §2).
    positions_cm : ndarray (T, N, 2), cm
        ``positions_px / px_per_cm`` (origin at the image's bottom-left corner).
    velocities : ndarray (T, N, 2), cm/s
        Velocities (x right, y up).
    omega : ndarray (T, N), rad/s
        Angular velocities, counter-clockwise positive (y up).
    angle : ndarray (T, N), rad
        Orientations, ω integrated in time (trapezoid over the frames), zero at the first frame.
    E_T, E_R : ndarray (T,), white px · (cm/s)²
        Translational and rotational kinetic energy with m = π r_px² per disk.
    mass_px : float
        Mass of one disk, π r_px² (white px).
    radius_px, px_per_cm, fps : float
        Scale of the video.
    """

    frame_index: np.ndarray
    time: np.ndarray
    time_md: np.ndarray
    positions_px: np.ndarray
    positions_cm: np.ndarray
    velocities: np.ndarray
    omega: np.ndarray
    angle: np.ndarray
    E_T: np.ndarray
    E_R: np.ndarray
    mass_px: float
    radius_px: float
    px_per_cm: float
    fps: float

    def __len__(self) -> int:
        return int(self.time.shape[0])


def _trajectory_arrays(traj):
    try:
        t = np.asarray(traj.time, dtype=np.float64)
        pos = np.asarray(traj.positions, dtype=np.float64)
        vel = np.asarray(traj.velocities, dtype=np.float64)
    except AttributeError as exc:
        raise InputError(f"trajectory lacks time, positions or velocities: {exc}") from None
    omega = getattr(traj, "omega", None)
    om = np.zeros(pos.shape[:2]) if omega is None else np.asarray(omega, dtype=np.float64)
    if t.ndim != 1 or pos.ndim != 3 or pos.shape[2] != 2 or pos.shape[0] != t.shape[0]:
        raise InputError(
            f"trajectory needs time (T,) and positions (T, N, 2); got {t.shape} and {pos.shape}"
        )
    if vel.shape != pos.shape or om.shape != pos.shape[:2]:
        raise InputError(
            f"trajectory velocities {vel.shape} / omega {om.shape} do not match "
            f"positions {pos.shape}"
        )
    for name, a in (("time", t), ("positions", pos), ("velocities", vel), ("omega", om)):
        if not np.all(np.isfinite(a)):
            raise InputError(f"trajectory {name} contain NaN or infinite values")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise InputError("trajectory times are not strictly increasing")
    return t, pos, vel, om


def integrate_angles(time_md: np.ndarray, omega_md: np.ndarray) -> np.ndarray:
    """Orientations (T, N), rad: ω (rad per MD time unit) integrated by the trapezoid rule."""
    theta = np.zeros_like(omega_md)
    if time_md.size > 1:
        dt = np.diff(time_md)[:, None]
        theta[1:] = np.cumsum(0.5 * (omega_md[1:] + omega_md[:-1]) * dt, axis=0)
    return theta


def frame_truth(traj, camera: Camera, units=None, frame_offset: int = 0) -> FrameTruth:
    """Ground truth of the frames a camera takes of an MD trajectory.

    Parameters
    ----------
    traj : Trajectory-like
        ``time`` (T,) in σ/c; ``positions`` (T, N, 2) in σ (box spanning [0, width] ×
        [0, height]); ``velocities`` (T, N, 2) in c; ``omega`` (T, N) in rad per σ/c (or None).
        Snapshot k is frame ``frame_offset + k``.
    camera : Camera
        Scale, placement and frame rate.
    units : granpiv.md.Units, MDScale or None
        The physical size of σ and c (None: the paper's 0.8 cm and 300 000 cm/s).
    frame_offset : int
        Index of the first snapshot's frame.

    Returns
    -------
    FrameTruth
    """
    sc = md_scale(units)
    _check_sigma(camera, sc)
    t, pos, vel, om = _trajectory_arrays(traj)
    r_px = camera.radius_px
    mass = float(np.pi * r_px * r_px)
    v_cm_s = vel * sc.c_cm_per_s
    w_rad_s = om / sc.time_s
    pos_px = camera.to_px(pos)
    e_t = 0.5 * mass * np.sum(v_cm_s * v_cm_s, axis=(1, 2))
    inertia = 0.5 * mass * sc.sigma_cm**2  # I = ½ m R², R in cm
    e_r = 0.5 * inertia * np.sum(w_rad_s * w_rad_s, axis=1)
    return FrameTruth(
        frame_index=np.arange(t.size, dtype=np.int64) + int(frame_offset),
        time=t * sc.time_s,
        time_md=t,
        positions_px=pos_px,
        positions_cm=pos_px / camera.px_per_cm,
        velocities=v_cm_s,
        omega=w_rad_s,
        angle=integrate_angles(t, om),
        E_T=e_t,
        E_R=e_r,
        mass_px=mass,
        radius_px=float(r_px),
        px_per_cm=float(camera.px_per_cm),
        fps=float(camera.fps),
    )


def _check_sigma(camera: Camera, sc) -> None:
    if not np.isclose(camera.sigma_cm, sc.sigma_cm, rtol=1e-9, atol=0):
        raise InputError(
            f"camera sigma_cm = {camera.sigma_cm} cm but the MD units have σ = {sc.sigma_cm} cm"
        )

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


# =========================================================================== collision truth
#
# The ground truth of a two-cluster collision (the figures' "simulations" and the tests'
# reference): contact instant, E_T, jammed share and both definitions of t_jam, from particle
# positions and velocities.  Disks ``0 .. n_left - 1`` are the left cluster (moving +x),
# the others the right one.  Everything here is a pure function on arrays, in whatever
# consistent units the caller uses (MD units or cm, s).

#: The pipeline's ``[jamming]`` defaults (granpiv/configs/paper.toml has the same values).
VELOCITY_FRACTION = 0.5
JAMMED_FRACTION = 0.95
#: Disks of different clusters within this edge-to-edge gap (px) touch in a frame (the
#: resolution of a frame: half a pixel), as in tests/analysis/test_synthetic_collision.py.
TOUCH_PX = 0.5
#: E0 of a pair series is the mean over the last pre-contact pairs, as ``[energy] plateau_pairs``.
PLATEAU_PAIRS = 10


def cluster_directions(n_left: int, n: int) -> np.ndarray:
    """+1 for the left cluster's disks (moving +x), −1 for the right cluster's; shape (n,)."""
    if not 0 < n_left < n:
        raise InputError(f"n_left must be in (0, {n}), got {n_left}")
    return np.where(np.arange(n) < n_left, 1.0, -1.0)


def inter_cluster_gap(positions: np.ndarray, n_left: int, contact_distance: float) -> np.ndarray:
    """Smallest left–right centre distance minus ``contact_distance`` at each snapshot.

    Parameters
    ----------
    positions : ndarray (T, N, 2) or (N, 2)
    n_left : int
    contact_distance : float
        Centre distance at which two disks touch (2 radii), same unit as ``positions``.

    Returns
    -------
    ndarray (T,) (or float for one snapshot); ≤ 0 when the clusters touch.
    """
    from scipy.spatial import cKDTree

    pos = np.asarray(positions, dtype=np.float64)
    one = pos.ndim == 2
    pos = pos[None] if one else pos
    out = np.empty(pos.shape[0])
    for k, x in enumerate(pos):
        d, _ = cKDTree(x[n_left:]).query(x[:n_left], k=1)
        out[k] = d.min() - contact_distance
    return float(out[0]) if one else out


def ballistic_contact_delay(
    positions: np.ndarray, velocities: np.ndarray, n_left: int, contact_distance: float
) -> float:
    """Time until the first left–right pair touches if every disk moves in a straight line.

    Exact for disks in free flight: before the clusters meet, nothing acts on their leading
    disks.  Returns 0 if the clusters already touch, ``inf`` if no pair ever meets.

    Parameters
    ----------
    positions, velocities : ndarray (N, 2)
        One snapshot (any consistent units).
    n_left : int
    contact_distance : float
    """
    x = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    r = x[None, n_left:] - x[:n_left, None]  # (L, R, 2) right minus left
    w = v[None, n_left:] - v[:n_left, None]
    rr = np.sum(r * r, axis=-1)
    if np.any(rr <= contact_distance**2):
        return 0.0
    rw = np.sum(r * w, axis=-1)
    ww = np.sum(w * w, axis=-1)
    disc = rw * rw - ww * (rr - contact_distance**2)
    hit = (rw < 0) & (disc >= 0) & (ww > 0)
    if not hit.any():
        return float("inf")
    s = (-rw[hit] - np.sqrt(disc[hit])) / ww[hit]
    return float(max(s.min(), 0.0))


def first_contact(
    time: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    n_left: int,
    contact_distance: float,
) -> tuple[int, float]:
    """The snapshot before the clusters first touch and the exact instant they do.

    A contact between two fast leading disks can begin and end between two snapshots (at the
    paper's stiffness it lasts ~20 µs), so the gap at the snapshots alone can miss the first
    contacts by many snapshots.  Here the first contact is predicted from each snapshot by
    straight-line flight (:func:`ballistic_contact_delay`) and accepted at the first
    snapshot ``k`` from which it falls before snapshot ``k + 1``.

    Returns
    -------
    k : int
        Index of the last snapshot before contact.
    t_c : float
        Contact instant (unit of ``time``), ``time[k] <= t_c <= time[k + 1]``.
    """
    t = np.asarray(time, dtype=np.float64)
    for k in range(t.size - 1):
        s = ballistic_contact_delay(positions[k], velocities[k], n_left, contact_distance)
        if s == 0.0:
            raise InputError(f"the clusters already touch at snapshot {k}")
        if t[k] + s <= t[k + 1]:
            return k, float(t[k] + s)
    raise InputError("the clusters never touch in this run (gap too wide or run too short)")


def jammed_share_particles(
    u: np.ndarray, directions: np.ndarray, v0: float, velocity_fraction: float = VELOCITY_FRACTION
) -> np.ndarray:
    """Share of disks whose velocity along their cluster's original motion is below
    ``velocity_fraction * v0`` (all disks weigh the same).

    Parameters
    ----------
    u : ndarray (T, N) or (N,)
        x velocities (any unit).
    directions : ndarray (N,)
        See :func:`cluster_directions`.
    v0 : float
        Initial cluster speed (unit of ``u``).

    Returns
    -------
    ndarray (T,) (or float)
    """
    along = np.asarray(u, dtype=np.float64) * np.asarray(directions, dtype=np.float64)
    return np.mean(along < velocity_fraction * v0, axis=-1)


def particle_fronts(
    x: np.ndarray,
    u: np.ndarray,
    directions: np.ndarray,
    *,
    x_contact: float,
    v0: float,
    column_width: float,
    velocity_fraction: float = VELOCITY_FRACTION,
) -> tuple[np.ndarray, np.ndarray]:
    """Jamming-front positions of particles, with the same rule as the PIV's.

    The disks are binned into columns ``column_width`` wide, edges at ``x_contact + k w``;
    each column's disks are its "windows" for :func:`granpiv.analysis.jamming.jamming_state`
    (a front is the outermost column, walking away from the contact plane, whose mass is
    mostly jammed).

    Parameters
    ----------
    x, u : ndarray (T, N)
        Disk x positions and x velocities (lab frame, symmetric collision).
    directions : ndarray (N,)
    x_contact : float
        x of the contact plane.
    v0 : float
    column_width : float
        Unit of ``x`` (a disk diameter is the natural choice).

    Returns
    -------
    front_left, front_right : ndarray (T,)
        Column centres (NaN before a front exists).
    """
    from granpiv.analysis.jamming import jamming_state

    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    u = np.atleast_2d(np.asarray(u, dtype=np.float64))
    n = x.shape[1]
    lo = np.floor((x.min() - x_contact) / column_width)
    hi = np.ceil((x.max() - x_contact) / column_width)
    edges = x_contact + column_width * np.arange(lo, hi + 1)
    centers = 0.5 * (edges[1:] + edges[:-1])
    dirs = (float(directions[0]), float(directions[-1]))
    fl = np.full(x.shape[0], np.nan)
    fr = np.full(x.shape[0], np.nan)
    rows = np.arange(n)
    for k in range(x.shape[0]):
        col = np.clip(np.searchsorted(edges, x[k], side="right") - 1, 0, centers.size - 1)
        uu = np.full((n, centers.size), np.nan)
        mm = np.zeros((n, centers.size))
        uu[rows, col] = u[k]
        mm[rows, col] = 1.0
        st = jamming_state(
            uu, mm, centers, x_contact=x_contact, directions=dirs, v0=v0,
            velocity_fraction=velocity_fraction,
        )  # fmt: skip
        fl[k], fr[k] = st.front_left, st.front_right
    return fl, fr


@dataclasses.dataclass(frozen=True)
class CollisionTruth:
    """Ground truth of a two-cluster collision, from its particles.

    Attributes
    ----------
    time : ndarray (T,)
        From the contact instant (unit of the input time).
    E_T : ndarray (T,)
        ½ Σ |v|² per unit disk mass.
    E0 : float
        E_T at the contact instant.
    v0 : float
        Mean speed of the disks along their cluster's motion at contact.
    share : ndarray (T,)
        Jammed share of the disks (:func:`jammed_share_particles`).
    t_jam : float
        When the jammed share first reaches ``jammed_fraction`` (the "share" definition).
    front_left, front_right : ndarray (T,)
        Front positions (:func:`particle_fronts`).
    t_jam_front : float
        When both fronts have reached their cluster's rear edge (the "front" definition,
        :func:`granpiv.analysis.jamming.t_jam_front`).
    rear_left, rear_right, x_contact : float
        Geometry at contact: the rear edges and the contact plane.
    """

    time: np.ndarray
    E_T: np.ndarray
    E0: float
    v0: float
    share: np.ndarray
    t_jam: float
    front_left: np.ndarray
    front_right: np.ndarray
    t_jam_front: float
    rear_left: float
    rear_right: float
    x_contact: float


def collision_truth(
    time: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    *,
    n_left: int,
    radius: float,
    t_contact: float,
    contact_positions: np.ndarray,
    contact_velocities: np.ndarray,
    velocity_fraction: float = VELOCITY_FRACTION,
    jammed_fraction: float = JAMMED_FRACTION,
) -> CollisionTruth:
    """E_T, jammed share and both t_jam of a collision of two clusters of equal disks.

    Parameters
    ----------
    time : ndarray (T,)
        Snapshot times (any unit).
    positions, velocities : ndarray (T, N, 2)
        Consistent units (e.g. cm and cm/s).
    n_left : int
    radius : float
        Disk radius (unit of ``positions``).
    t_contact : float
        The contact instant (:func:`first_contact`).
    contact_positions, contact_velocities : ndarray (N, 2)
        The state at ``t_contact`` (E0, v0 and the geometry at contact come from it).
    """
    from granpiv.analysis.jamming import jamming_time, t_jam_front

    n = np.asarray(positions).shape[1]
    dirs = cluster_directions(n_left, n)
    t = np.asarray(time, dtype=np.float64) - float(t_contact)
    vel = np.asarray(velocities, dtype=np.float64)
    e_t = 0.5 * np.sum(vel * vel, axis=(1, 2))
    xc, vc = np.asarray(contact_positions), np.asarray(contact_velocities)
    e0 = 0.5 * float(np.sum(vc * vc))
    v0 = float(np.mean(vc[:, 0] * dirs))
    share = jammed_share_particles(vel[:, :, 0], dirs, v0, velocity_fraction)
    tj = jamming_time(t, share, jammed_fraction)
    # the contact plane: midway between the two clusters' facing edges at contact
    x_contact = 0.5 * (xc[:n_left, 0].max() + xc[n_left:, 0].min())
    rear_l, rear_r = xc[:n_left, 0].min() - radius, xc[n_left:, 0].max() + radius
    after = t >= 0
    fl = np.full(t.size, np.nan)
    fr = np.full(t.size, np.nan)
    fl[after], fr[after] = particle_fronts(
        np.asarray(positions)[after, :, 0], vel[after, :, 0], dirs, x_contact=x_contact, v0=v0,
        column_width=2.0 * radius, velocity_fraction=velocity_fraction,
    )  # fmt: skip
    u_l = float(np.mean(vc[:n_left, 0]))
    u_r = float(np.mean(vc[n_left:, 0]))
    tjf = t_jam_front(
        t, fl, fr, rear_left=rear_l, rear_right=rear_r, u_left=u_l, u_right=u_r,
        tolerance=2.0 * radius,
    ).t_jam  # fmt: skip
    return CollisionTruth(
        time=t, E_T=e_t, E0=e0, v0=v0, share=share, t_jam=tj, front_left=fl, front_right=fr,
        t_jam_front=tjf, rear_left=float(rear_l), rear_right=float(rear_r),
        x_contact=float(x_contact),
    )  # fmt: skip


# ------------------------------------------------------------------- per frame pair (PIV view)


def read_collision_truth(path) -> dict:
    """The arrays and scales of a truth file (:mod:`granpiv.io.truth`) a pair truth needs.

    Returns a dict: ``positions_px`` (T, N, 2), ``time`` (T,) s, ``angle`` (T, N) rad,
    ``radius_px``, ``px_per_cm``, ``mass_px``, ``camera`` (the Camera's fields) and ``phi0``
    (the clusters' area fraction when the file records it, else None).
    """
    import json

    from granpiv.io.truth import read_truth

    d = read_truth(path)
    a = d["attrs"]
    try:
        out = {k: d[k] for k in ("positions_px", "time", "angle")}
        out.update({k: float(a[k]) for k in ("radius_px", "px_per_cm", "mass_px")})
        synth = a.get("synth")
        out["camera"] = json.loads(synth)["camera"] if isinstance(synth, str) else None
        out["phi0"] = float(a["phi0"]) if "phi0" in a else None
    except KeyError as exc:
        raise InputError(f"{path}: truth file lacks {exc}") from None
    return out


@dataclasses.dataclass(frozen=True)
class PairTruth:
    """Per-pair truth of a collision, as a frame pair can see it.

    A pair's truth velocity of a particle is its displacement between the two frames over
    their interval; E_T of the pair is ``½ m |dx/dt|²`` summed over the particles (m = disk
    area in px, v in cm/s: it compares directly with mass-weighted PIV).

    Attributes
    ----------
    energy : ndarray (T − 1,), white px (cm/s)²
    t_mid : ndarray (T − 1,), s
        Midpoint of each pair (video clock).
    contact_frame : int
        First frame in which two disks of different clusters touch (edge gap ≤ ``touch_px``).
    t0 : float, s
        Time of that frame.
    share : ndarray (T − 1,)
        Jammed share of the particles in each pair.
    e0 : float
        Mean energy of the last ``plateau_pairs`` pairs with midpoint before t0.
    t_jam : float, s from t0
        First crossing of ``jammed_fraction`` by ``share`` (linear interpolation).
    dt : float, s
        Median frame interval.
    v0 : float, cm/s
        Mean |x velocity| of the particles in the first pair.
    left : ndarray (N,) bool or None
        The left cluster's particles (moving +x).
    """

    energy: np.ndarray
    t_mid: np.ndarray
    contact_frame: int
    t0: float
    share: np.ndarray
    e0: float
    t_jam: float
    dt: float
    v0: float = float("nan")
    left: np.ndarray | None = None

    @property
    def e_norm(self) -> np.ndarray:
        return self.energy / self.e0


def left_by_first_velocity(truth: dict) -> np.ndarray:
    """The left cluster of a truth dict: particles whose first x displacement exceeds the
    mean (moving +x relative to the centre of mass); for files whose particles are not
    ordered left cluster first (a twin started from detections)."""
    pos, t = truth["positions_px"], truth["time"]
    vx = (pos[1, :, 0] - pos[0, :, 0]) / (t[1] - t[0])
    left = vx > vx.mean()
    if left.all() or not left.any():
        raise InputError("the truth shows no two clusters moving towards each other")
    return left


def pair_truth(
    truth: dict,
    *,
    left: np.ndarray | None = None,
    touch_px: float = TOUCH_PX,
    plateau_pairs: int = PLATEAU_PAIRS,
    velocity_fraction: float = VELOCITY_FRACTION,
    jammed_fraction: float = JAMMED_FRACTION,
) -> PairTruth:
    """:class:`PairTruth` of a dict from :func:`read_collision_truth`.

    ``left`` (bool (N,)) marks the left cluster (default: the first half of the particles,
    :func:`left_by_first_velocity` for unordered ones); the other settings are those of the
    analysis' ``[contact]``, ``[energy]`` and ``[jamming]`` (defaults: the pipeline's).
    """
    from granpiv.analysis.jamming import jamming_time

    pos, t = truth["positions_px"], truth["time"]
    n_all = pos.shape[1]
    if left is None:
        left = np.arange(n_all) < n_all // 2
    left = np.asarray(left, dtype=bool)
    order = np.concatenate([np.flatnonzero(left), np.flatnonzero(~left)])
    if np.any(order != np.arange(n_all)):
        pos = pos[:, order]  # left cluster first, as the helpers above take it
    n = int(left.sum())
    vel = np.diff(pos, axis=0) / np.diff(t)[:, None, None] / truth["px_per_cm"]
    energy = 0.5 * truth["mass_px"] * np.sum(vel**2, axis=(1, 2))
    gap = inter_cluster_gap(pos, n, 2.0 * float(truth["radius_px"]))
    touching = np.flatnonzero(gap <= touch_px)
    if touching.size == 0:
        raise InputError("the clusters never touch in this truth file")
    k0 = int(touching[0])
    dirs = cluster_directions(n, n_all)
    v0 = float(np.mean(np.abs(vel[0, :, 0])))
    share = jammed_share_particles(vel[:, :, 0], dirs, v0, velocity_fraction)
    t_mid = 0.5 * (t[1:] + t[:-1])
    t0 = float(t[k0])
    e0 = float(energy[t_mid < t0][-plateau_pairs:].mean())
    t_jam = jamming_time(t_mid - t0, share, jammed_fraction)
    dt = float(np.median(np.diff(t)))
    return PairTruth(energy, t_mid, k0, t0, share, e0, t_jam, dt, v0, left)

"""The experiment's twin: an MD run started from the particles measured in its video.

The paper's "direct simulations" (Figs. 4b, 6a, 7, 8) start the MD engine from each
experiment's own measured positions and velocities.  The path here:

1. :func:`measure_particles`: every disk of a pre-contact frame (granpiv.image.detect_disks),
   with its velocity from **linking** the detections of the neighbouring pre-contact frames
   (nearest neighbour, trackpy's way; a straight-line fit of position against time over the
   linked frames, which also averages the position) or from the **PIV** field at the
   particle (:func:`velocities_from_piv`, bilinear in the stored field).  Linking is the
   default: on paper-realism synthetic video its velocity error is several times smaller than
   PIV's (tests/synth/test_twin.py and benchmarks/bench_detect.py print both).
2. :func:`twin_setup`: the MD state in reduced units, σ = the measured median radius, the
   walls the region of interest or the image bounds, overlaps left by measurement error
   removed by moving the disks apart (never by energy: an overlap of 0.5 % of σ stores ten
   times a disk's kinetic energy at 50 cm/s).
3. :func:`run_twin`: the paper's contact model (granpiv.md) sampled at the video's frame
   times, with E_T, E_R in the mass unit of PIV (m = π r_px² white px per disk) and the
   jammed share, fronts and t_jam by the definitions of ``granpiv analyze``
   (granpiv.analysis.jamming), all on the experiment's clock shifted to its t0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from granpiv.errors import InputError
from granpiv.md import Box, ContactModel, State, Units
from granpiv.simconfig import UnitsSettings

#: Linking: a detection moves at most this many radii between consecutive frames.
LINK_MAX_RADII = 0.8
#: Linking: frames used on each side of the reference frame (when they are pre-contact).
LINK_BEFORE = 2
LINK_AFTER = 1
#: Overlap removal: stop when every pair is at least 2 − this (σ) apart.
OVERLAP_TOL = 1e-9
#: Overlap removal: at most this many sweeps.
OVERLAP_SWEEPS = 200


@dataclass
class Measured:
    """Particles measured in one frame of a video (N of them).

    Attributes
    ----------
    frame : int
        Index of the reference frame.
    time_s : float
        Its time on the video's clock, s.
    x_px, y_px : ndarray (N,), px
        Centres (x right, y up from the image's bottom-left), the straight-line fit at
        ``time_s`` when the velocities are linked, else the detection.
    r_px, score : ndarray (N,)
        Measured radius (px) and detection score.
    vx_cm_s, vy_cm_s : ndarray (N,), cm/s
        Velocities (NaN when not measured).
    n_linked : ndarray (N,), int
        Frames in which the particle was found (1: not linked).
    px_per_cm : float
    method : str
        "link", "piv" or "none".
    shape : (int, int)
        Frame (height, width), px.
    """

    frame: int
    time_s: float
    x_px: np.ndarray
    y_px: np.ndarray
    r_px: np.ndarray
    score: np.ndarray
    vx_cm_s: np.ndarray
    vy_cm_s: np.ndarray
    n_linked: np.ndarray
    px_per_cm: float
    method: str
    shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.x_px.size)

    @property
    def x_cm(self) -> np.ndarray:
        return self.x_px / self.px_per_cm

    @property
    def y_cm(self) -> np.ndarray:
        return self.y_px / self.px_per_cm

    @property
    def r_cm(self) -> np.ndarray:
        return self.r_px / self.px_per_cm


def link_velocities(
    detections, times, ref: int, *, max_step_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocities of the disks of one frame by nearest-neighbour linking across frames.

    Parameters
    ----------
    detections : sequence of (M_k, 2) arrays, px
        Centres found in consecutive frames (x right, y up).
    times : array_like (K,), s
        The frames' times.
    ref : int
        Index (into ``detections``) of the reference frame.
    max_step_px : float
        Largest move between consecutive frames; a disk whose nearest detection in the next
        frame is farther, or is nearer to another disk (not mutual), is not linked further.

    Returns
    -------
    positions : ndarray (N, 2), px
        Straight-line fit of each reference disk's track at ``times[ref]`` (the detection
        itself when it was found in one frame only).
    velocities : ndarray (N, 2), px/s
        Slope of that fit (NaN when not linked).
    n_linked : ndarray (N,), int
        Number of frames in the track.
    """
    from scipy.spatial import cKDTree

    t = np.asarray(times, dtype=np.float64)
    pts = [np.asarray(d, dtype=np.float64).reshape(-1, 2) for d in detections]
    if len(pts) != t.size or not 0 <= ref < len(pts):
        raise InputError("link_velocities: detections, times and ref do not match")
    n = pts[ref].shape[0]
    track = np.full((len(pts), n, 2), np.nan)
    track[ref] = pts[ref]
    for direction in (-1, 1):
        cur = np.arange(n)
        cur_xy = pts[ref]
        k = ref
        while 0 <= k + direction < len(pts) and cur.size:
            nxt = pts[k + direction]
            if nxt.shape[0] == 0:
                break
            d, j = cKDTree(nxt).query(cur_xy, distance_upper_bound=max_step_px)
            ok = np.isfinite(d)
            # mutual nearest neighbours only: no two tracks take one detection
            back_d, back_i = cKDTree(cur_xy).query(nxt[np.where(ok, j, 0)])
            ok &= back_i == np.arange(cur.size)
            k += direction
            cur, j = cur[ok], j[ok]
            cur_xy = nxt[j]
            track[k, cur] = cur_xy
    have = np.isfinite(track[:, :, 0])
    n_linked = have.sum(axis=0)
    pos = pts[ref].copy()
    vel = np.full((n, 2), np.nan)
    dt = t - t[ref]
    for i in np.flatnonzero(n_linked >= 2):
        m = have[:, i]
        tt = dt[m]
        A = np.column_stack([np.ones(tt.size), tt])
        coef, *_ = np.linalg.lstsq(A, track[m, i], rcond=None)
        pos[i] = coef[0]
        vel[i] = coef[1]
    return pos, vel, n_linked


def velocities_from_piv(x_cm, y_cm, grid_x_cm, grid_y_cm, u, v) -> tuple[np.ndarray, np.ndarray]:
    """A PIV field (cm/s) at particle centres, bilinear; NaN windows take the nearest valid.

    Parameters
    ----------
    x_cm, y_cm : array_like (N,), cm
    grid_x_cm : array_like (nx,), ascending; grid_y_cm : array_like (ny,), either order
    u, v : ndarray (ny, nx), cm/s
    """
    from scipy.interpolate import RegularGridInterpolator
    from scipy.ndimage import distance_transform_edt

    gx = np.asarray(grid_x_cm, dtype=np.float64)
    gy = np.asarray(grid_y_cm, dtype=np.float64)
    out = []
    for f in (np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)):
        if gy.size > 1 and gy[1] < gy[0]:
            gy_, f = gy[::-1], f[::-1]
        else:
            gy_ = gy
        bad = ~np.isfinite(f)
        if bad.all():
            raise InputError("the PIV field has no valid vector")
        if bad.any():
            idx = distance_transform_edt(bad, return_distances=False, return_indices=True)
            f = f[tuple(idx)]
        itp = RegularGridInterpolator((gy_, gx), f, bounds_error=False, fill_value=None)
        out.append(itp(np.column_stack([np.asarray(y_cm), np.asarray(x_cm)])))
    return out[0], out[1]


def measure_particles(
    src,
    frame: int,
    *,
    px_per_cm: float,
    last_frame: int | None = None,
    radius_px: float | None = None,
    velocities: str = "link",
    piv: dict | None = None,
    mask: np.ndarray | None = None,
    min_score: float | None = None,
    times=None,
) -> Measured:
    """Detect the disks of ``frame`` and measure their velocities.

    Parameters
    ----------
    src : FrameSource
        The video.
    frame : int
        Reference frame (pre-contact).
    px_per_cm : float
    last_frame : int, optional
        Last frame that may be used for linking (the last pre-contact frame); default
        ``frame``.
    radius_px : float, optional
        Disk radius; default estimated from the frame.
    velocities : {"link", "piv", "none"}
        How to measure velocities (see the module docstring).  "piv" needs ``piv``.
    piv : dict, optional
        ``x``, ``y`` (cm, the grid), ``u``, ``v`` (cm/s, (ny, nx)) of the pair at the frame.
    mask : ndarray (H, W) bool, optional
        Region of interest.
    min_score : float, optional
        Passed to detect_disks.
    times : array_like, optional
        Frame times (s); default ``src.times``.
    """
    from granpiv.image.detect import MIN_SCORE, detect_disks

    if velocities not in ("link", "piv", "none"):
        raise InputError(f"velocities must be 'link', 'piv' or 'none', got {velocities!r}")
    times = np.asarray(src.times if times is None else times, dtype=np.float64)
    n = len(src)
    if not 0 <= frame < n:
        raise InputError(f"frame {frame} is outside the video (0 to {n - 1})")
    last = frame if last_frame is None else min(int(last_frame), n - 1)
    opts = {"mask": mask, "min_score": MIN_SCORE if min_score is None else min_score}
    ref = detect_disks(src.read(frame), radius_px=radius_px, **opts)
    if len(ref) == 0:
        raise InputError(f"no disks found in frame {frame}")
    r = ref.radius_px
    xy = ref.xy_px
    vel = np.full((len(ref), 2), np.nan)
    n_linked = np.ones(len(ref), dtype=np.int64)
    if velocities == "link":
        ks = [k for k in range(frame - LINK_BEFORE, frame + LINK_AFTER + 1) if 0 <= k <= last]
        if len(ks) < 2:
            raise InputError(
                f"linking needs a second pre-contact frame beside frame {frame}; "
                "use --velocities piv"
            )
        dets = [xy if k == frame else detect_disks(src.read(k), radius_px=r, **opts).xy_px
                for k in ks]  # fmt: skip
        xy, vel_px, n_linked = link_velocities(
            dets, times[ks], ks.index(frame), max_step_px=LINK_MAX_RADII * r
        )
        vel = vel_px / px_per_cm
    elif velocities == "piv":
        if piv is None:
            raise InputError("velocities='piv' needs the PIV field of the frame's pair")
        vx, vy = velocities_from_piv(
            xy[:, 0] / px_per_cm, xy[:, 1] / px_per_cm, piv["x"], piv["y"], piv["u"], piv["v"]
        )
        vel = np.column_stack([vx, vy])
    return Measured(
        frame=int(frame),
        time_s=float(times[frame]),
        x_px=xy[:, 0],
        y_px=xy[:, 1],
        r_px=ref.r_px,
        score=ref.score,
        vx_cm_s=vel[:, 0],
        vy_cm_s=vel[:, 1],
        n_linked=n_linked,
        px_per_cm=float(px_per_cm),
        method=velocities,
        shape=ref.shape,
    )


def separate_overlaps(positions, min_dist: float = 2.0) -> tuple[np.ndarray, float]:
    """Move overlapping disks apart until every centre distance is at least ``min_dist``.

    Each overlapping pair is pushed apart symmetrically along its line of centres (sweeps
    until none is left); returns the new positions and the largest move (same units).
    """
    from scipy.spatial import cKDTree

    x = np.array(positions, dtype=np.float64)
    x0 = x.copy()
    target = min_dist * (1 + 1e-9)
    for _ in range(OVERLAP_SWEEPS):
        pairs = cKDTree(x).query_pairs(min_dist - OVERLAP_TOL, output_type="ndarray")
        if pairs.size == 0:
            break
        i, j = pairs[:, 0], pairs[:, 1]
        d = x[j] - x[i]
        dist = np.hypot(d[:, 0], d[:, 1])
        dist = np.where(dist > 0, dist, 1e-12)
        push = (0.5 * (target - dist) / dist)[:, None] * d
        np.add.at(x, i, -push)
        np.add.at(x, j, push)
    else:
        raise InputError(
            "cannot separate the measured disks (more overlap than measurement error explains)"
        )
    move = float(np.max(np.hypot(*(x - x0).T))) if x.size else 0.0
    return x, move


@dataclass
class TwinSetup:
    """The twin's initial condition and run settings.

    Attributes
    ----------
    state : granpiv.md.State
        Reduced units (σ = ``units.sigma_cm``, c = ``units.c_cm_per_s``).
    box : granpiv.md.Box
        The walls: ``walls_px`` in σ, its corner (x0, y0) at the MD origin.
    units : granpiv.md.Units
    model : granpiv.md.ContactModel
    walls_px : (x0, y0, x1, y1)
        The walls in image px (x right, y up).
    px_per_cm : float
    t_start_s : float
        Time of the initial state on the twin's clock (s from the experiment's t0; < 0).
    fps : float
        Frame rate of the video; the twin is sampled at its frame times.
    moved_sigma : float
        Largest move of the overlap removal, σ.
    dropped : int
        Detections dropped because they lack a velocity (after falling back to the mean
        velocity of their neighbours, none is dropped; kept for the record).
    """

    state: State
    box: Box
    units: Units
    model: ContactModel
    walls_px: tuple[float, float, float, float]
    px_per_cm: float
    t_start_s: float
    fps: float
    moved_sigma: float
    filled_velocities: int = 0
    notes: list = field(default_factory=list)

    @property
    def radius_px(self) -> float:
        return self.units.sigma_cm * self.px_per_cm

    def to_cm(self, positions_sigma) -> np.ndarray:
        """MD positions (σ) → image cm (x right, y up from the image's bottom-left)."""
        x0, y0 = self.walls_px[0] / self.px_per_cm, self.walls_px[1] / self.px_per_cm
        return np.asarray(positions_sigma) * self.units.sigma_cm + np.array([x0, y0])


def _fill_velocities(xy: np.ndarray, v: np.ndarray, k: int = 6) -> tuple[np.ndarray, int]:
    """NaN velocities take the mean of their ``k`` nearest measured neighbours."""
    from scipy.spatial import cKDTree

    bad = ~np.all(np.isfinite(v), axis=1)
    if not bad.any():
        return v, 0
    good = ~bad
    if not good.any():
        raise InputError("no particle velocity could be measured")
    kk = min(k, int(good.sum()))
    _, idx = cKDTree(xy[good]).query(xy[bad], k=kk)
    idx = np.asarray(idx).reshape(int(bad.sum()), kk)
    v = v.copy()
    v[bad] = v[good][idx].mean(axis=1)
    return v, int(bad.sum())


def twin_setup(
    measured: Measured,
    *,
    t0_s: float,
    fps: float,
    walls_px: tuple[float, float, float, float] | None = None,
    model: ContactModel | None = None,
    c_cm_per_s: float = UnitsSettings().c_cm_per_s,
) -> TwinSetup:
    """The MD initial state of an experiment's twin.

    Parameters
    ----------
    measured : Measured
        Particles with velocities (NaN ones take their neighbours' mean).
    t0_s : float
        The experiment's first contact on the video's clock, s.
    fps : float
        The video's frame rate.
    walls_px : (x0, y0, x1, y1), optional
        The plate's walls in px (x right, y up); default the image bounds.
    model : ContactModel, optional
        Default the paper's.
    c_cm_per_s : float
        The velocity unit (the ice's speed of sound; paper 3e5 cm/s).
    """
    if len(measured) == 0:
        raise InputError("no particles to simulate")
    h, w = measured.shape
    x0, y0, x1, y1 = (0.0, 0.0, float(w), float(h)) if walls_px is None else walls_px
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"walls {walls_px} are not a rectangle x0 < x1, y0 < y1")
    s = measured.px_per_cm
    sigma_cm = float(np.median(measured.r_px)) / s
    units = Units(sigma_cm=sigma_cm, c_cm_per_s=float(c_cm_per_s))
    px_sigma = sigma_cm * s
    xy = np.column_stack([measured.x_px - x0, measured.y_px - y0]) / px_sigma
    bw, bh = (x1 - x0) / px_sigma, (y1 - y0) / px_sigma
    box = Box(bw, bh)
    notes = []
    lo, hi = 1.0 + 1e-6, np.array([bw, bh]) - 1.0 - 1e-6
    outside = np.any((xy < lo) | (xy > hi), axis=1)
    if outside.any():
        notes.append(f"{int(outside.sum())} disk(s) within one radius of a wall moved inside it")
        xy = np.clip(xy, lo, hi)
    xy, moved = separate_overlaps(xy)
    xy = np.clip(xy, lo, hi)
    v = np.column_stack([measured.vx_cm_s, measured.vy_cm_s])
    v, filled = _fill_velocities(xy, v)
    if filled:
        notes.append(f"{filled} particle(s) without a measured velocity took their neighbours'")
    state = State(xy, units.velocity_from_cm_per_s(v))
    return TwinSetup(
        state=state,
        box=box,
        units=units,
        model=ContactModel() if model is None else model,
        walls_px=(float(x0), float(y0), float(x1), float(y1)),
        px_per_cm=float(s),
        t_start_s=float(measured.time_s - t0_s),
        fps=float(fps),
        moved_sigma=moved,
        filled_velocities=filled,
        notes=notes,
    )


@dataclass
class TwinRun:
    """The twin's run, sampled at the video's frame times (T samples of N disks).

    Attributes
    ----------
    time : ndarray (T,), s from the experiment's t0
    positions_cm : ndarray (T, N, 2), cm (image frame: x right, y up from bottom-left)
    velocities_cm_s : ndarray (T, N, 2), cm/s
    omega_rad_s : ndarray (T, N), rad/s (counter-clockwise positive)
    E_T, E_R : ndarray (T,), white px (cm/s)² (m = π r_px² per disk, I = ½ m σ²)
    E0 : float
        E_T of the initial (pre-contact) state.
    trajectory : granpiv.md.Trajectory
        The engine's own record (reduced units).
    """

    time: np.ndarray
    positions_cm: np.ndarray
    velocities_cm_s: np.ndarray
    omega_rad_s: np.ndarray
    E_T: np.ndarray
    E_R: np.ndarray
    E0: float
    trajectory: object
    seconds: float

    @property
    def E_T_norm(self) -> np.ndarray:
        return self.E_T / self.E0

    @property
    def E_R_norm(self) -> np.ndarray:
        return self.E_R / self.E0


def run_twin(
    setup: TwinSetup,
    *,
    t_end_s: float,
    threads: int | None = None,
    progress=None,
) -> TwinRun:
    """Run the twin from its measured start to ``t_end_s`` (s from t0), one sample per frame."""
    import time as _time

    from granpiv.md import simulate

    if not t_end_s > setup.t_start_s:
        raise InputError(
            f"the twin's end ({t_end_s:+.4g} s from t0) is not after its start "
            f"({setup.t_start_s:+.4g} s)"
        )
    n_frames = int(math.floor((t_end_s - setup.t_start_s) * setup.fps + 1e-9)) + 1
    dt_md = 1.0 / (setup.fps * setup.units.time_s)
    times_md = np.arange(n_frames, dtype=np.float64) * dt_md
    tic = _time.perf_counter()
    traj = simulate(
        setup.state,
        box=setup.box,
        model=setup.model,
        t_end=float(times_md[-1]),
        snapshot_times=times_md,
        threads=threads,
        progress=progress,
    )
    seconds = _time.perf_counter() - tic
    u = setup.units
    m_px = math.pi * setup.radius_px**2
    c = u.c_cm_per_s
    e_t = traj.E_T * m_px * c * c
    # E_R: ½ I ω² with I = ½ m σ² (cm), ω in rad/s -> engine's ½·½·ω_md² · m_px c²
    e_r = traj.E_R * m_px * c * c
    return TwinRun(
        time=setup.t_start_s + u.time_to_s(traj.time),
        positions_cm=setup.to_cm(traj.positions),
        velocities_cm_s=u.velocity_to_cm_per_s(traj.velocities),
        omega_rad_s=u.omega_to_rad_per_s(traj.omega),
        E_T=e_t,
        E_R=e_r,
        E0=float(e_t[0]),
        trajectory=traj,
        seconds=seconds,
    )


@dataclass
class TwinJamming:
    """Jammed share, fronts and t_jam of a particle run, by analyze's definitions.

    ``t_jam`` is ``t_jam_share`` or ``t_jam_front`` as ``definition`` says (analyze's
    ``[jamming] t_jam``); both are kept, as analyze keeps both.
    """

    share: np.ndarray
    front_left: np.ndarray
    front_right: np.ndarray
    t_jam: float
    v0: float
    u_cm: float
    directions: tuple[float, float]
    t_jam_share: float = float("nan")
    t_jam_front: float = float("nan")
    definition: str = "share"


def particle_windows(x, y, u, mass, grid_x, grid_y, window):
    """Particles as a mass-weighted PIV field: each window holds the particles whose centre
    lies inside it (mass ``mass`` each), with their mass-weighted mean x velocity.

    Parameters
    ----------
    x, y, u : ndarray (N,)
        Centres (cm) and x velocities (cm/s).
    mass : float or ndarray (N,)
    grid_x : ndarray (nx,) ascending, grid_y : ndarray (ny,), cm
        Window centres (as a result's /piv/x, /piv/y).
    window : float
        Window side, cm.

    Returns
    -------
    (u_field, mass_field) : ndarrays (ny, nx); u NaN where a window is empty.
    """
    gx = np.asarray(grid_x, dtype=np.float64)
    gy = np.asarray(grid_y, dtype=np.float64)
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), np.shape(x))
    h = 0.5 * window
    ix = np.abs(x[:, None] - gx[None, :]) < h  # (N, nx), a few True per row
    iy = np.abs(y[:, None] - gy[None, :]) < h  # (N, ny)
    mw = np.einsum("n,ny,nx->yx", m, iy.astype(np.float64), ix.astype(np.float64))
    pw = np.einsum("n,ny,nx->yx", m * u, iy.astype(np.float64), ix.astype(np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        uf = np.where(mw > 0, pw / mw, np.nan)
    return uf, mw


def twin_jamming(
    run: TwinRun,
    *,
    x_contact_cm: float,
    velocity_fraction: float,
    jammed_fraction: float,
    grid_x_cm,
    grid_y_cm,
    window_cm: float,
    definition: str = "share",
    radius_cm: float = 0.0,
) -> TwinJamming:
    """The jamming front of a twin (or any particle run) as ``granpiv analyze`` measures it.

    The particles become a mass-weighted field on the experiment's PIV grid
    (:func:`particle_windows`: equal disks, each in the windows holding its centre), and
    granpiv.analysis.jamming.jamming_state is applied unchanged: the clusters are the
    particles left and right of the contact point at the start, v0 and the centre-of-mass
    velocity are those of the initial state, and the contact plane moves with the centre of
    mass, as in analyze.  t_jam by both of analyze's definitions
    (:func:`granpiv.analysis.jamming.jamming_time` of the share, and
    :func:`granpiv.analysis.jamming.t_jam_front` with each cluster's rear edge -- its
    rearmost particle's edge, ``radius_cm`` beyond its centre -- moving on at the cluster's
    initial velocity, and half a window of tolerance); ``definition`` ("share" or "front",
    analyze's ``[jamming] t_jam``) picks ``t_jam``.
    """
    from granpiv.analysis.jamming import jamming_state, jamming_time, t_jam_front

    if definition not in ("share", "front"):
        raise InputError(f"definition must be 'share' or 'front', got {definition!r}")
    x = run.positions_cm[..., 0]
    y = run.positions_cm[..., 1]
    u = run.velocities_cm_s[..., 0]
    left = x[0] < x_contact_cm
    if left.all() or not left.any():
        raise InputError("the twin's particles are not on both sides of the contact point")
    u_cm = float(u[0].mean())
    mean_l, mean_r = float(u[0, left].mean()), float(u[0, ~left].mean())
    directions = (float(np.sign(mean_l - u_cm) or 1.0), float(np.sign(mean_r - u_cm) or -1.0))
    v0 = float((left.sum() * abs(mean_l - u_cm) + (~left).sum() * abs(mean_r - u_cm)) / x.shape[1])
    gx = np.asarray(grid_x_cm, dtype=np.float64)
    share = np.empty(run.time.size)
    fl = np.empty(run.time.size)
    fr = np.empty(run.time.size)
    for k in range(run.time.size):
        uu, mm = particle_windows(x[k], y[k], u[k], 1.0, gx, grid_y_cm, window_cm)
        st = jamming_state(
            uu,
            mm,
            gx,
            x_contact=x_contact_cm + u_cm * run.time[k],
            directions=directions,
            v0=v0,
            velocity_fraction=velocity_fraction,
            u_cm=u_cm,
        )
        share[k], fl[k], fr[k] = st.share, st.front_left, st.front_right
    t_share = jamming_time(run.time, share, jammed_fraction)
    t0 = float(run.time[0])  # the rear edges at contact (t = 0), extrapolated from the start
    t_front = t_jam_front(
        run.time, fl, fr,
        rear_left=float(x[0, left].min()) - radius_cm - mean_l * t0,
        rear_right=float(x[0, ~left].max()) + radius_cm - mean_r * t0,
        u_left=mean_l, u_right=mean_r, tolerance=0.5 * window_cm,
    ).t_jam  # fmt: skip
    t_jam = t_front if definition == "front" else t_share
    return TwinJamming(share, fl, fr, t_jam, v0, u_cm, directions, t_share, t_front, definition)


# --------------------------------------------------------------------------- configuration


def md_schema() -> dict:
    """The ``[md]`` keys of a twin config and their defaults (the paper's model and c, from
    :data:`granpiv.simconfig.SCHEMA`, their one home)."""
    from granpiv.simconfig import SCHEMA

    return {**SCHEMA["model"], "c_cm_per_s": SCHEMA["units"]["c_cm_per_s"]}


def md_settings(section: dict | None) -> tuple[ContactModel, float]:
    """(ContactModel, c in cm/s) from a config's ``[md]`` table (checked; unknown keys fail)."""
    from granpiv.config import merge
    from granpiv.errors import ConfigError, GranpivError

    cfg = merge(md_schema(), dict(section or {}), prefix="md.")
    c = cfg.pop("c_cm_per_s")
    if not c > 0:
        raise ConfigError(f"config key 'md.c_cm_per_s' must be > 0, got {c!r}")
    try:
        return ContactModel(**cfg), float(c)
    except GranpivError as exc:
        raise ConfigError(f"[md]: {exc}") from None


def walls_from_roi(roi_cfg: dict | None, shape: tuple[int, int]) -> tuple[float, ...]:
    """The twin's walls (x0, y0, x1, y1) px: the ROI's bounding box, else the image bounds."""
    h, w = shape
    roi_cfg = roi_cfg or {}
    if roi_cfg.get("rectangle"):
        x0, y0, x1, y1 = (float(v) for v in roi_cfg["rectangle"])
        return (max(min(x0, x1), 0.0), max(min(y0, y1), 0.0),
                min(max(x0, x1), float(w)), min(max(y0, y1), float(h)))  # fmt: skip
    if roi_cfg.get("circle"):
        x, y, r = (float(v) for v in roi_cfg["circle"])
        return (max(x - r, 0.0), max(y - r, 0.0), min(x + r, float(w)), min(y + r, float(h)))
    if roi_cfg.get("polygon"):
        p = np.asarray(roi_cfg["polygon"], dtype=np.float64)
        return (max(p[:, 0].min(), 0.0), max(p[:, 1].min(), 0.0),
                min(p[:, 0].max(), float(w)), min(p[:, 1].max(), float(h)))  # fmt: skip
    return (0.0, 0.0, float(w), float(h))


# --------------------------------------------------------------------------- the twin file

TWIN_KIND = "granpiv.twin"
_TWIN_UNITS = {
    "time": "s",
    "E_T": "white px cm^2/s^2",
    "E_R": "white px cm^2/s^2",
    "E_T_norm": "1",
    "E_R_norm": "1",
    "jammed_share": "1",
    "front_left": "cm",
    "front_right": "cm",
    "positions_cm": "cm",
    "velocities_cm_s": "cm/s",
    "omega_rad_s": "rad/s",
}


def write_twin(
    tmp_path,
    run: TwinRun,
    jam: TwinJamming,
    setup: TwinSetup,
    measured: Measured,
    *,
    experiment: dict | None = None,
    attrs: dict | None = None,
) -> None:
    """Write a twin file to ``tmp_path`` (inside :func:`granpiv.io.safe.atomic_output`).

    Layout: ``/twin`` (time in s from the experiment's t0, E_T, E_R, E_T_norm, E_R_norm,
    jammed_share, front_left, front_right, and the trajectory positions_cm (T, N, 2),
    velocities_cm_s, omega_rad_s; attributes t_jam, E0, sigma_cm, c_cm_per_s, model, walls),
    ``/particles`` (the measured start, granpiv.io.particles columns) and ``/experiment``
    (the analyze result's curves it is compared with: time, E_T_norm, jammed_share,
    front_left, front_right; attribute t_jam).
    """
    import json

    import h5py

    from granpiv._version import __version__

    data = {
        "time": run.time,
        "E_T": run.E_T,
        "E_R": run.E_R,
        "E_T_norm": run.E_T_norm,
        "E_R_norm": run.E_R_norm,
        "jammed_share": jam.share,
        "front_left": jam.front_left,
        "front_right": jam.front_right,
        "positions_cm": run.positions_cm,
        "velocities_cm_s": run.velocities_cm_s,
        "omega_rad_s": run.omega_rad_s,
    }
    with h5py.File(tmp_path, "w") as f:
        f.attrs["kind"] = TWIN_KIND
        f.attrs["granpiv_version"] = __version__
        for k, v in (attrs or {}).items():
            f.attrs[k] = v if isinstance(v, int | float | str) else json.dumps(v)
        g = f.create_group("twin")
        for k, a in data.items():
            a = np.asarray(a)
            big = a.ndim >= 2
            d = g.create_dataset(
                k, data=a, compression="gzip" if big else None,
                chunks=(1, *a.shape[1:]) if big else None,
            )  # fmt: skip
            d.attrs["units"] = _TWIN_UNITS[k]
        g.attrs.update(
            {
                "time_origin": "the experiment's t0 (first contact), as /energy/time of its result",
                "t_jam": jam.t_jam,
                "t_jam_units": "s",
                "t_jam_definition": jam.definition,
                "t_jam_share": jam.t_jam_share,
                "t_jam_front": jam.t_jam_front,
                "E0": run.E0,
                "E0_note": "E_T of the measured (pre-contact) initial state",
                "v0": jam.v0,
                "u_cm": jam.u_cm,
                "sigma_cm": setup.units.sigma_cm,
                "c_cm_per_s": setup.units.c_cm_per_s,
                "model": json.dumps(setup.model.to_dict()),
                "walls_px": np.asarray(setup.walls_px),
                "px_per_cm": setup.px_per_cm,
                "fps": setup.fps,
                "t_start": setup.t_start_s,
                "moved_sigma": setup.moved_sigma,
                "dt_md": float(run.trajectory.dt),
                "run_seconds": run.seconds,
                "notes": json.dumps(setup.notes),
            }
        )
        p = f.create_group("particles")
        cols = {
            "x_cm": measured.x_cm, "y_cm": measured.y_cm, "r_cm": measured.r_cm,
            "x_px": measured.x_px, "y_px": measured.y_px, "score": measured.score,
            "vx_cm_s": measured.vx_cm_s, "vy_cm_s": measured.vy_cm_s,
        }  # fmt: skip
        for k, a in cols.items():
            p.create_dataset(k, data=np.asarray(a, dtype=np.float64))
        p.create_dataset("n_linked", data=measured.n_linked)
        p.attrs.update({"frame": measured.frame, "time_s": measured.time_s,
                        "velocities": measured.method})  # fmt: skip
        if experiment:
            e = f.create_group("experiment")
            for k in ("time", "E_T_norm", "jammed_share", "front_left", "front_right"):
                if k in experiment:
                    e.create_dataset(k, data=np.asarray(experiment[k], dtype=np.float64))
            for k in ("t_jam", "t_jam_share", "t_jam_front"):
                e.attrs[k] = float(experiment.get(k, np.nan))
            e.attrs["t_jam_definition"] = str(experiment.get("t_jam_definition", "share"))
            e.attrs["t0"] = float(experiment.get("t0", np.nan))


def read_twin(path) -> dict:
    """The curves of a twin file (no trajectory): ``twin``, ``experiment`` dicts with attrs."""
    from pathlib import Path

    import h5py

    from granpiv.errors import FormatError

    p = Path(path)
    if not p.exists():
        raise InputError(f"twin file not found: {p}")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise FormatError(f"{p} is not an HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("kind") != TWIN_KIND:
            raise FormatError(f"{p} is not a granpiv twin file")
        tw = {k: f["twin"][k][()] for k in f["twin"] if f["twin"][k].ndim == 1}
        tw["attrs"] = dict(f["twin"].attrs)
        ex = {}
        if "experiment" in f:
            ex = {k: f["experiment"][k][()] for k in f["experiment"]}
            ex["attrs"] = dict(f["experiment"].attrs)
        root = dict(f.attrs)
        n = int(f["particles"]["x_cm"].shape[0])
    return {"twin": tw, "experiment": ex, "attrs": root, "n_particles": n}


def comparison(data: dict) -> dict:
    """Numbers comparing a twin with its experiment (from :func:`read_twin`).

    Keys: ``t_jam_twin``, ``t_jam_experiment`` (s), ``rms_E`` and ``max_E`` (|Δ E_T/E0| of
    the twin against the experiment at the experiment's pair times in [0, 2 t_jam]; NaN
    without an experiment), ``E_at_tjam_twin``, ``E_at_tjam_experiment``, ``E_end_twin``,
    ``E_end_experiment``.
    """
    tw, ex = data["twin"], data["experiment"]
    nan = float("nan")
    out = {
        "t_jam_twin": float(tw["attrs"]["t_jam"]),
        "t_jam_experiment": float(ex["attrs"]["t_jam"]) if ex else nan,
        "E_end_twin": float(tw["E_T_norm"][-1]),
    }
    out["rms_E"] = out["max_E"] = out["E_at_tjam_twin"] = out["E_at_tjam_experiment"] = nan
    out["E_end_experiment"] = nan
    if not ex or "E_T_norm" not in ex:
        return out
    te, ee = ex["time"], ex["E_T_norm"]
    tj = out["t_jam_experiment"]
    out["E_end_experiment"] = float(ee[-1])
    sel = (te >= 0) & (te <= tw["time"][-1])
    if np.isfinite(tj):
        sel &= te <= 2 * tj
        out["E_at_tjam_experiment"] = float(np.interp(tj, te, ee))
        out["E_at_tjam_twin"] = float(np.interp(tj, tw["time"], tw["E_T_norm"]))
    if sel.any():
        d = np.interp(te[sel], tw["time"], tw["E_T_norm"]) - ee[sel]
        out["rms_E"] = float(np.sqrt(np.mean(d * d)))
        out["max_E"] = float(np.max(np.abs(d)))
    return out

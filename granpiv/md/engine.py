"""Time integration: :func:`simulate` and the :class:`Trajectory` it returns.

The integrator is velocity Verlet with rotation on a fixed grid of steps ``t_k = k dt``.
Snapshots land *exactly* at the requested times: a snapshot at ``t_k < t_s < t_{k+1}`` is a
separate probe step of length ``t_s − t_k`` taken from the state at ``t_k``; the main
trajectory is never altered, so the same run gives bit-identical states whatever snapshots
(or progress callbacks) are asked for.  Only the snapshots are kept in memory.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from granpiv.errors import InputError, deferred_interrupts
from granpiv.md.model import INERTIA, Box, ContactModel, State, auto_dt

#: Verlet-list skin (σ): the list holds pairs closer than 2 + skin and is rebuilt when some
#: disk has moved more than skin/2 since the last build.  The automatic skin aims at a
#: rebuild every REBUILD_STEPS steps at the initial top speed, within [SKIN_MIN, SKIN_MAX]:
#: a thin skin keeps the φ0 = 0.71 lattice (spacing 2.26) out of the list until disks
#: actually approach, which halves the cost of a step there.
SKIN = 0.4
SKIN_MIN = 0.1
SKIN_MAX = 0.5
REBUILD_STEPS = 100

#: A block of steps between two returns to Python holds about this many particle-steps
#: (progress callbacks are called once per block).
BLOCK_PARTICLE_STEPS = 4_000_000

#: Snapshots closer than this fraction of dt to a grid time are taken at that grid time.
GRID_SNAP_TOL = 1e-9

#: Default number of snapshots when none are requested (evenly spaced, 0 and t_end included).
DEFAULT_SNAPSHOTS = 101

#: Below this many disks a step is too short to share between threads (a barrier per step
#: costs more than it saves, badly so on a loaded machine): ``threads=None`` then means 1.
PARALLEL_MIN_N = 2000

#: Upper bound on kept snapshot data (float64 values) before the caller must stream.
MAX_KEPT_VALUES = 2_000_000_000 // 8


@dataclass
class Trajectory:
    """Snapshots of a run (reduced units).

    Attributes
    ----------
    time : ndarray of shape (T,), σ/c
    positions : ndarray of shape (T, N, 2), σ
    velocities : ndarray of shape (T, N, 2), c
    omega : ndarray of shape (T, N), c/σ (counter-clockwise positive)
    E_T, E_R : ndarray of shape (T,)
        Translational ½ Σ m|v|² and rotational ½ Σ I ω² kinetic energy, in m c².
    contacts : ndarray of shape (T,), int
        Number of touching pairs (r < 2).
    model, box, dt, steps
        What produced it: the contact model, the box (None: no walls), the time step and
        the number of grid steps taken.
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    omega: np.ndarray
    E_T: np.ndarray
    E_R: np.ndarray
    contacts: np.ndarray
    model: ContactModel
    box: Box | None
    dt: float
    steps: int = 0

    def __len__(self) -> int:
        return len(self.time)

    def state(self, k: int) -> State:
        """Snapshot ``k`` as a :class:`State` (e.g. to continue a run)."""
        return State(self.positions[k], self.velocities[k], self.omega[k])

    def select(self, mask) -> Trajectory:
        """The snapshots picked by ``mask`` (boolean (T,) or indices), as a new Trajectory.

        ``model``, ``box``, ``dt`` and ``steps`` are kept (they describe the run).
        """
        m = np.asarray(mask)
        if m.dtype == bool and m.shape != self.time.shape:
            raise InputError(f"mask of shape {m.shape} for {len(self.time)} snapshots")
        keep = len(self.positions) == len(self.time)
        return Trajectory(
            time=self.time[m], positions=self.positions[m] if keep else self.positions,
            velocities=self.velocities[m] if keep else self.velocities,
            omega=self.omega[m] if keep else self.omega, E_T=self.E_T[m], E_R=self.E_R[m],
            contacts=self.contacts[m], model=self.model, box=self.box, dt=self.dt,
            steps=self.steps,
        )  # fmt: skip


@dataclass(frozen=True)
class Snapshot:
    """One snapshot, as passed to an ``on_snapshot`` callback (arrays are copies)."""

    index: int
    time: float
    positions: np.ndarray
    velocities: np.ndarray
    omega: np.ndarray
    E_T: float
    E_R: float
    contacts: int


@contextmanager
def _numba_threads(threads: int | None):
    import numba

    if threads is None:
        yield numba.get_num_threads()
        return
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise InputError(f"threads must be a whole number ≥ 1, got {threads!r}")
    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        yield threads
    finally:
        numba.set_num_threads(old)


def _box_args(box: Box | None) -> tuple:
    if box is None:
        return (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return (
        True,
        float(box.width),
        float(box.height),
        float(box.ramp_width),
        float(box.ramp_accel),
        float(box.tilt[0]),
        float(box.tilt[1]),
    )


def _model_args(model: ContactModel) -> tuple:
    return (float(model.A), float(model.beta), float(model.mu), bool(model.clip_attractive))


def _check_inside(state: State, box: Box | None) -> None:
    if box is None:
        return
    x = state.positions
    bad = (x[:, 0] < 1) | (x[:, 0] > box.width - 1) | (x[:, 1] < 1) | (x[:, 1] > box.height - 1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{int(bad.sum())} disk(s) outside the box [1, {box.width - 1}] × [1, {box.height - 1}]"
            f" (centres must stay one radius from the walls); first: #{i} at {x[i].tolist()}"
        )


def auto_skin(state: State, dt: float) -> float:
    """The default Verlet skin (σ): a rebuild every ~REBUILD_STEPS steps at the top speed."""
    vmax = float(np.sqrt((state.velocities**2).sum(axis=1).max()))
    return min(max(2.0 * REBUILD_STEPS * vmax * dt, SKIN_MIN), SKIN_MAX)


def contact_forces(
    state: State, model: ContactModel | None = None, *, box: Box | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Forces and torques on every disk at one instant (Verlet-list kernel).

    Parameters
    ----------
    state : State
        Positions (σ), velocities (c) and angular velocities (c/σ) of N disks.
    model : ContactModel, optional
        Default: the paper's model.
    box : Box, optional
        Adds the ramp and tilt accelerations (walls themselves act by reflection, not force).

    Returns
    -------
    forces : ndarray of shape (N, 2), m c²/σ
    torques : ndarray of shape (N,), m c²
    contacts : int
        Number of touching pairs.
    """
    from granpiv.md import _kernels as K

    model = ContactModel() if model is None else model
    lists = K.build_neighbours(state.positions, 2.0 + SKIN)
    f, tq, nc = K.compute_forces(
        state.positions, state.velocities, state.omega, *lists,
        *_model_args(model), *_box_args(box),
    )  # fmt: skip
    return f, tq, int(nc)


def elastic_energy(positions: np.ndarray) -> float:
    """Total Hertz potential energy Σ_pairs (2/5)(ξ/2)^{5/2} of disks at ``positions`` (N, 2)."""
    from granpiv.md import _kernels as K

    x = np.ascontiguousarray(positions, dtype=np.float64)
    start, idx = K.build_neighbours(x, 2.0)[:2]
    i = np.repeat(np.arange(len(x)), np.diff(start))
    d = x[i] - x[idx]
    xi = 2.0 - np.hypot(d[:, 0], d[:, 1])
    return 0.5 * float(np.sum(0.4 * (np.clip(xi, 0.0, None) / 2.0) ** 2.5))


def _snapshot_times(snapshot_times, t_end: float) -> np.ndarray:
    if snapshot_times is None:
        return np.linspace(0.0, t_end, DEFAULT_SNAPSHOTS)
    ts = np.asarray(snapshot_times, dtype=np.float64).ravel()
    if ts.size == 0:
        raise InputError("snapshot_times is empty")
    if not np.all(np.isfinite(ts)):
        raise InputError("snapshot_times contains NaN or infinite values")
    if np.any(np.diff(ts) < 0):
        raise InputError("snapshot_times must be non-decreasing")
    if ts[0] < 0 or ts[-1] > t_end * (1 + 1e-12):
        raise InputError(f"snapshot_times must lie in [0, t_end = {t_end}]")
    return np.minimum(ts, t_end)


def simulate(
    state: State,
    *,
    box: Box | None = None,
    model: ContactModel | None = None,
    t_end: float | None = None,
    dt: float | None = None,
    snapshot_times=None,
    threads: int | None = None,
    progress: Callable[[float, float, int], None] | None = None,
    on_snapshot: Callable[[Snapshot], None] | None = None,
    keep_snapshots: bool = True,
    skin: float | None = None,
) -> Trajectory:
    """Integrate N disks from ``state`` (taken at t = 0) until ``t_end``.

    Parameters
    ----------
    state : State
        Initial positions (σ), velocities (c), angular velocities (c/σ).
    box : Box, optional
        Walls (specular), ramps and tilt.  None: unbounded, no external force.
    model : ContactModel, optional
        Pair forces; default the paper's ``ContactModel()``.
    t_end : float, optional
        End time, σ/c.  Default: the last of ``snapshot_times`` (one of the two is needed).
    dt : float, optional
        Time step (σ/c).  Default :func:`granpiv.md.model.auto_dt`: ``t_c/50`` at the
        initial fastest relative speed (bounded by twice the fastest disk).
    snapshot_times : array_like of shape (T,), optional
        Non-decreasing times in ``[0, t_end]`` at which to record the state; each lands
        exactly (see the module docstring).  Default: 101 evenly spaced times.
    threads : int, optional
        Numba threads for this call (results do not depend on it).  Default: all of numba's
        threads, or 1 below :data:`PARALLEL_MIN_N` disks.
    progress : callable, optional
        ``progress(t, t_end, steps)`` after each block of steps; the engine never prints.
    on_snapshot : callable, optional
        Called with each :class:`Snapshot` as it is taken (e.g. to stream it to a file).
    keep_snapshots : bool
        When False, ``positions``, ``velocities`` and ``omega`` of the returned trajectory are
        empty (shape (0, N, ...)): memory stays O(N) and snapshots go to ``on_snapshot`` only.
    skin : float, optional
        Verlet-list skin, σ.  Default: automatic (:data:`REBUILD_STEPS`); it changes only the
        speed, never the result beyond round-off in the order of summation.

    Returns
    -------
    Trajectory
    """
    from granpiv.md import _kernels as K

    if not isinstance(state, State):
        raise InputError("state must be a granpiv.md.State")
    model = ContactModel() if model is None else model
    if t_end is None:
        if snapshot_times is None:
            raise InputError("give t_end or snapshot_times")
        ts_given = np.asarray(snapshot_times, dtype=np.float64).ravel()
        t_end = float(ts_given.max()) if ts_given.size else 0.0
    if not (isinstance(t_end, int | float) and math.isfinite(t_end) and t_end >= 0):
        raise InputError(f"t_end must be a finite number ≥ 0, got {t_end!r}")
    _check_inside(state, box)
    if dt is None:
        dt = auto_dt(state, model, box)
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a finite number > 0, got {dt!r}")
    dt = float(dt)
    if skin is None:
        skin = auto_skin(state, dt)
    if not (isinstance(skin, int | float) and 0 < skin < 10):
        raise InputError(f"skin must be a number in (0, 10), got {skin!r}")
    ts = _snapshot_times(snapshot_times, float(t_end))
    n = state.n
    T = ts.size
    if keep_snapshots and T * n * 5 > MAX_KEPT_VALUES:
        raise InputError(
            f"{T} snapshots of {n} disks would need {T * n * 40 / 1e9:.1f} GB: "
            "stream them with on_snapshot and keep_snapshots=False"
        )
    margs = _model_args(model)
    bargs = _box_args(box)

    x = state.positions.copy()
    v = state.velocities.copy()
    w = state.omega.copy()
    xb = np.empty_like(x)
    vp = np.empty_like(v)
    vpb = np.empty_like(v)
    wp = np.empty_like(w)
    wpb = np.empty_like(w)
    xref = x.copy()

    kept = T if keep_snapshots else 0
    out_x = np.empty((kept, n, 2))
    out_v = np.empty((kept, n, 2))
    out_w = np.empty((kept, n))
    E_T = np.empty(T)
    E_R = np.empty(T)
    contacts = np.empty(T, dtype=np.int64)

    def record(k, t, xs, vs, ws, nc):
        et = 0.5 * float(np.sum(vs * vs))
        er = 0.5 * INERTIA * float(np.sum(ws * ws))
        E_T[k], E_R[k], contacts[k] = et, er, nc
        if keep_snapshots:
            out_x[k], out_v[k], out_w[k] = xs, vs, ws
        if on_snapshot is not None:
            on_snapshot(Snapshot(k, float(t), xs.copy(), vs.copy(), ws.copy(), et, er, int(nc)))

    if threads is None and n < PARALLEL_MIN_N:
        threads = 1
    with _numba_threads(threads):
        lists = K.build_neighbours(x, 2.0 + skin)
        f, tq, nc = K.compute_forces(x, v, w, *lists, *margs, *bargs)
        step = 0
        block = max(1, BLOCK_PARTICLE_STEPS // n)
        for k, t_s in enumerate(ts):
            k_s = int(math.floor(t_s / dt))
            frac = t_s / dt - k_s
            if frac > 1 - GRID_SNAP_TOL:
                k_s += 1
                frac = 0.0
            while step < k_s:
                m = min(block, k_s - step)
                with deferred_interrupts():  # Ctrl-C: raised cleanly after the block
                    x, xb, vp, vpb, wp, wpb, *lists, _, nc = K.run_block(
                        m, dt, x, xb, v, vp, vpb, w, wp, wpb, f, tq, xref, *lists, skin,
                        *margs, *bargs,
                    )  # fmt: skip
                step += m
                if progress is not None:
                    progress(step * dt, float(t_end), step)
            h = t_s - step * dt
            if h > GRID_SNAP_TOL * dt:
                xs, vs, ws, ncs = K.probe(h, x, v, w, f, tq, xref, *lists, skin, *margs, *bargs)
                record(k, t_s, xs, vs, ws, ncs)
            else:
                record(k, t_s, x, v, w, nc)
    return Trajectory(
        time=ts.copy(),
        positions=out_x,
        velocities=out_v,
        omega=out_w,
        E_T=E_T,
        E_R=E_R,
        contacts=contacts,
        model=model,
        box=box,
        dt=dt,
        steps=step,
    )


def particle_steps_per_second(n: int, steps: int, seconds: float) -> float:
    """Throughput helper for progress displays and benchmarks."""
    return n * steps / max(seconds, 1e-12)

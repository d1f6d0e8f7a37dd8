"""One synthetic experiment of the figures: simulate, film, analyse — three separate steps.

* :func:`simulate_experiment`: the paper's experiment geometry run by the MD engine, sampled at
  the camera's frame times and every millisecond around contact; the exact contact instant
  (:func:`granpiv.synth.truth.first_contact`) and the state at it are added as one more sample.
* :func:`film_experiment`: the frames rendered to a .cine with its truth file.
* :func:`analyse_experiment`: ``granpiv analyze -c paper`` of that video — exactly the
  settings of ``granpiv/configs/paper.toml`` (:func:`analysis_config`).

:func:`simulation_record` turns the MD run into the small arrays the figures draw (the
"direct simulation"), with the collision truth of :func:`granpiv.synth.truth.collision_truth`.
:func:`run_experiment` chains the steps through the cache (:mod:`granpiv.figures.cache`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time as _time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from granpiv.errors import InputError
from granpiv.figures import cache as C
from granpiv.figures.paper_data import ExperimentSpec, md_progress

LogFn = Callable[[str], None]

#: The packaged analysis settings the experiments are analysed with (``-c paper``).
ANALYSIS_CONFIG = "paper"
#: Spacing of the extra MD samples around contact, s.
DENSE_STEP_S = 1e-3
#: The sample just before the contact instant lies this long before it, s.
PRE_CONTACT_S = 1e-5
#: Files of a finished experiment folder.
OUTPUTS = ("video.cine", "truth.h5", "result.h5", "sim.npz")


def _quiet(_msg: str) -> None:
    return None


@dataclasses.dataclass
class SimulatedExperiment:
    """An MD run of the experiment geometry (reduced MD units unless stated).

    Attributes
    ----------
    traj : granpiv.md.Trajectory
        Snapshots at the frame times, every DENSE_STEP_S around contact, and at the contact
        instant (sorted by time).
    is_frame : ndarray (T,), bool
        Snapshots that are video frames.
    t_contact : float, σ/c
        Exact instant of the first contact between the clusters.
    k_contact : int
        Index of the contact-instant snapshot in ``traj``.
    k_before : int
        Index of the last regular (frame or 1 ms) sample before contact.
    contact_gap : float, σ
        Edge gap of the closest left–right pair at ``t_contact`` (0 up to round-off: the
        check that the instant is right).
    units, camera, box_sigma, n_left, md_seconds
    """

    traj: object
    is_frame: np.ndarray
    t_contact: float
    k_contact: int
    k_before: int
    contact_gap: float
    units: object
    camera: object
    box_sigma: float
    n_left: int
    md_seconds: float


def _initial_state(spec: ExperimentSpec, seed: int):
    from granpiv.md import Units
    from granpiv.md.clusters import two_cluster_collision

    units = Units(sigma_cm=spec.sigma_cm, c_cm_per_s=spec.c_cm_s)
    W = float(units.length_from_cm(spec.box_cm))
    v0 = float(units.velocity_from_cm_per_s(spec.v0_cm_s))
    rng = np.random.default_rng(seed)
    state = two_cluster_collision(
        spec.n_per_cluster, spec.phi0, v0, gap=float(units.length_from_cm(spec.gap_cm)),
        shape="ellipse", aspect=spec.aspect, disorder=spec.disorder, rng=rng,
        center=(W / 2, W / 2),
    )  # fmt: skip
    n = spec.n_per_cluster
    x = state.positions
    if spec.v_gradient:
        # depth behind each cluster's leading edge, 0 (front) .. 1 (rear): the rear is faster
        for sl, lead in ((slice(0, n), np.max), (slice(n, 2 * n), np.min)):
            xs = x[sl, 0]
            depth = np.abs(lead(xs) - xs) / max(np.ptp(xs), 1e-12)
            state.velocities[sl, 0] *= 1.0 + spec.v_gradient * (depth - depth.mean())
    if spec.y_offset_cm:
        dy = 0.5 * float(units.length_from_cm(spec.y_offset_cm))
        x[:n, 1] -= dy
        x[n:, 1] += dy
    if spec.v_noise > 0:
        state.velocities += rng.normal(0.0, spec.v_noise * v0, state.velocities.shape)
    return state, units, W, v0


def _insert(traj, k: int, snaps):
    """``traj`` with the snapshots ``snaps`` (granpiv.md.Snapshot) inserted after index k."""
    from granpiv.md import Trajectory

    def cat(name, f):
        a = getattr(traj, name)
        return np.concatenate([a[: k + 1], np.stack([f(s) for s in snaps]), a[k + 1 :]])

    return Trajectory(
        time=cat("time", lambda s: s.time), positions=cat("positions", lambda s: s.positions),
        velocities=cat("velocities", lambda s: s.velocities),
        omega=cat("omega", lambda s: s.omega), E_T=cat("E_T", lambda s: s.E_T),
        E_R=cat("E_R", lambda s: s.E_R), contacts=cat("contacts", lambda s: s.contacts),
        model=traj.model, box=traj.box, dt=traj.dt, steps=traj.steps,
    )  # fmt: skip


#: The contact instant is refined until the closest left–right edge gap is this small (σ).
CONTACT_GAP_TOL = 1e-10
#: Refinement steps at most (straight-line updates, bisection when a step overshoots).
CONTACT_MAX_STEPS = 60


def _refine_contact(traj, k: int, s: float, box, n: int) -> float:
    """Delay (σ/c) after snapshot ``k`` at which the clusters touch, from the first guess
    ``s``: the run is continued from snapshot k to the guess; a positive gap there gives a
    new straight-line guess from that state (the leading disks' velocities can change
    before contact when a cluster's own disks collide), an overlap halves the bracket."""
    from granpiv.md import simulate
    from granpiv.synth.truth import ballistic_contact_delay, inter_cluster_gap

    lo, hi = 0.0, float(traj.time[k + 1] - traj.time[k])
    for _ in range(CONTACT_MAX_STEPS):
        if s <= 0:
            return 0.0
        run = simulate(traj.state(k), box=box, t_end=s, snapshot_times=[s], threads=1,
                       dt=traj.dt)  # fmt: skip
        g = inter_cluster_gap(run.positions[0], n, 2.0)
        if abs(g) <= CONTACT_GAP_TOL:
            return s
        if g > 0:
            lo = s
            s = min(s + ballistic_contact_delay(run.positions[0], run.velocities[0], n, 2.0), hi)
            if s <= lo:  # no progress in floating point: as close as it gets
                return lo
        else:
            hi = s
            s = 0.5 * (lo + hi)
    raise InputError(f"the contact instant after snapshot {k} did not converge")


def simulate_experiment(
    spec: ExperimentSpec, seed: int, *, log: LogFn = _quiet
) -> SimulatedExperiment:
    """Run the MD of one experiment and pin its contact instant exactly.

    The coarse samples (frames, 1 ms) can miss the first contacts: two leading disks at the
    paper's stiffness touch for ~20 µs.  The first contact is found by straight-line flight
    from the samples (:func:`granpiv.synth.truth.first_contact`); the run is then continued
    from the last sample before it to the instant itself, and that state is inserted.
    """
    from granpiv.md import Box, simulate
    from granpiv.synth import Camera
    from granpiv.synth.truth import first_contact, inter_cluster_gap

    state, units, W, v0 = _initial_state(spec, seed)
    n = spec.n_per_cluster
    camera = Camera.centered_on(
        W, W, width=spec.image_px, height=spec.image_px, px_per_cm=spec.px_per_cm, fps=spec.fps,
        sigma_cm=spec.sigma_cm,
    )  # fmt: skip
    t_nom = float(units.length_from_cm(spec.gap_cm)) / (2 * v0)
    n_frames = int(math.ceil((units.time_s * t_nom + spec.duration_s) * spec.fps)) + 1
    t_frames = camera.md_snapshot_times(n_frames, units)
    t_dense = np.arange(
        0.5 * t_nom,
        min(t_frames[-1], t_nom + float(units.time_from_s(spec.dense_s))),
        float(units.time_from_s(DENSE_STEP_S)),
    )
    all_t = np.union1d(t_frames, t_dense)
    box = Box(W, W)
    t0 = _time.perf_counter()
    traj = simulate(
        state, box=box, t_end=float(all_t[-1]), snapshot_times=all_t, threads=1,
        progress=md_progress(f"experiment seed {seed} MD", log, state.n),
    )  # fmt: skip
    k, t_c = first_contact(traj.time, traj.positions, traj.velocities, n, 2.0)
    # continue from sample k to just before and exactly at the contact instant
    from granpiv.md import Snapshot

    s = _refine_contact(traj, k, t_c - float(traj.time[k]), box, n)
    t_c = float(traj.time[k]) + s
    snaps = []
    if s > 0:
        pre = max(0.0, s - float(units.time_from_s(PRE_CONTACT_S)))
        times = np.array([pre, s]) if 0 < pre < s else np.array([s])
        fine = simulate(traj.state(k), box=box, t_end=s, snapshot_times=times, threads=1,
                        dt=traj.dt)  # fmt: skip
        snaps = [
            Snapshot(0, float(traj.time[k] + fine.time[j]), fine.positions[j],
                     fine.velocities[j], fine.omega[j], float(fine.E_T[j]), float(fine.E_R[j]),
                     int(fine.contacts[j]))
            for j in range(len(fine.time))
        ]  # fmt: skip
    full = _insert(traj, k, snaps) if snaps else traj
    is_frame = np.isin(full.time, t_frames)
    k_c = k + len(snaps)
    md_seconds = _time.perf_counter() - t0
    log(f"experiment seed {seed}: MD {traj.steps} steps (dt = {traj.dt:.3g}) in {md_seconds:.1f} s")
    return SimulatedExperiment(
        traj=full, is_frame=is_frame, t_contact=float(t_c), k_contact=int(k_c), k_before=k,
        contact_gap=float(inter_cluster_gap(full.positions[k_c], n, 2.0)), units=units,
        camera=camera, box_sigma=W, n_left=n, md_seconds=md_seconds,
    )  # fmt: skip


def film_experiment(
    sim: SimulatedExperiment, folder: str | Path, *, realism: str, seed: int, log: LogFn = _quiet
) -> tuple[Path, Path]:
    """Render the frames of ``sim`` to ``folder/video.cine`` and ``folder/truth.h5``."""
    from granpiv.synth import make_video

    folder = Path(folder)
    video, truth = folder / "video.cine", folder / "truth.h5"
    for p in (video, truth):
        p.unlink(missing_ok=True)  # a stale item of this cache folder (its key was dropped)
    t = _time.perf_counter()
    make_video(
        sim.traj.select(sim.is_frame), sim.camera, video, realism=realism, truth_path=truth,
        units=sim.units, seed=seed,
        truth_attrs={"description": f"granpiv figures: synthetic experiment, seed {seed}"},
    )  # fmt: skip
    log(f"experiment seed {seed}: rendered {int(sim.is_frame.sum())} frames in "
        f"{_time.perf_counter() - t:.1f} s")  # fmt: skip
    return video, truth


def analysis_config(spec: ExperimentSpec) -> tuple[dict, str]:
    """``load_config("paper")``: the one set of settings the experiments are analysed with.

    The synthetic camera must be the one the paper config describes (its ``[scale]``);
    a spec with another camera is refused rather than analysed with altered settings.
    """
    from importlib.resources import files

    from granpiv.pipeline import load_config

    # the packaged file itself: a bare "paper" would read ./paper if the working folder had one
    cfg, text = load_config(Path(str(files("granpiv.configs") / f"{ANALYSIS_CONFIG}.toml")))
    sc = cfg["scale"]
    if not (
        math.isclose(float(sc["px_per_cm"]), spec.px_per_cm)
        and math.isclose(float(sc["fps"]), spec.fps)
    ):
        raise InputError(
            f"the experiments' camera ({spec.px_per_cm} px/cm, {spec.fps} frames/s) is not the "
            f"paper config's ({sc['px_per_cm']} px/cm, {sc['fps']} frames/s)"
        )
    return cfg, text


def analyse_experiment(
    video: str | Path,
    result: str | Path,
    *,
    spec: ExperimentSpec,
    jobs: int = 1,
    label: str = "experiment",
    log: LogFn = _quiet,
) -> Path:
    """``granpiv analyze -c paper VIDEO -o RESULT`` (the result records its settings)."""
    from granpiv.pipeline import analyze_video

    cfg, text = analysis_config(spec)
    result = Path(result)
    result.unlink(missing_ok=True)
    t = _time.perf_counter()
    last = [t]

    def progress(done: int, total: int) -> None:
        now = _time.perf_counter()
        if now - last[0] > 10.0 or done >= total:
            last[0] = now
            log(f"{label}: PIV {done}/{total} pairs")

    analyze_video(video, out=result, config=cfg, config_text=text, jobs=jobs,
                  progress=progress, command=f"granpiv figures ({label})")  # fmt: skip
    log(f"{label}: analysed in {_time.perf_counter() - t:.1f} s")
    return result


def _truth(sim: SimulatedExperiment, spec: ExperimentSpec):
    """(positions cm, velocities cm/s, :class:`granpiv.synth.truth.CollisionTruth`)."""
    from granpiv.synth.truth import collision_truth

    u, tr, kc = sim.units, sim.traj, sim.k_contact
    pos = u.length_to_cm(tr.positions)
    vel = u.velocity_to_cm_per_s(tr.velocities)
    truth = collision_truth(
        u.time_to_s(tr.time), pos, vel, n_left=sim.n_left, radius=spec.sigma_cm,
        t_contact=float(u.time_to_s(sim.t_contact)), contact_positions=pos[kc],
        contact_velocities=vel[kc],
    )  # fmt: skip
    return pos, vel, truth


def md_record(spec: ExperimentSpec, seed: int, *, log: LogFn = _quiet) -> dict:
    """The MD of one experiment without film or PIV: its collision truth (s, t = 0 at the
    exact contact): ``time``, ``E_T_norm`` (E0 at the contact instant), ``t_jam``,
    ``t_jam_front``, ``n_disks``, ``md_seconds``."""
    sim = simulate_experiment(spec, seed, log=log)
    _, _, truth = _truth(sim, spec)
    return {
        "time": truth.time, "E_T_norm": truth.E_T / truth.E0,
        "t_jam": np.float64(truth.t_jam), "t_jam_front": np.float64(truth.t_jam_front),
        "n_disks": np.int64(2 * spec.n_per_cluster), "md_seconds": np.float64(sim.md_seconds),
    }  # fmt: skip


def simulation_record(sim: SimulatedExperiment, video: str | Path, spec: ExperimentSpec) -> dict:
    """The small arrays the figures draw of a simulated experiment (cm, s, t = 0 at contact).

    ``E_T``, ``E_R`` per unit disk mass (cm²/s²); ``E0`` = E_T at the contact instant;
    ``jammed_share``, ``t_jam`` (share) and ``t_jam_front`` (front) from
    :func:`granpiv.synth.truth.collision_truth`; ``E_T_norm_md_start``: E_T/E0 of the last
    coarse sample before contact (1 unless energy was lost before the instant called t = 0);
    snapshots and velocities for Figs. 3 and 8.
    """
    from granpiv.io import open_frames
    from granpiv.md.model import INERTIA

    u, tr, cam = sim.units, sim.traj, sim.camera
    pos, vel, truth = _truth(sim, spec)
    om = u.omega_to_rad_per_s(tr.omega)
    t = truth.time
    E_R = 0.5 * INERTIA * spec.sigma_cm**2 * np.sum(om**2, axis=1)
    is_frame = sim.is_frame
    frame_t = t[is_frame]
    want = [-0.1, 0.15, min(1.0, 0.25 * frame_t[-1]), frame_t[-1]]
    snap_idx = np.array([int(np.argmin(np.abs(frame_t - w))) for w in want])
    fidx = np.flatnonzero(is_frame)[snap_idx]
    with open_frames(video) as src:
        images = np.stack([src.read(int(i)) for i in snap_idx])
    pre = np.flatnonzero(is_frame & (t < 0))
    d_idx = [int(pre[-1])] + [
        int(np.flatnonzero(is_frame)[np.argmin(np.abs(frame_t - w))]) for w in (0.5, 9.0)
    ]
    ext = np.array([-cam.origin_px[0], cam.width - cam.origin_px[0], -cam.origin_px[1],
                    cam.height - cam.origin_px[1]]) / cam.px_per_cm  # fmt: skip
    return {
        "time": t, "is_frame": is_frame, "E_T": truth.E_T, "E_R": E_R,
        "E0": np.float64(truth.E0), "jammed_share": truth.share, "t_jam": np.float64(truth.t_jam),
        "t_jam_front": np.float64(truth.t_jam_front), "front_left": truth.front_left,
        "front_right": truth.front_right, "rear_left": np.float64(truth.rear_left),
        "rear_right": np.float64(truth.rear_right), "x_contact": np.float64(truth.x_contact),
        "E_T_norm_md_start": np.float64(truth.E_T[sim.k_before] / truth.E0),
        "contact_gap_sigma": np.float64(sim.contact_gap), "v0": np.float64(truth.v0),
        "t_contact_video": np.float64(u.time_to_s(sim.t_contact)),
        "snap_time": t[fidx], "snap_positions": pos[fidx], "snap_omega": om[fidx],
        "snap_images": images, "image_extent_cm": ext, "box_cm": np.float64(spec.box_cm),
        "dist_time": t[d_idx], "dist_velocities": vel[d_idx],
        "md_seconds": np.float64(sim.md_seconds), "md_steps": np.int64(tr.steps),
    }  # fmt: skip


def experiment_key(spec: ExperimentSpec, seed: int) -> dict:
    """What an experiment folder depends on: the spec, the seed and the analysis settings."""
    cfg, _ = analysis_config(spec)
    # the other seeds of the spec do not change this one: studies share the figures' folders
    return {"spec": dataclasses.replace(spec, seeds=()), "seed": seed, "analysis": cfg}


def run_experiment(
    spec: ExperimentSpec, seed: int, folder: str | Path, *, piv_jobs: int = 1, log: LogFn = _quiet
) -> Path:
    """Simulate, film and analyse one experiment into ``folder`` (skipped when cached).

    ``folder`` then holds ``video.cine``, ``truth.h5``, ``result.h5`` (as ``granpiv analyze
    -c paper`` writes it) and ``sim.npz`` (:func:`simulation_record`).
    """
    key = experiment_key(spec, seed)
    label = f"experiment seed {seed}"
    if C.folder_is_current(folder, key, OUTPUTS):
        log(f"{label}: cached in {folder}")
        return Path(folder)
    folder = C.begin_folder(folder)
    sim = simulate_experiment(spec, seed, log=log)
    video, _ = film_experiment(sim, folder, realism=spec.realism, seed=seed, log=log)
    analyse_experiment(video, folder / "result.h5", spec=spec, jobs=piv_jobs, label=label,
                       log=log)  # fmt: skip
    rec = simulation_record(sim, video, spec)
    tmp = folder / "sim.partial.npz"
    np.savez_compressed(tmp, **rec)
    os.replace(tmp, folder / "sim.npz")
    C.finish_folder(folder, key)
    return folder


def _worker(args) -> str:
    spec, seed, folder, log = args
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    return str(run_experiment(spec, seed, folder, log=log))


def experiments(
    spec: ExperimentSpec, cache_dir: str | Path, *, jobs: int = 1, log: LogFn = _quiet
) -> list[dict]:
    """Run (or read back) every seed's experiment; return their data for the figures.

    Runs are spread over ``jobs`` processes (each runs its MD, rendering and PIV on one core);
    ``log`` must then be picklable (a module-level function).

    Returns
    -------
    list of dict, one per seed
        ``result``: the analysis (:class:`granpiv.analysis.results.Results`); ``config``:
        the effective settings it ran with; ``sim``: :func:`simulation_record`; ``folder``.
    """
    cache_dir = Path(cache_dir)
    folders = [cache_dir / f"experiment-{k + 1}" for k in range(len(spec.seeds))]
    tasks = [(spec, seed, str(f), log) for seed, f in zip(spec.seeds, folders, strict=True)]
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing

        # spawn, not fork: the parent may already run numba's OpenMP threads (fork-unsafe)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=ctx) as pool:
            list(pool.map(_worker, tasks))
    else:
        for t in tasks:
            _worker(t)
    return [load_experiment(f) for f in folders]


def load_experiment(folder: str | Path) -> dict:
    """The figure data of one finished experiment folder (see :func:`experiments`)."""

    from granpiv.analysis.results import read_result

    folder = Path(folder)
    res = read_result(folder / "result.h5")
    with np.load(folder / "sim.npz", allow_pickle=False) as z:
        sim = {k: z[k] for k in z.files}
    return {"result": res, "config": res.config, "sim": sim, "folder": folder, "synthetic": True}


def load_result(path: str | Path) -> dict:
    """One of the user's analysed videos (``granpiv analyze`` result) as a figure experiment.

    Returns the dict of :func:`load_experiment` with ``sim`` None (no direct simulation),
    ``synthetic`` False and ``name`` the file's stem.
    """
    from granpiv.analysis.results import read_result

    p = Path(path)
    try:
        res = read_result(p)
    except (KeyError, ValueError) as exc:
        raise InputError(f"{p}: not a complete granpiv result ({exc})") from None
    if res.config is None:
        raise InputError(
            f"{p}: the result does not record its effective settings (written by an older "
            "granpiv): analyse the video again"
        )
    return {"result": res, "config": res.config, "sim": None, "folder": p.parent,
            "synthetic": False, "name": p.stem}  # fmt: skip

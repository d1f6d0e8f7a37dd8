"""The data behind the paper's figures: MD runs, synthetic "experiments" and their PIV analysis.

Nothing here imports matplotlib (the plots are in :mod:`granpiv.figures.paper`), so every
number a figure shows can be computed and tested without a display.

Three kinds of data (the paper's Results):

* **Binary collisions** (Fig. 2): 15 two-disk MD collisions at the paper's units (σ = 0.8 cm,
  c = 3e5 cm/s), relative speeds 30–80 cm/s, random impact parameters, random lab-frame drift
  and small initial spins; momentum and angular momentum of the pair before and after.
* **Experiments** (Figs. 3, 4, 5, 6a, 7, 8): the paper's experiment geometry simulated by the
  MD engine (two clusters of ≈ 80 disks at ±50 cm/s on a 61 cm plate with specular walls),
  one run per seed.  Each run is rendered to a .cine in ``paper`` realism and analysed by
  :func:`granpiv.pipeline.analyze_video` exactly as a user would analyse a real video: that
  result is the "experiment".  The same run's MD state is the "simulation".
* **Ellipse runs** (Fig. 6b): two elliptical clusters of 5000 disks each, φ0 = 0.71,
  v0 = 1.6e-4 c, aspect ratios 5/2, 1 and 2/5, from contact until the jamming front has swept
  them; Σ(t) and the jammed share at log-spaced times.

Expensive results are cached in a folder (``cache_dir``): a rerun with the same parameters
reads them back instead of recomputing (a ``spec.json`` beside each item records what made
it; a different spec recomputes).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time as _time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from granpiv.errors import InputError

LogFn = Callable[[str], None]

#: A disk is "jammed" when its velocity along its cluster's original motion is below this
#: fraction of v0 (the pipeline's ``[jamming] velocity_fraction`` default).
VELOCITY_FRACTION = 0.5
#: t_jam is when this share of the clusters' mass is jammed (``[jamming] jammed_fraction``).
JAMMED_FRACTION = 0.95
#: Fit range of the Σ exponent, in τ = t / t_jam (the pipeline's ``[jamming] fit_tau``).
FIT_TAU = (0.2, 0.8)
#: An earlier range, before the front nears the rear of the clusters, resolved only by the MD's
#: dense (1 ms) samples of the simulations.
FIT_TAU_EARLY = (0.02, 0.2)
#: Moment of inertia of a disk over m σ².
INERTIA = 0.5

#: The analysis settings of ``granpiv/configs/paper.toml`` (what a user analysing the paper's videos
#: would pass with ``-c paper``); the scale is set from the camera.
PAPER_ANALYSIS = {
    "binarize": {"method": "otsu", "fill_holes": True, "min_area": 20},
    "piv": {"window": 32, "step": 16, "max_displacement": 10.0},
    "jamming": {"velocity_fraction": VELOCITY_FRACTION, "jammed_fraction": JAMMED_FRACTION},
}


def _quiet(_msg: str) -> None:
    return None


# =========================================================================== specs


@dataclasses.dataclass(frozen=True)
class BinarySpec:
    """Binary collisions (Fig. 2).

    Attributes
    ----------
    n : int
        Number of collisions (paper: 15).
    speed_cm_s : (float, float)
        Range of the relative speed, cm/s (paper: 30–80).
    drift_cm_s : float
        Largest speed of the pair's centre of mass in the lab, cm/s.
    spin_rad_s : float
        Initial spins uniform in ±spin_rad_s.
    sigma_cm, c_cm_s : float
        MD units (paper: 0.8 cm, 3e5 cm/s).
    seed : int
    """

    n: int = 15
    speed_cm_s: tuple[float, float] = (30.0, 80.0)
    drift_cm_s: float = 20.0
    spin_rad_s: float = 3.0
    sigma_cm: float = 0.8
    c_cm_s: float = 3.0e5
    seed: int = 2013


@dataclasses.dataclass(frozen=True)
class ExperimentSpec:
    """The paper's experiment geometry, simulated, filmed and analysed.

    Attributes
    ----------
    n_per_cluster : int
        Disks per cluster (paper: ≈ 50–100).
    phi0 : float
        Area fraction inside each cluster.  The paper's clusters were close-packed in their
        retainers but loosened while sliding down the ramps; 0.72 gives a jamming front that
        takes ≈ 17 frames to cross (0.80 crosses in ≈ 12 and Σ(τ) saturates by τ ≈ 0.2).
    aspect : float
        Cluster shape: an ellipse with b/a = aspect (< 1: elongated along the motion, as the
        paper's clusters were after sliding down the ramps).
    disorder : float
        Lattice disorder, see :func:`granpiv.md.clusters.cluster`.
    v0_cm_s : float
        Speed of each cluster, cm/s (paper: ≈ 50).
    v_noise : float
        Relative spread (sd) of each disk's initial velocity components (the paper's
        "residual velocity in the y direction").
    box_cm : float
        Side of the square plate, cm (paper: 61).
    gap_cm : float
        Edge-to-edge gap between the clusters at the start, cm.
    duration_s : float
        Filmed time after first contact, s (paper: the distributions at 9.0 s).
    image_px : int
        Side of the square frames, px (the plate is 762 px at 12.5 px/cm).
    px_per_cm, fps : float
        Camera (paper: 12.5 px/cm, 100 frames/s).
    sigma_cm, c_cm_s : float
        MD units (paper: 0.8 cm, 3e5 cm/s).
    seeds : tuple of int
        One experiment per seed (paper: four).
    realism : str
        Rendering preset (``paper``: the difficulties of the real videos).
    dense_s : float
        After contact, the MD energies are also sampled every millisecond for this long
        (Σ of the simulations at a finer resolution than the video's frames).
    """

    n_per_cluster: int = 80
    phi0: float = 0.72
    aspect: float = 0.75
    disorder: float = 0.3
    v0_cm_s: float = 50.0
    v_noise: float = 0.03
    box_cm: float = 61.0
    gap_cm: float = 10.0
    duration_s: float = 10.0
    image_px: int = 800
    px_per_cm: float = 12.5
    fps: float = 100.0
    sigma_cm: float = 0.8
    c_cm_s: float = 3.0e5
    seeds: tuple[int, ...] = (1, 2, 3, 4)
    realism: str = "paper"
    dense_s: float = 0.4


@dataclasses.dataclass(frozen=True)
class EllipseSpec:
    """The three elliptical-cluster collisions (Fig. 6b), reduced MD units.

    Attributes
    ----------
    n_per_cluster : int
        Paper: 5000.
    phi0, v0 : float
        Paper: 0.71 and 1.6e-4 c.
    aspects : tuple of float
        b/a (across over along the motion); paper: 5/2, 1, 2/5 (a = 52.7, 83.7, 131.8).
    disorder : float
        Lattice disorder (breaks the perfect lattice's coherent rows).
    gap : float
        Initial edge-to-edge gap, σ.
    t_end_factor : float
        Run until this multiple of the predicted sweep time
        ``2 a (φ_J − φ0) / (φ_J v0)`` after contact.
    n_snapshots : int
        Log-spaced snapshots after contact.
    seed : int
    """

    n_per_cluster: int = 5000
    phi0: float = 0.71
    v0: float = 1.6e-4
    aspects: tuple[float, ...] = (2.5, 1.0, 0.4)
    disorder: float = 1.0
    gap: float = 0.5
    t_end_factor: float = 1.6
    n_snapshots: int = 160
    seed: int = 5


@dataclasses.dataclass(frozen=True)
class FigureSpecs:
    """All the sizes of one ``granpiv figures`` run."""

    binary: BinarySpec = BinarySpec()
    experiment: ExperimentSpec = ExperimentSpec()
    ellipse: EllipseSpec = EllipseSpec()


#: The paper's sizes.
PAPER_SPECS = FigureSpecs()

#: Scaled down so the whole set runs in about a minute: small clusters, a small plate, short
#: videos; for the experiments a ten times softer material (c = 3e4 cm/s, so ten times fewer
#: MD steps per second of video); for the ellipses 200 disks per cluster at v0 = 1e-3.
QUICK_SPECS = FigureSpecs(
    binary=BinarySpec(),
    experiment=ExperimentSpec(
        n_per_cluster=24,
        box_cm=32.0,
        image_px=416,
        gap_cm=6.0,
        duration_s=1.2,
        c_cm_s=3.0e4,
        dense_s=0.3,
    ),
    ellipse=EllipseSpec(n_per_cluster=200, v0=1.0e-3, n_snapshots=80, t_end_factor=3.0),
)


def spec_json(spec) -> str:
    """Canonical JSON of a spec (the cache key)."""
    return json.dumps(dataclasses.asdict(spec), sort_keys=True)


# =========================================================================== small helpers


def _save_npz(path: Path, data: dict, spec) -> None:
    tmp = path.with_name(path.name + ".partial.npz")
    np.savez_compressed(tmp, _spec=np.array(spec_json(spec)), **data)
    os.replace(tmp, path)


def _load_npz(path: Path, spec) -> dict | None:
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["_spec"]) != spec_json(spec):
                return None
            return {k: z[k] for k in z.files if k != "_spec"}
    except (OSError, ValueError, KeyError):
        return None


def _md_progress(label: str, log: LogFn, n: int, every_s: float = 10.0):
    t_start = _time.perf_counter()
    last = [t_start]

    def cb(t: float, t_end: float, steps: int) -> None:
        now = _time.perf_counter()
        if now - last[0] < every_s and t < t_end:
            return
        last[0] = now
        el = now - t_start
        frac = t / t_end if t_end > 0 else 1.0
        eta = el * (1 - frac) / frac if frac > 0 else float("inf")
        log(
            f"{label}: {100 * frac:5.1f} %  {steps} steps  "
            f"{n * steps / max(el, 1e-9) / 1e6:.1f} M particle-steps/s  ETA {eta:.0f} s"
        )

    return cb


def jammed_share_particles(u: np.ndarray, directions: np.ndarray, v0: float) -> np.ndarray:
    """Share of disks whose velocity along their cluster's original motion is < ½ v0.

    Parameters
    ----------
    u : ndarray of shape (T, N)
        x velocities (any unit).
    directions : ndarray of shape (N,)
        +1 for disks of the cluster that moved toward +x, −1 for the other.
    v0 : float
        Initial cluster speed (same unit as ``u``).

    Returns
    -------
    ndarray of shape (T,)
        Jammed share (all disks weigh the same).
    """
    along = np.asarray(u, dtype=np.float64) * np.asarray(directions, dtype=np.float64)
    return np.mean(along < VELOCITY_FRACTION * v0, axis=-1)


# =========================================================================== binary collisions


def binary_collisions(spec: BinarySpec = BinarySpec()) -> dict:
    """Simulate ``spec.n`` free two-disk collisions and measure p and L before and after.

    Returns
    -------
    dict of arrays
        ``p_initial``, ``p_final`` (n, 2): total momentum of the pair, m·cm/s (m = one disk's
        mass); ``L_initial``, ``L_final`` (n,): total angular momentum (orbital about the lab
        origin + spin), m·cm²/s; ``speed`` (n,) relative speed, cm/s; ``impact`` (n,) impact
        parameter over the contact distance 2σ; ``energy_ratio`` (n,) E_final/E_initial
        (translation + rotation); ``example_*``: positions (k, 2, 2) cm, velocities (k, 2, 2)
        cm/s, angles (k, 2) rad and times (k,) s of the first collision, for the image panel.
    """
    from granpiv.md import ContactModel, State, Units, simulate

    units = Units(sigma_cm=spec.sigma_cm, c_cm_per_s=spec.c_cm_s)
    rng = np.random.default_rng(spec.seed)
    model = ContactModel()
    n = int(spec.n)
    out = {
        k: np.zeros(s)
        for k, s in (
            ("p_initial", (n, 2)),
            ("p_final", (n, 2)),
            ("L_initial", n),
            ("L_final", n),
            ("speed", n),
            ("impact", n),
            ("energy_ratio", n),
            ("contacts_final", n),
        )
    }
    sig = spec.sigma_cm
    I_cm2 = INERTIA * sig**2  # per unit mass, cm²

    def momenta(x_cm, v, w):
        p = v.sum(axis=0)
        L = float(np.sum(x_cm[:, 0] * v[:, 1] - x_cm[:, 1] * v[:, 0]) + np.sum(I_cm2 * w))
        e = 0.5 * float(np.sum(v * v)) + 0.5 * I_cm2 * float(np.sum(w * w))
        return p, L, e

    for k in range(n):
        g = rng.uniform(*spec.speed_cm_s)
        b = rng.uniform(-0.85, 0.85)  # fraction of the contact distance 2σ
        th = rng.uniform(0, 2 * np.pi)
        drift = (
            spec.drift_cm_s
            * np.sqrt(rng.random())
            * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
        )
        spins = rng.uniform(-spec.spin_rad_s, spec.spin_rad_s, 2)
        e_g = np.array([np.cos(th), np.sin(th)])
        e_b = np.array([-e_g[1], e_g[0]])
        d = 2.0 + 0.5  # start 0.5 σ further apart than contact, along the motion
        rel = d * e_g + 2.0 * b * e_b  # x2 - x1, σ
        # disk 2 moves toward disk 1: relative velocity -g e_g
        v_cm = np.array([drift + 0.5 * g * e_g, drift - 0.5 * g * e_g])  # cm/s
        x_sig = np.array([-0.5 * rel, 0.5 * rel]) + 0.0
        v_md = units.velocity_from_cm_per_s(v_cm)
        w_md = spins * units.time_s
        state = State(x_sig, v_md, w_md)
        g_md = float(units.velocity_from_cm_per_s(g))
        approach = (d - 2.0 * math.sqrt(1.0 - b * b)) / g_md
        from granpiv.md import contact_time

        t_end = approach + 8.0 * contact_time(g_md * math.sqrt(1 - b * b)) + 2.0 / g_md
        times = np.linspace(0.0, t_end, 9)
        traj = simulate(state, model=model, t_end=t_end, snapshot_times=times, threads=1)
        x0 = units.length_to_cm(traj.positions[0])
        x1 = units.length_to_cm(traj.positions[-1])
        v0_ = units.velocity_to_cm_per_s(traj.velocities[0])
        v1_ = units.velocity_to_cm_per_s(traj.velocities[-1])
        w0 = units.omega_to_rad_per_s(traj.omega[0])
        w1 = units.omega_to_rad_per_s(traj.omega[-1])
        p0, L0, e0 = momenta(x0, v0_, w0)
        p1, L1, e1 = momenta(x1, v1_, w1)
        out["p_initial"][k], out["p_final"][k] = p0, p1
        out["L_initial"][k], out["L_final"][k] = L0, L1
        out["speed"][k], out["impact"][k] = g, b
        out["energy_ratio"][k] = e1 / e0
        out["contacts_final"][k] = traj.contacts[-1]
        if k == 0:
            ts = units.time_to_s(traj.time)
            w_all = units.omega_to_rad_per_s(traj.omega)
            ang = np.concatenate(
                [
                    np.zeros((1, 2)),
                    np.cumsum(0.5 * (w_all[1:] + w_all[:-1]) * np.diff(ts)[:, None], 0),
                ]
            )
            pick = np.array([0, 3, 5, 8])
            out["example_positions"] = units.length_to_cm(traj.positions[pick])
            out["example_velocities"] = units.velocity_to_cm_per_s(traj.velocities[pick])
            out["example_angles"] = ang[pick]
            out["example_times"] = ts[pick]
    return out


# =========================================================================== experiments


def _experiment_state(spec: ExperimentSpec, seed: int):
    from granpiv.md import Units
    from granpiv.md.clusters import two_cluster_collision

    units = Units(sigma_cm=spec.sigma_cm, c_cm_per_s=spec.c_cm_s)
    W = float(units.length_from_cm(spec.box_cm))
    v0 = float(units.velocity_from_cm_per_s(spec.v0_cm_s))
    rng = np.random.default_rng(seed)
    state = two_cluster_collision(
        spec.n_per_cluster,
        spec.phi0,
        v0,
        gap=float(units.length_from_cm(spec.gap_cm)),
        shape="ellipse",
        aspect=spec.aspect,
        disorder=spec.disorder,
        rng=rng,
        center=(W / 2, W / 2),
    )
    if spec.v_noise > 0:
        state.velocities += rng.normal(0.0, spec.v_noise * v0, state.velocities.shape)
    return state, units, W, v0


def _inter_cluster_min_distance(positions: np.ndarray, n: int) -> np.ndarray:
    """Smallest left–right centre distance (σ) at each snapshot; (T, 2n, 2) -> (T,)."""
    from scipy.spatial import cKDTree

    out = np.empty(positions.shape[0])
    for k, x in enumerate(positions):
        d, _ = cKDTree(x[n:]).query(x[:n], k=1)
        out[k] = d.min()
    return out


def run_experiment(
    spec: ExperimentSpec,
    seed: int,
    folder: str | Path,
    *,
    piv_jobs: int = 1,
    analysis_overrides: dict | None = None,
    verbose: bool = True,
) -> Path:
    """One synthetic experiment: MD → .cine (+ truth) → ``analyze_video`` → result.

    Writes into ``folder``: ``video.cine``, ``truth.h5``, ``result.h5`` (the analysis, as
    ``granpiv analyze`` writes it) and ``sim.npz`` (the simulation's own energies, Σ, t_jam,
    snapshots and velocities, from the MD state).  Skips the work when ``folder`` already
    holds the outputs of the same spec and seed.  Returns ``folder``.
    """
    from granpiv.md import Box, simulate
    from granpiv.pipeline import analyze_video, load_config
    from granpiv.synth import Camera, make_video

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    log = _stderr_log if verbose else _quiet
    label = f"experiment seed {seed}"
    key = {"spec": dataclasses.asdict(spec), "seed": seed, "analysis": analysis_overrides}
    key_txt = json.dumps(key, sort_keys=True)
    stamp = folder / "spec.json"
    if (
        stamp.exists()
        and stamp.read_text() == key_txt
        and (folder / "result.h5").exists()
        and (folder / "sim.npz").exists()
    ):
        log(f"{label}: cached in {folder}")
        return folder
    stamp.unlink(missing_ok=True)

    state, units, W, v0 = _experiment_state(spec, seed)
    n = spec.n_per_cluster
    camera = Camera.centered_on(
        W, W, width=spec.image_px, height=spec.image_px, px_per_cm=spec.px_per_cm, fps=spec.fps,
        sigma_cm=spec.sigma_cm,
    )  # fmt: skip
    gap = float(units.length_from_cm(spec.gap_cm))
    t_contact_nom = gap / (2 * v0)  # MD units
    n_frames = int(math.ceil((units.time_s * t_contact_nom + spec.duration_s) * spec.fps)) + 1
    t_frames = camera.md_snapshot_times(n_frames, units)
    dense_step = float(units.time_from_s(1e-3))
    t_dense = np.arange(
        max(0.0, t_contact_nom - 0.5 * t_contact_nom),
        min(t_frames[-1], t_contact_nom + float(units.time_from_s(spec.dense_s))),
        dense_step,
    )
    all_t = np.union1d(t_frames, t_dense)
    is_frame = np.isin(all_t, t_frames)
    t_md0 = _time.perf_counter()
    traj = simulate(
        state,
        box=Box(W, W),
        t_end=float(all_t[-1]),
        snapshot_times=all_t,
        threads=1,
        progress=_md_progress(f"{label} MD", log, state.n),
    )
    md_seconds = _time.perf_counter() - t_md0
    log(f"{label}: MD {traj.steps} steps (dt = {traj.dt:.3g}) in {md_seconds:.1f} s")

    # --- the simulation's own measurements (reduced units -> cm, s)
    dmin = _inter_cluster_min_distance(traj.positions, n)
    touching = np.flatnonzero(dmin < 2.0)
    if touching.size == 0:
        raise InputError(f"{label}: the clusters never touched (gap too wide or run too short)")
    k_c = int(touching[0])
    if k_c == 0:
        raise InputError(f"{label}: the clusters touch at the start")
    # first contact between the two snapshots around it (linear in the gap)
    d_a, d_b = dmin[k_c - 1] - 2.0, dmin[k_c] - 2.0
    t_c = traj.time[k_c - 1] + (traj.time[k_c] - traj.time[k_c - 1]) * d_a / (d_a - d_b)
    t_s = units.time_to_s(traj.time - t_c)
    vel = units.velocity_to_cm_per_s(traj.velocities)
    om = units.omega_to_rad_per_s(traj.omega)
    E_T = 0.5 * np.sum(vel**2, axis=(1, 2))  # per unit disk mass, cm²/s²
    E_R = 0.5 * INERTIA * spec.sigma_cm**2 * np.sum(om**2, axis=1)
    E0 = float(E_T[k_c - 1])
    directions = np.where(np.arange(2 * n) < n, 1.0, -1.0)
    v0_meas = float(np.mean(vel[k_c - 1, :, 0] * directions))
    share = jammed_share_particles(vel[:, :, 0], directions, v0_meas)
    from granpiv.analysis.jamming import jamming_time

    t_jam = jamming_time(t_s, share, JAMMED_FRACTION)

    # --- film it and analyse the film as a user would
    frames_traj = SimpleNamespace(
        time=traj.time[is_frame],
        positions=traj.positions[is_frame],
        velocities=traj.velocities[is_frame],
        omega=traj.omega[is_frame],
    )
    video = folder / "video.cine"
    truth = folder / "truth.h5"
    for p in (video, truth):
        p.unlink(missing_ok=True)
    t_r = _time.perf_counter()
    make_video(
        frames_traj,
        camera,
        video,
        realism=spec.realism,
        truth_path=truth,
        units=units,
        seed=seed,
        truth_attrs={"description": f"granpiv figures: synthetic experiment, seed {seed}"},
    )
    log(f"{label}: rendered {n_frames} frames in {_time.perf_counter() - t_r:.1f} s")
    overrides = json.loads(json.dumps(PAPER_ANALYSIS))
    overrides.setdefault("scale", {}).update(px_per_cm=spec.px_per_cm, fps=spec.fps)
    for sec, vals in (analysis_overrides or {}).items():
        overrides.setdefault(sec, {}).update(vals)
    cfg, _ = load_config(None, overrides=overrides)

    t_a = _time.perf_counter()
    last = [t_a]

    def piv_progress(done: int, total: int) -> None:
        now = _time.perf_counter()
        if now - last[0] > 10.0 or done >= total:
            last[0] = now
            log(f"{label}: PIV {done}/{total} pairs")

    result = folder / "result.h5"
    result.unlink(missing_ok=True)
    analyze_video(
        video,
        out=result,
        config=cfg,
        config_text=json.dumps(overrides),
        jobs=piv_jobs,
        progress=piv_progress,
        command=f"granpiv figures (experiment seed {seed})",
    )
    log(f"{label}: analysed in {_time.perf_counter() - t_a:.1f} s")

    # --- small arrays for the figures
    frame_t = t_s[is_frame]
    want3 = [-0.1, 0.15, min(1.0, 0.25 * frame_t[-1]), frame_t[-1]]
    snap_idx = np.array([int(np.argmin(np.abs(frame_t - w))) for w in want3])
    fidx = np.flatnonzero(is_frame)[snap_idx]
    from granpiv.io import open_frames

    with open_frames(video) as src:
        images = np.stack([src.read(int(i)) for i in snap_idx])
    dist_want = [-np.inf, 0.5, 9.0]
    pre = np.flatnonzero(is_frame & (t_s < 0))
    d_idx = [int(pre[-1])] + [
        int(np.flatnonzero(is_frame)[np.argmin(np.abs(frame_t - w))]) for w in dist_want[1:]
    ]
    sim = {
        "time": t_s,
        "is_frame": is_frame,
        "E_T": E_T,
        "E_R": E_R,
        "E0": np.float64(E0),
        "jammed_share": share,
        "t_jam": np.float64(t_jam),
        "v0": np.float64(v0_meas),
        "t_contact_video": np.float64(units.time_to_s(t_c)),
        "snap_time": t_s[fidx],
        "snap_positions": units.length_to_cm(traj.positions[fidx]),
        "snap_omega": om[fidx],
        "snap_images": images,
        "image_extent_cm": np.array(
            [
                -camera.origin_px[0] / camera.px_per_cm,
                (camera.width - camera.origin_px[0]) / camera.px_per_cm,
                -camera.origin_px[1] / camera.px_per_cm,
                (camera.height - camera.origin_px[1]) / camera.px_per_cm,
            ]
        ),
        "box_cm": np.float64(spec.box_cm),
        "dist_time": t_s[d_idx],
        "dist_velocities": vel[d_idx],
        "md_seconds": np.float64(md_seconds),
        "md_steps": np.int64(traj.steps),
    }
    np.savez_compressed(folder / "sim.npz", **sim)
    stamp.write_text(key_txt)
    return folder


def _stderr_log(msg: str) -> None:
    print(f"granpiv figures: {msg}", file=sys.stderr, flush=True)


def _run_experiment_worker(args) -> str:
    spec, seed, folder, overrides, verbose = args
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    return str(run_experiment(spec, seed, folder, analysis_overrides=overrides, verbose=verbose))


def experiments(
    spec: ExperimentSpec,
    cache_dir: str | Path,
    *,
    jobs: int = 1,
    analysis_overrides: dict | None = None,
    verbose: bool = True,
) -> list[dict]:
    """Run (or read back) every seed's experiment; return their data for the figures.

    Runs are spread over ``jobs`` processes (each runs its MD, rendering and PIV on one core).

    Returns
    -------
    list of dict, one per seed
        ``result``: :func:`granpiv.io.results.read_plot_data` of the analysis plus the PIV
        energy series; ``sim``: the arrays of ``sim.npz`` (see :func:`run_experiment`).
    """
    cache_dir = Path(cache_dir)
    folders = [cache_dir / f"experiment-{k + 1}" for k in range(len(spec.seeds))]
    tasks = [
        (spec, seed, str(f), analysis_overrides, verbose)
        for seed, f in zip(spec.seeds, folders, strict=True)
    ]
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing

        # spawn, not fork: the parent may already run numba's OpenMP threads (fork-unsafe)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=ctx) as pool:
            list(pool.map(_run_experiment_worker, tasks))
    else:
        for t in tasks:
            _run_experiment_worker(t)
    return [load_experiment(f) for f in folders]


def load_experiment(folder: str | Path) -> dict:
    """The figure data of one finished experiment folder (see :func:`experiments`)."""
    from granpiv.io.results import open_result, read_plot_data

    folder = Path(folder)
    with open_result(folder / "result.h5") as f:
        res = read_plot_data(f)
    with np.load(folder / "sim.npz", allow_pickle=False) as z:
        sim = {k: z[k] for k in z.files}
    return {"result": res, "sim": sim, "folder": folder}


# =========================================================================== ellipse runs


def ellipse_run(
    spec: EllipseSpec, aspect: float, *, threads: int | None = None, log: LogFn = _quiet
) -> dict:
    """One head-on collision of two elliptical clusters; Σ(t) and the jammed share.

    Returns
    -------
    dict of arrays
        ``time`` (T,) σ/c from first contact; ``sigma`` (T,) = 1 − E_T/E0; ``E_R`` (T,) / E0;
        ``jammed_share`` (T,); ``t_jam`` σ/c; ``a``, ``b`` nominal semi-axes (σ); ``phi0``;
        ``v0``; ``initial_positions`` (2n, 2) σ; ``steps``, ``seconds``, ``dt``.
    """
    from granpiv.analysis.jamming import PHI_J, jamming_time
    from granpiv.md import simulate
    from granpiv.md.clusters import semi_axes, two_cluster_collision

    n = spec.n_per_cluster
    rng = np.random.default_rng(spec.seed)
    state = two_cluster_collision(
        n, spec.phi0, spec.v0, gap=spec.gap, shape="ellipse", aspect=aspect,
        disorder=spec.disorder, rng=rng,
    )  # fmt: skip
    a, b = semi_axes(n, spec.phi0, "ellipse", aspect)
    t_contact = spec.gap / (2 * spec.v0)
    t_sweep = 2 * a * (PHI_J - spec.phi0) / (PHI_J * spec.v0)
    t_end = t_contact + spec.t_end_factor * t_sweep
    after = np.geomspace(1e-3 * t_sweep, spec.t_end_factor * t_sweep, spec.n_snapshots)
    times = np.concatenate([[0.0, 0.999 * t_contact], t_contact + after])
    times[-1] = min(times[-1], t_end)
    directions = np.where(np.arange(2 * n) < n, 1.0, -1.0)
    share = np.zeros(times.size)

    def on_snap(s) -> None:
        share[s.index] = float(
            np.mean(s.velocities[:, 0] * directions < VELOCITY_FRACTION * spec.v0)
        )

    t0 = _time.perf_counter()
    traj = simulate(
        state,
        t_end=t_end,
        snapshot_times=times,
        threads=threads,
        keep_snapshots=False,
        on_snapshot=on_snap,
        progress=_md_progress(f"ellipse b/a = {aspect:g} MD", log, state.n),
    )
    seconds = _time.perf_counter() - t0
    E0 = float(traj.E_T[1])
    t = traj.time[2:] - t_contact
    sh = share[2:]
    return {
        "time": t,
        "sigma": 1.0 - traj.E_T[2:] / E0,
        "E_R": traj.E_R[2:] / E0,
        "jammed_share": sh,
        "t_jam": np.float64(jamming_time(t, sh, JAMMED_FRACTION)),
        "t_sweep": np.float64(t_sweep),
        "a": np.float64(a),
        "b": np.float64(b),
        "phi0": np.float64(spec.phi0),
        "v0": np.float64(spec.v0),
        "aspect": np.float64(aspect),
        "initial_positions": state.positions.astype(np.float32),
        "steps": np.int64(traj.steps),
        "seconds": np.float64(seconds),
        "dt": np.float64(traj.dt),
    }


def ellipse_runs(
    spec: EllipseSpec, cache_dir: str | Path, *, threads: int | None = None, log: LogFn = _quiet
) -> list[dict]:
    """The three ellipse collisions (cached as ``ellipse-<aspect>.npz`` in ``cache_dir``)."""
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for q in spec.aspects:
        p = cache_dir / f"ellipse-{q:g}.npz"
        d = _load_npz(p, spec)
        if d is None:
            d = ellipse_run(spec, q, threads=threads, log=log)
            log(
                f"ellipse b/a = {q:g}: {int(d['steps'])} steps of {2 * spec.n_per_cluster} disks "
                f"in {float(d['seconds']):.0f} s"
            )
            _save_npz(p, d, spec)
        else:
            log(f"ellipse b/a = {q:g}: cached in {p}")
        out.append(d)
    return out


def sigma_exponent(t: np.ndarray, sigma: np.ndarray, t_jam: float, fit_tau=FIT_TAU):
    """Power-law fit of Σ against τ = t/t_jam over ``fit_tau`` (a PowerLawFit)."""
    from granpiv.analysis.fits import power_law_fit

    if not (np.isfinite(t_jam) and t_jam > 0):
        raise InputError("t_jam is undefined: the jamming front never swept the clusters")
    return power_law_fit(np.asarray(t) / t_jam, sigma, x_range=tuple(fit_tau))


#: Fit range of the ellipse runs' Σ exponent, in units of the predicted sweep time
#: ``2 a (φ_J − φ0)/(φ_J v0)``: after the first few contacts, before Σ saturates.
FIT_SWEEP = (0.05, 0.5)


def ellipse_exponent(run: dict, fit_sweep=FIT_SWEEP):
    """Power-law fit of Σ against t over ``fit_sweep`` × the predicted sweep time."""
    from granpiv.analysis.fits import power_law_fit

    ts = float(run["t_sweep"])
    return power_law_fit(
        np.asarray(run["time"]), run["sigma"], x_range=(fit_sweep[0] * ts, fit_sweep[1] * ts)
    )


def ellipse_prediction_rms(run: dict, fit_sweep=FIT_SWEEP) -> dict:
    """RMS of log10(Σ / prediction) over the fit range, per density-factor exponent (1, 3/2)."""
    from granpiv.analysis.jamming import DENSITY_EXPONENTS, sigma_prediction

    t = np.asarray(run["time"])
    s = np.asarray(run["sigma"])
    ts = float(run["t_sweep"])
    sel = (t >= fit_sweep[0] * ts) & (t <= fit_sweep[1] * ts) & (s > 0)
    out = {}
    for p in DENSITY_EXPONENTS:
        pr = sigma_prediction(
            t[sel], v0=float(run["v0"]), a=float(run["a"]), phi0=float(run["phi0"]),
            density_exponent=p,
        )  # fmt: skip
        out[float(p)] = float(np.sqrt(np.mean(np.log10(s[sel] / pr) ** 2)))
    return out


def binary_cached(spec: BinarySpec, cache_dir: str | Path, log: LogFn = _quiet) -> dict:
    """:func:`binary_collisions`, cached as ``binary.npz``."""
    p = Path(cache_dir) / "binary.npz"
    p.parent.mkdir(parents=True, exist_ok=True)
    d = _load_npz(p, spec)
    if d is None:
        t0 = _time.perf_counter()
        d = binary_collisions(spec)
        log(f"binary collisions: {spec.n} in {_time.perf_counter() - t0:.1f} s")
        _save_npz(p, d, spec)
    return d


# =========================================================================== combining runs


def common_grid_stats(xs: list, ys: list, grid: np.ndarray, *, log_x: bool = True):
    """Mean, sd, min and max over runs of curves interpolated onto one grid.

    Each run contributes only inside its own x range (NaN elsewhere).

    Parameters
    ----------
    xs, ys : lists of 1-D arrays
        One (x, y) curve per run.
    grid : ndarray of shape (G,)

    Returns
    -------
    mean, sd, lo, hi, count : ndarrays of shape (G,)
    """
    stack = np.full((len(xs), grid.size), np.nan)
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        ok = np.isfinite(x) & np.isfinite(y)
        if log_x:
            ok &= x > 0
        x, y = x[ok], y[ok]
        if x.size < 2:
            continue
        o = np.argsort(x)
        x, y = x[o], y[o]
        gx = np.log(grid) if log_x else grid
        xx = np.log(x) if log_x else x
        inside = (gx >= xx[0]) & (gx <= xx[-1])
        stack[i, inside] = np.interp(gx[inside], xx, y)
    count = np.sum(np.isfinite(stack), axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(np.where(count[None] > 0, stack, 0.0), axis=0)
        mean[count == 0] = np.nan
        sd = np.full(grid.size, np.nan)
        lo = np.full(grid.size, np.nan)
        hi = np.full(grid.size, np.nan)
        ok = count > 0
        many = count > 1
        sd[many] = np.nanstd(stack[:, many], axis=0, ddof=1)
        sd[ok & ~many] = 0.0
        lo[ok] = np.nanmin(stack[:, ok], axis=0)
        hi[ok] = np.nanmax(stack[:, ok], axis=0)
    return mean, sd, lo, hi, count


def sim_distributions(
    sims: list[dict], edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """P(v_x/v0), P(v_y/v0) of the simulations at their three distribution times, averaged.

    Every disk weighs the same.  Returns ``(times (3,), P_vx (3, k), P_vy (3, k), floor (3,))``
    where ``floor`` is the density of one disk alone in one bin (averaged over the runs).
    """
    from granpiv.analysis.distributions import velocity_histogram

    bw = float(np.diff(edges).mean())
    px, py, fl, ts = [], [], [], []
    for s in sims:
        v = s["dist_velocities"] / float(s["v0"])
        n = v.shape[1]
        px.append([velocity_histogram(v[i, :, 0], np.ones(n), edges)[0] for i in range(len(v))])
        py.append([velocity_histogram(v[i, :, 1], np.ones(n), edges)[0] for i in range(len(v))])
        fl.append(1.0 / (n * bw))
        ts.append(s["dist_time"])
    return np.mean(ts, axis=0), np.mean(px, axis=0), np.mean(py, axis=0), np.full(3, np.mean(fl))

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
  :func:`granpiv.pipeline.analyze_video` with ``granpiv/configs/paper.toml``, exactly as a
  user would analyse a real video (``granpiv analyze -c paper``): that result is the
  (synthetic) "experiment".  The same run's MD state is the "simulation".
* **Ellipse runs** (Fig. 6b): two elliptical clusters of 5000 disks each, φ0 = 0.71,
  v0 = 1.6e-4 c, aspect ratios 5/2, 1 and 2/5, from contact until the jamming front has swept
  them; Σ(t) and the jammed share at log-spaced times.

The experiments themselves are simulated, filmed and analysed in
:mod:`granpiv.figures.experiment`.  Expensive results are cached in a folder (``cache_dir``,
:mod:`granpiv.figures.cache`): a rerun with the same parameters reads them back; a different
spec recomputes.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from granpiv.errors import InputError
from granpiv.figures import cache as C
from granpiv.synth import truth as T

LogFn = Callable[[str], None]

#: The jamming thresholds of the truth (the pipeline's ``[jamming]`` defaults).
VELOCITY_FRACTION = T.VELOCITY_FRACTION
JAMMED_FRACTION = T.JAMMED_FRACTION
#: Fit range of the Σ exponent, in τ = t / t_jam (the pipeline's ``[jamming] fit_tau``).
FIT_TAU = (0.2, 0.8)
#: An earlier range, before the front nears the rear of the clusters, resolved only by the MD's
#: dense (1 ms) samples of the simulations.
FIT_TAU_EARLY = (0.02, 0.2)
#: Moment of inertia of a disk over m σ².
INERTIA = 0.5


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
        Relative spread (sd) of each disk's initial velocity components.
    v_gradient : float
        Relative speed difference between the rear and the front of each cluster (rear
        faster; the mean stays ``v0_cm_s``).
    y_offset_cm : float
        Offset of the clusters' centres across the motion, cm (the right one is moved up
        by half, the left one down by half).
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
    v_gradient: float = 0.0
    y_offset_cm: float = 0.0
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


def load_experiment_spec(name: str = "paper-experiment") -> ExperimentSpec:
    """The :class:`ExperimentSpec` of a packaged TOML (``granpiv/configs/<name>.toml``,
    table ``[experiment]``) or of a TOML file path."""
    from importlib.resources import files

    from granpiv.config import read_toml
    from granpiv.errors import ConfigError

    path = Path(name) if Path(name).suffix == ".toml" else files("granpiv.configs") / f"{name}.toml"
    data, _ = read_toml(Path(str(path)))
    table = data.get("experiment")
    fields = {f.name for f in dataclasses.fields(ExperimentSpec)}
    if not isinstance(table, dict) or set(table) - fields:
        raise ConfigError(
            f"{path}: [experiment] must hold only {', '.join(sorted(fields))}; "
            f"unknown: {', '.join(sorted(set(table or {}) - fields))}"
        )
    if "seeds" in table:
        table = {**table, "seeds": tuple(int(v) for v in table["seeds"])}
    return ExperimentSpec(**table)


#: The paper's sizes; the experiments' apparatus from granpiv/configs/paper-experiment.toml.
PAPER_SPECS = FigureSpecs(experiment=load_experiment_spec())

#: Scaled down so the whole set runs in about a minute: small clusters, a small plate, short
#: videos; for the experiments a ten times softer material (c = 3e4 cm/s, so ten times fewer
#: MD steps per second of video); for the ellipses 200 disks per cluster at v0 = 1e-3.
QUICK_SPECS = FigureSpecs(
    binary=BinarySpec(),
    experiment=dataclasses.replace(
        PAPER_SPECS.experiment,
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


# =========================================================================== small helpers


def md_progress(label: str, log: LogFn, n: int, every_s: float = 10.0):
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
    directions = T.cluster_directions(n, 2 * n)
    share = np.zeros(times.size)

    def on_snap(s) -> None:
        share[s.index] = float(T.jammed_share_particles(s.velocities[:, 0], directions, spec.v0))

    t0 = _time.perf_counter()
    traj = simulate(
        state,
        t_end=t_end,
        snapshot_times=times,
        threads=threads,
        keep_snapshots=False,
        on_snapshot=on_snap,
        progress=md_progress(f"ellipse b/a = {aspect:g} MD", log, state.n),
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

        def make(q=q):
            d = ellipse_run(spec, q, threads=threads, log=log)
            log(
                f"ellipse b/a = {q:g}: {int(d['steps'])} steps of {2 * spec.n_per_cluster} disks "
                f"in {float(d['seconds']):.0f} s"
            )
            return d

        out.append(
            C.cached_arrays(
                cache_dir / f"ellipse-{q:g}.npz",
                {"spec": spec, "aspect": q},
                make,
                log=log,
                label=f"ellipse b/a = {q:g}",
            )  # fmt: skip
        )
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

    def make():
        t0 = _time.perf_counter()
        d = binary_collisions(spec)
        log(f"binary collisions: {spec.n} in {_time.perf_counter() - t0:.1f} s")
        return d

    return C.cached_arrays(Path(cache_dir) / "binary.npz", {"spec": spec}, make, log=log,
                           label="binary collisions")  # fmt: skip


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

"""Ensemble studies behind the paper's claims (``granpiv figures --study NAME``).

``sigma``: the Σ prefactor.  The paper prints the density factor ``φ_J / (φ_J − φ0)`` to the
power 1; its own argument gives 3/2 (DESIGN §6).  For each ellipse geometry, ``seeds`` runs
(other random lattices) are simulated (each cached and reused, so an interrupted study
resumes), and both forms of the prediction are compared with every run: the RMS of
log10(Σ / prediction) over FIT_SWEEP; the per-seed difference RMS(1) − RMS(3/2) gets a 95 %
Student-t interval, and the verdict says which power the data favour and how strongly.

The runs last STUDY_T_END_FACTOR (3) × the predicted sweep time.

``residual``: "5–20 % of E0 left after the front, even with 5000 per cluster": E_T/E0 at
t_jam of both definitions for ``seeds`` MD runs of the synthetic experiment (160 disks; no
film, no PIV) and, for the ellipse runs of the ``sigma`` study (the same cached runs), at the
share t_jam and at the predicted sweep time (the front's arrival at the rear edge by mass
conservation; their front positions are not kept), each with mean, sd and range.

``gamma``: γ of ``seeds`` synthetic experiments (simulated, filmed, analysed with
``-c paper``, 10 s after contact at the paper's sizes): each one's (the pipeline's automatic
range) with the mean's interval, and the sensitivity band of the pooled fit over its start.

At the paper's sizes (5000 disks per cluster, 8 seeds, 3 geometries) ``sigma`` takes hours
on two cores; ``--quick`` sizes run in minutes.  Every run is one task (cached, so an
interrupted study resumes) run serially, on ``jobs`` processes or on Dask
(:func:`granpiv.figures.tasks.run_tasks`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from granpiv.errors import InputError
from granpiv.figures import cache as C
from granpiv.figures import paper_data as D
from granpiv.figures.tasks import run_tasks

LogFn = Callable[[str], None]

STUDIES = ("sigma", "residual", "gamma")
#: The ellipse runs of a study last this multiple of the predicted sweep time (issue 16: ≥ 3).
STUDY_T_END_FACTOR = 3.0
#: Confidence of the intervals.
CONFIDENCE = 0.95


def _quiet(_msg: str) -> None:
    return None


def _t_interval(v: np.ndarray) -> tuple[float, float, float]:
    """Mean and its two-sided Student-t interval at CONFIDENCE (NaN interval for n < 2)."""
    from scipy.stats import t as student

    v = np.asarray(v, dtype=np.float64)
    m = float(v.mean())
    if v.size < 2:
        return m, float("nan"), float("nan")
    h = float(student.ppf(0.5 + CONFIDENCE / 2, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))
    return m, m - h, m + h


def _missing() -> dict:
    raise InputError("a study run finished without its cache file (another process removed it?)")


def _ellipse_task(spec: D.EllipseSpec, q: float, path: str, threads: int | None) -> str:
    """One (geometry, seed) ellipse run into its cache file (a study task)."""

    def make():
        return D.ellipse_run(spec, q, threads=threads)

    C.cached_arrays(path, {"spec": spec, "aspect": q}, make)
    return path


def study_ellipse_spec(spec: D.EllipseSpec) -> D.EllipseSpec:
    """The ellipse spec of the studies: run to at least STUDY_T_END_FACTOR sweep times."""
    return dataclasses.replace(spec, t_end_factor=max(spec.t_end_factor, STUDY_T_END_FACTOR))


def sigma_runs(
    spec: D.EllipseSpec,
    seeds: list[int],
    cache_dir: str | Path,
    *,
    threads: int | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    log: LogFn = _quiet,
) -> dict[float, list[dict]]:
    """Every (geometry, seed) ellipse run, each cached as
    ``study-sigma/<disks per cluster>-<b/a>-<seed>.npz``."""
    cache = Path(cache_dir) / "study-sigma"
    n = spec.n_per_cluster
    todo = [(dataclasses.replace(spec, seed=int(seed)), q,
             str(cache / f"{n}-{q:g}-{seed}.npz"), threads)
            for q in spec.aspects for seed in seeds]  # fmt: skip
    run_tasks(_ellipse_task, todo, jobs=jobs, scheduler=scheduler, log=log,
              label=f"ellipse runs ({2 * spec.n_per_cluster} disks)")  # fmt: skip
    out: dict[float, list[dict]] = {}
    for sp, q, path, _ in todo:
        out.setdefault(q, []).append(C.cached_arrays(path, {"spec": sp, "aspect": q}, _missing))
    return out


def sigma_study(runs: dict[float, list[dict]]) -> dict:
    """Both forms of the prediction against the ensemble of each geometry (JSON-safe).

    Returns ``geometries`` (per b/a: the RMS per power with its interval, the per-seed
    difference RMS(1) − RMS(3/2) with its interval, the Σ exponent's mean and interval) and
    ``verdict``.
    """
    geoms = []
    diffs_all = []
    for q, rs in runs.items():
        rms = [D.ellipse_prediction_rms(d) for d in rs]
        diff = np.array([r[1.0] - r[1.5] for r in rms])
        diffs_all.append(diff)
        expo = np.array([D.ellipse_exponent(d).exponent for d in rs])
        row = {"aspect_b_over_a": float(q), "seeds": len(rs), "a_sigma": float(rs[0]["a"])}
        for p in (1.0, 1.5):
            m, lo, hi = _t_interval([r[p] for r in rms])
            row[f"rms_log10_power_{p:g}"] = {"mean": m, "ci": [lo, hi]}
        m, lo, hi = _t_interval(diff)
        row["rms_difference_1_minus_1.5"] = {"mean": m, "ci": [lo, hi]}
        m, lo, hi = _t_interval(expo)
        row["sigma_exponent"] = {"mean": m, "ci": [lo, hi], "each": expo.tolist()}
        # the energy left when the front has passed (the residual study's ellipse rows)
        row["E_T_norm_at_t_jam_share"] = _stats([_at(d["time"], 1.0 - d["sigma"], d["t_jam"])
                                                 for d in rs])  # fmt: skip
        row["E_T_norm_at_t_sweep_predicted"] = _stats(
            [_at(d["time"], 1.0 - d["sigma"], d["t_sweep"]) for d in rs])  # fmt: skip
        geoms.append(row)
    allv = np.concatenate(diffs_all)
    m, lo, hi = _t_interval(allv)
    v = f"pooled, {_favour(m, lo, hi)}"
    each = []
    for g in geoms:
        d = g["rms_difference_1_minus_1.5"]
        g["favours"] = _favour(d["mean"], *d["ci"])
        each.append(f"b/a = {g['aspect_b_over_a']:g}: {g['favours']}")
    votes = {w: sum(g["favours"].startswith(f"favours the power {w} ") for g in geoms)
             for w in ("3/2", "1")}  # fmt: skip
    split = votes["3/2"] and votes["1"]
    n = int(len(next(iter(runs.values()))[0]["initial_positions"]) // 2)
    return {
        "geometries": geoms,
        "pooled_rms_difference_1_minus_1.5": {"mean": m, "ci": [lo, hi], "n": int(allv.size)},
        "verdict": f"Over {allv.size} runs ({len(runs)} geometries, {n} disks per cluster; "
        f"{int(100 * CONFIDENCE)} % intervals over the seeds of the RMS of log10(Sigma/"
        f"prediction) over t in [{D.FIT_SWEEP[0]:g}, {D.FIT_SWEEP[1]:g}] x the sweep time): "
        + "; ".join(each)
        + f"; {v}."
        + (
            " The geometries disagree: the density-factor power alone does not describe all three."
            if split
            else ""
        ),
    }


def _favour(m: float, lo: float, hi: float) -> str:
    """Which power a difference RMS(1) − RMS(3/2) with its interval favours, with numbers."""
    nums = f"RMS(1) - RMS(3/2) = {m:.3f} [{lo:.3f}, {hi:.3f}]"
    if np.isfinite(lo) and lo > 0:
        return f"favours the power 3/2 (derived), {nums}"
    if np.isfinite(hi) and hi < 0:
        return f"favours the power 1 (printed), {nums}"
    return f"does not decide, {nums}"


def fig_sigma_study(runs: dict[float, list[dict]]):
    """Σ(t) of every run (thin) with both predictions, one panel per geometry."""
    from matplotlib.figure import Figure

    from granpiv.analysis.jamming import sigma_prediction

    fig = Figure(figsize=(4.0 * len(runs), 3.6), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(runs)))
    for ax, (q, rs) in zip(axs, runs.items(), strict=True):
        for d in rs:
            t, s = d["time"], d["sigma"]
            ok = (t > 0) & (s > 0)
            ax.loglog(t[ok], s[ok], "-", color="k", lw=0.6, alpha=0.6)
        d = rs[0]
        t = d["time"][d["time"] > 0]
        for p, ls in ((1.0, "--"), (1.5, ":")):
            pr = sigma_prediction(t, v0=float(d["v0"]), a=float(d["a"]), phi0=float(d["phi0"]),
                                  density_exponent=p)  # fmt: skip
            ax.loglog(t, pr, ls, color="tab:red", label=f"prediction, factor$^{{{p:g}}}$")
        ts = float(d["t_sweep"])
        ax.axvspan(D.FIT_SWEEP[0] * ts, D.FIT_SWEEP[1] * ts, color="0.9", zorder=0)
        ax.set_ylim(1e-3, 1.5)
        ax.set_title(f"b/a = {q:g}, {len(rs)} seeds", fontsize=9)
        ax.set_xlabel(r"t ($\sigma/c$)")
        ax.set_ylabel(r"$\Sigma$")
        ax.legend(frameon=False, fontsize=7)
    return fig


# --------------------------------------------------------------------------- residual


def _md_task(spec, seed: int, path: str) -> str:
    """One synthetic experiment's MD and collision truth into its cache file (a study task)."""
    from granpiv.figures.experiment import md_record

    C.cached_arrays(path, {"spec": spec, "seed": seed}, lambda: md_record(spec, seed))
    return path


def _stats(v) -> dict:
    v = np.asarray([x for x in v if x is not None and np.isfinite(x)], dtype=np.float64)
    if not v.size:
        return {"mean": None, "sd": None, "ci": [None, None], "range": [None, None], "n": 0}
    m, lo, hi = _t_interval(v)
    fin = [x if np.isfinite(x) else None for x in (lo, hi)]
    return {"mean": m, "sd": float(v.std(ddof=1)) if v.size > 1 else None, "ci": fin,
            "range": [float(v.min()), float(v.max())], "n": int(v.size),
            "each": v.tolist()}  # fmt: skip


def _at(t, e, t_at) -> float:
    from granpiv.figures.measures import residual_at

    return residual_at(t, e, float(t_at))


def residual_study(small: list[dict], ellipses: dict[float, list[dict]]) -> dict:
    """E_T/E0 when the front has passed: per system size and definition, with spread."""
    rows = []
    if small:
        rows.append({
            "system": "synthetic experiment (MD truth)",
            "n_disks": int(small[0]["n_disks"]),
            "runs": len(small),
            "at_t_jam_share": _stats([_at(d["time"], d["E_T_norm"], d["t_jam"]) for d in small]),
            "at_t_jam_front": _stats([_at(d["time"], d["E_T_norm"], d["t_jam_front"])
                                      for d in small]),
        })  # fmt: skip
    for q, rs in ellipses.items():
        rows.append({
            "system": f"ellipse b/a = {q:g}",
            "n_disks": int(len(rs[0]["initial_positions"])),
            "runs": len(rs),
            "at_t_jam_share": _stats([_at(d["time"], 1.0 - d["sigma"], d["t_jam"]) for d in rs]),
            "at_t_sweep_predicted": _stats([_at(d["time"], 1.0 - d["sigma"], d["t_sweep"])
                                            for d in rs]),
        })  # fmt: skip
    parts = []
    for r in rows:
        for k in ("at_t_jam_share", "at_t_jam_front", "at_t_sweep_predicted"):
            if k in r and r[k]["mean"] is not None:
                lo, hi = r[k]["range"]
                parts.append(
                    f"{r['system']} ({r['n_disks']} disks, {r['runs']} runs), {k[3:]}: "
                    f"{100 * r[k]['mean']:.1f} % (range {100 * lo:.1f}-{100 * hi:.1f} %)"
                )
    inside = [r[k]["mean"] for r in rows for k in ("at_t_jam_share", "at_t_jam_front",
              "at_t_sweep_predicted") if k in r and r[k]["mean"] is not None]  # fmt: skip
    n_in = sum(0.05 <= v <= 0.20 for v in inside)
    return {
        "systems": rows,
        "definition": "E_T/E0 at t_jam (share: the jammed share reaches jamming.jammed_fraction;"
        " front: both fronts at their rear edges) or, for the ellipses, at the predicted sweep "
        "time 2 a (phi_J - phi0) / (phi_J v0); interpolated between samples",
        "verdict": f"Energy left after the front (the paper: 5-20 % of E0): {'; '.join(parts)}. "
        f"{n_in} of {len(inside)} means lie in 5-20 %.",
    }


def fig_residual_study(small: list[dict], ellipses: dict[float, list[dict]]):
    """E_T/E0 against t / t_jam (share) of every run, one panel per system."""
    from matplotlib.figure import Figure

    groups = ([("synthetic experiment", [(d["time"], d["E_T_norm"], float(d["t_jam"]),
                float(d["t_jam_front"])) for d in small])] if small else [])  # fmt: skip
    groups += [(f"ellipse b/a = {q:g}", [(d["time"], 1.0 - d["sigma"], float(d["t_jam"]),
                float(d["t_sweep"])) for d in rs]) for q, rs in ellipses.items()]  # fmt: skip
    fig = Figure(figsize=(3.6 * len(groups), 3.4), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(groups), sharey=True))
    for ax, (name, runs) in zip(axs, groups, strict=True):
        for t, e, tj, t2 in runs:
            if not np.isfinite(tj) or tj <= 0:
                continue
            ax.plot(t / tj, e, "-", color="k", lw=0.6, alpha=0.6)
            ax.plot([1.0], [_at(t, e, tj)], "o", color="tab:blue", ms=3)
            if np.isfinite(t2):
                ax.plot([t2 / tj], [_at(t, e, t2)], "s", color="tab:red", ms=3)
        ax.axhspan(0.05, 0.20, color="0.9", zorder=0)
        ax.set_xlim(0, 3)
        ax.set_ylim(0, 1.05)
        ax.set_xlabel(r"$t / t_{jam}$ (share)")
        ax.set_title(f"{name}, {len(runs)} runs", fontsize=9)
    axs[0].set_ylabel(r"$E_T/E_0$ (circles: share $t_{jam}$; squares: front / sweep)")
    return fig


# --------------------------------------------------------------------------- gamma


def _experiment_task(spec, seed: int, folder: str) -> str:
    """One synthetic experiment simulated, filmed and analysed into ``folder`` (a task)."""
    from granpiv.figures.experiment import run_experiment

    return str(run_experiment(spec, seed, folder))


def gamma_study(exps: list[dict]) -> dict:
    """γ of every experiment (the pipeline's range) with the mean's interval, the pooled
    sensitivity band over the fit start (PIV and MD), and the same experiments' residual
    energy at t_jam (:func:`granpiv.figures.measures.residual_energy`)."""
    from granpiv.figures import measures as M

    each = [e["result"].summary["gamma"] for e in exps]
    ranges = [e["result"].summary["gamma_fit_range"] for e in exps]
    st = _stats(each)
    band = [*M.gamma_band(exps, who="piv"), *M.gamma_band(exps, who="md")]
    piv = [b for b in band if b["source"] == "piv" and b["exponent"] is not None]
    spread = (f"; pooled over fit starts {piv[0]['range'][0]:.2g}-{piv[-1]['range'][0]:.2g} s "
              f"after t_jam gamma runs {min(b['exponent'] for b in piv):.2f}-"
              f"{max(b['exponent'] for b in piv):.2f}") if piv else ""  # fmt: skip
    m = st["mean"]
    ci = st["ci"]
    num = "n/a" if m is None else f"{m:.2f}" + (
        f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci[0] is not None else "")  # fmt: skip
    return {
        "experiments": len(exps),
        "gamma_each": each,
        "gamma_fit_range_each_s_after_t_jam": ranges,
        "gamma": st,
        "gamma_band": band,
        "residual_energy": M.residual_energy(exps),
        "duration_s_after_contact": float(
            min(np.max(e["result"].energy.time) for e in exps)
        ),  # fmt: skip
        "verdict": f"gamma over {len(exps)} synthetic experiments (each the pipeline's "
        f"automatic range): {num} ({int(100 * CONFIDENCE)} % interval of the mean; the paper: "
        f"1.8 +- 0.2){spread}.",
    }


def fig_gamma_study(exps: list[dict], res: dict):
    """(a) E_T/E0 against t − t_jam of every experiment (log-log); (b) the γ band."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    a, b = fig.subplots(1, 2)
    for e in exps:
        en = e["result"].energy
        x = np.asarray(en.time) - float(e["result"].summary["t_jam"])
        ok = (x > 0) & (np.asarray(en.E_T_norm) > 0)
        a.loglog(x[ok], np.asarray(en.E_T_norm)[ok], "-", lw=0.7, color="k", alpha=0.6)
    a.set_xlabel(r"$t - t_{jam}$ (s)")
    a.set_ylabel(r"$E_T/E_0$ (PIV)")
    a.set_title(f"{len(exps)} synthetic experiments", fontsize=9)
    for who, col in (("piv", "k"), ("md", "tab:red")):
        rows = [r for r in res["gamma_band"] if r["source"] == who and r["exponent"] is not None]
        if rows:
            x = [r["range"][0] for r in rows]
            y = [r["exponent"] for r in rows]
            err = np.array([[r["exponent"] - r["ci"][0], r["ci"][1] - r["exponent"]]
                            for r in rows]).T  # fmt: skip
            b.errorbar(x, y, yerr=err, fmt="o-", color=col, capsize=2, label=who.upper())
    b.axhspan(1.6, 2.0, color="0.9", zorder=0, label="paper 1.8 ± 0.2")
    b.set_xlabel("fit start (s after $t_{jam}$)")
    b.set_ylabel(r"$\gamma$ (pooled)")
    b.legend(frameon=False, fontsize=8)
    return fig


def run_study(
    name: str,
    out: str | Path,
    *,
    seeds: int = 8,
    quick: bool = False,
    jobs: int = 1,
    scheduler: str | None = None,
    log: LogFn = _quiet,
    spec: D.EllipseSpec | None = None,
    experiment_spec: D.ExperimentSpec | None = None,
) -> dict:
    """Run (or resume) study ``name``; write ``study_<name>.json`` and ``.png`` into ``out``.

    ``seeds``: runs per ellipse geometry (``sigma``, ``residual``) and synthetic experiments
    (``residual``, ``gamma``).  The runs are cached in ``out/data/<quick|paper>/``; the
    ``gamma`` study's experiments are the figures' own cache folders (``experiment-<seed>``),
    so ``granpiv figures`` into the same folder reuses the first four.
    """
    if name not in STUDIES:
        raise InputError(f"unknown study {name!r}; choose from {', '.join(STUDIES)}")
    if seeds < 2:
        raise InputError("a study needs at least 2 seeds (an interval needs a spread)")
    specs = D.QUICK_SPECS if quick else D.PAPER_SPECS
    spec = study_ellipse_spec(spec or specs.ellipse)
    xspec = dataclasses.replace(experiment_spec or specs.experiment,
                                seeds=tuple(range(1, seeds + 1)))  # fmt: skip
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "data" / ("quick" if quick else "paper")
    # numba's threads pay off only for thousands of disks, and only when runs are serial
    threads = jobs if 2 * spec.n_per_cluster >= 4000 and scheduler is None else 1
    par = {"jobs": jobs if threads == 1 else 1, "scheduler": scheduler, "log": log}
    seed_list = list(range(1, seeds + 1))
    if name in ("sigma", "residual"):
        runs = sigma_runs(spec, seed_list, cache, threads=threads, **par)
    if name == "sigma":
        res, fig = sigma_study(runs), fig_sigma_study(runs)
    elif name == "residual":
        todo = [(xspec, s, str(cache / "study-residual" / f"md-{s}.npz")) for s in seed_list]
        run_tasks(_md_task, todo, label="experiment MD runs", **{**par, "jobs": jobs})
        small = [C.cached_arrays(p, {"spec": sp, "seed": s}, _missing) for sp, s, p in todo]
        res, fig = residual_study(small, runs), fig_residual_study(small, runs)
    else:
        from granpiv.figures.experiment import load_experiment

        todo = [(xspec, s, str(cache / f"experiment-{s}")) for s in seed_list]
        run_tasks(_experiment_task, todo, label="synthetic experiments", **{**par, "jobs": jobs})
        exps = [load_experiment(f) for _, _, f in todo]
        res = gamma_study(exps)
        fig = fig_gamma_study(exps, res)
    res["spec"] = dataclasses.asdict(spec) if name != "gamma" else {}
    if name != "sigma":
        res["experiment_spec"] = dataclasses.asdict(xspec)
    res["quick"] = bool(quick)
    res["seeds"] = seeds
    C.write_json(out / f"study_{name}.json", res)
    fig.savefig(out / f"study_{name}.png", dpi=110)
    return res

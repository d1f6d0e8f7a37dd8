"""Ensemble studies behind the paper's claims (``granpiv figures --study NAME``).

``sigma``: the Σ prefactor.  The paper prints the density factor ``φ_J / (φ_J − φ0)`` to the
power 1; its own argument gives 3/2 (DESIGN §6).  For each ellipse geometry, ``seeds`` runs
(other random lattices) are simulated (each cached and reused, so an interrupted study
resumes), and both forms of the prediction are compared with every run: the RMS of
log10(Σ / prediction) over FIT_SWEEP; the per-seed difference RMS(1) − RMS(3/2) gets a 95 %
Student-t interval, and the verdict says which power the data favour and how strongly.

At the paper's sizes (5000 disks per cluster, 8 seeds, 3 geometries) this takes hours on two
cores; ``--quick`` sizes run in about a minute.  Not yet here: the ``residual`` and ``gamma``
studies of issue 16 §4 and a Dask scheduler.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from granpiv.errors import InputError
from granpiv.figures import cache as C
from granpiv.figures import paper_data as D

LogFn = Callable[[str], None]

STUDIES = ("sigma",)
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


def sigma_runs(
    spec: D.EllipseSpec,
    seeds: list[int],
    cache_dir: str | Path,
    *,
    threads: int | None = None,
    log: LogFn = _quiet,
) -> dict[float, list[dict]]:
    """Every (geometry, seed) ellipse run, each cached as ``study-sigma/<b/a>-<seed>.npz``."""
    cache = Path(cache_dir) / "study-sigma"
    out: dict[float, list[dict]] = {}
    for q in spec.aspects:
        out[q] = []
        for seed in seeds:
            sp = dataclasses.replace(spec, seed=int(seed))

            def make(sp=sp, q=q):
                d = D.ellipse_run(sp, q, threads=threads, log=log)
                log(f"sigma study b/a = {q:g} seed {sp.seed}: {float(d['seconds']):.0f} s")
                return d

            out[q].append(
                C.cached_arrays(
                    cache / f"{q:g}-{seed}.npz",
                    {"spec": sp, "aspect": q},
                    make,
                    log=log,
                    label=f"sigma study b/a = {q:g} seed {seed}",
                )  # fmt: skip
            )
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
        geoms.append(row)
    allv = np.concatenate(diffs_all)
    m, lo, hi = _t_interval(allv)
    nums = f"RMS(1) - RMS(3/2) = {m:.3f} [{lo:.3f}, {hi:.3f}]"
    if np.isfinite(lo) and lo > 0:
        v = f"the data favour the power 3/2 (derived): {nums}"
    elif np.isfinite(hi) and hi < 0:
        v = f"the data favour the power 1 (printed): {nums}"
    else:
        v = f"the data do not decide: {nums}"
    n = int(len(next(iter(runs.values()))[0]["initial_positions"]) // 2)
    return {
        "geometries": geoms,
        "verdict": f"Over {allv.size} runs ({len(runs)} geometries, {n} disks per cluster), "
        f"{v} ({int(100 * CONFIDENCE)} % interval over the runs; RMS of log10(Sigma/prediction) "
        f"over t in [{D.FIT_SWEEP[0]:g}, {D.FIT_SWEEP[1]:g}] x the sweep time).",
    }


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


def run_study(
    name: str,
    out: str | Path,
    *,
    seeds: int = 8,
    quick: bool = False,
    jobs: int = 1,
    log: LogFn = _quiet,
    spec: D.EllipseSpec | None = None,
) -> dict:
    """Run (or resume) study ``name``; write ``study_<name>.json`` and ``.png`` into ``out``."""
    import json

    if name not in STUDIES:
        raise InputError(f"unknown study {name!r}; choose from {', '.join(STUDIES)}")
    if seeds < 2:
        raise InputError("a study needs at least 2 seeds (an interval needs a spread)")
    specs = D.QUICK_SPECS if quick else D.PAPER_SPECS
    spec = spec or specs.ellipse
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    threads = jobs if 2 * spec.n_per_cluster >= 4000 else 1
    runs = sigma_runs(spec, list(range(1, seeds + 1)), out / "data" / ("quick" if quick else
                      "paper"), threads=threads, log=log)  # fmt: skip
    res = sigma_study(runs)
    res["spec"] = dataclasses.asdict(spec)
    (out / "study_sigma.json").write_text(json.dumps(res, indent=2, default=str))
    fig_sigma_study(runs).savefig(out / "study_sigma.png", dpi=110)
    return res

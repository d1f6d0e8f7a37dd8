"""Plots of an ensemble of experiments (``granpiv ensemble --plots``, ``report ENSEMBLE.h5
--plots``), as the paper's Figs. 4, 6a, 7 and 8: the mean with a +-1 sd band and the
members' range.  Inputs are :func:`granpiv.campaign.ensemble.read_ensemble_plot_data`'s."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _fig():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0, 3.8), layout="constrained")
    return fig, fig.add_subplot()


def _band(ax, x, g, prefix, *, label="mean"):
    m, sd = g[f"{prefix}_mean"], g[f"{prefix}_sd"]
    ax.plot(x, m, "-", color="k", lw=1.2, label=f"{label} ({int(np.max(g['n']))} runs)")
    ax.fill_between(x, m - sd, m + sd, color="tab:blue", alpha=0.3, lw=0, label="±1 sd")
    ax.plot(x, g[f"{prefix}_min"], ":", color="0.4", lw=0.8, label="min / max")
    ax.plot(x, g[f"{prefix}_max"], ":", color="0.4", lw=0.8)


def plot_energy(data: dict, *, log: bool = False):
    """Mean E_T/E0 against t - t0 (s), band of +-1 sd."""
    fig, ax = _fig()
    g = data["energy"]
    _band(ax, g["time"], g, "E_T_norm")
    ax.axvline(0.0, color="0.6", lw=0.8, ls=":")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("t − t$_0$ (s)")
    ax.set_ylabel("$E_T / E_0$")
    ax.legend(frameon=False, fontsize=8)
    return fig


def plot_sigma(data: dict):
    """Mean Sigma against tau (log-log) with the ensemble's fit."""
    fig, ax = _fig()
    g, s = data["jamming"], data["summary"]
    tau, m, sd = g["tau"], g["sigma_mean"], g["sigma_sd"]
    ok = (tau > 0) & (m > 0)
    ax.errorbar(tau[ok], m[ok], yerr=sd[ok], fmt="o", ms=3, color="k", lw=0.6, label="mean ± sd")
    if s["sigma_exponent"] is not None:
        lo, hi = s["fit_tau"]
        x = np.geomspace(lo, hi, 20)
        sel = ok & (tau >= lo) & (tau <= hi)
        if sel.any():
            c = np.exp(np.mean(np.log(m[sel]) - s["sigma_exponent"] * np.log(tau[sel])))
            ci = s["sigma_exponent_ci"]
            lab = f"exponent {s['sigma_exponent']:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"
            ax.loglog(x, c * x ** s["sigma_exponent"], "-", color="tab:red", label=lab)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\tau = t / t_{jam}$")
    ax.set_ylabel(r"$\Sigma = 1 - E_T/E_0$")
    ax.legend(frameon=False, fontsize=8)
    return fig


def plot_decay(data: dict):
    """Mean E_T/E0 against t - t_jam (log-log) with gamma."""
    fig, ax = _fig()
    g, s = data["decay"], data["summary"]
    x, m, sd = g["time_after_jam"], g["E_T_norm_mean"], g["E_T_norm_sd"]
    ok = (x > 0) & (m > 0)
    ax.fill_between(x[ok], np.clip(m - sd, 1e-12, None)[ok], (m + sd)[ok], color="tab:blue",
                    alpha=0.3, lw=0, label="±1 sd")  # fmt: skip
    ax.plot(x[ok], m[ok], "-", color="k", lw=1.2, label="mean")
    if s["gamma"] is not None and None not in s["gamma_fit_range"]:
        lo, hi = s["gamma_fit_range"]
        sel = ok & (x >= lo) & (x <= hi)
        if sel.any():
            c = np.exp(np.mean(np.log(m[sel]) + s["gamma"] * np.log(x[sel])))
            xx = np.geomspace(lo, hi, 20)
            ax.plot(xx, c * xx ** -s["gamma"], "--", color="tab:red",
                    label=f"γ = {s['gamma']:.2f}")  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("t − t$_{jam}$ (s)")
    ax.set_ylabel("$E_T / E_0$")
    ax.legend(frameon=False, fontsize=8)
    return fig


def plot_distribution(data: dict, comp: str):
    """Pooled P(v/v0) at each configured time (log y), +-1 sd."""
    fig, ax = _fig()
    g = data["distributions"]
    e = g["edges"]
    c = 0.5 * (e[1:] + e[:-1])
    for i in range(g[f"{comp}_mean"].shape[0]):
        m, sd = g[f"{comp}_mean"][i], g[f"{comp}_sd"][i]
        ok = m > 0
        ln = ax.semilogy(c[ok], m[ok], "-", lw=1.0, label=f"t = {g['times_mean'][i]:+.3f} s")[0]
        lo = np.clip(m - sd, m * 1e-3, None)
        ax.fill_between(c[ok], lo[ok], (m + sd)[ok], color=ln.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel(f"{'$v_x$' if comp == 'P_vx' else '$v_y$'} / $v_0$")
    ax.set_ylabel("P (pooled over runs)")
    ax.legend(frameon=False, fontsize=8)
    return fig


#: the plots :func:`ensemble_plots` writes, without suffix (checked by a test)
ENSEMBLE_PLOTS = (
    "ensemble_energy_linear",
    "ensemble_energy_log",
    "ensemble_sigma_tau",
    "ensemble_late_decay",
    "ensemble_P_vx",
    "ensemble_P_vy",
)


def ensemble_plots(data: dict, out_dir: str | Path, *, fmt: str = "png") -> list[Path]:
    """Write the ensemble's plots (:data:`ENSEMBLE_PLOTS`, png, pdf or svg) into the existing
    folder ``out_dir``; returns their paths."""
    out = Path(out_dir)
    figs = (
        plot_energy(data),
        plot_energy(data, log=True),
        plot_sigma(data),
        plot_decay(data),
        plot_distribution(data, "P_vx"),
        plot_distribution(data, "P_vy"),
    )
    paths = []
    for name, fig in zip(ENSEMBLE_PLOTS, figs, strict=True):
        p = out / f"{name}.{fmt}"
        fig.savefig(p, dpi=120)
        paths.append(p)
    return paths

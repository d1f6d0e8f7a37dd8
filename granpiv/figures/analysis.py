"""Plots of one analysed video (``granpiv analyze --plots`` and ``granpiv report --plots``).

Every function takes ``ax=None`` (a new figure is made) and returns the
figure.  Figures are built on :class:`matplotlib.figure.Figure` directly, with
no pyplot state and no display, so they are safe in batch jobs.  The input
of :func:`make_plots` is a result read back by :func:`granpiv.analysis.results.read_result`.

:func:`write_plots` names the run (input file, granpiv version) in a footer of every figure,
writes PNG, PDF or SVG, and draws the velocity montage with a perceptually uniform colour map
(viridis), a colour bar in cm/s and a scale bar in cm; every fitted line is in its legend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _axes(ax, figsize=(5.0, 3.8)):
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def plot_energy(t, e_norm, *, log=False, t_jam=None, ax=None):
    """E_T/E0 against t (s from first contact), linear or log y."""
    fig, ax = _axes(ax)
    ax.plot(t, e_norm, ".-", ms=3, lw=0.8, color="k")
    ax.axvline(0.0, color="0.6", lw=0.8, ls=":")
    if t_jam is not None and np.isfinite(t_jam):
        ax.axvline(t_jam, color="tab:red", lw=0.8, ls="--", label=f"$t_{{jam}}$ = {t_jam:.3f} s")
        ax.legend(frameon=False, fontsize=8)
    if log:
        pos = np.asarray(e_norm)[np.asarray(e_norm) > 0]
        if pos.size:
            ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("$E_T / E_0$")
    return fig


def plot_sigma(tau, sigma, *, predictions=None, fit=None, fit_tau=None, preferred=None, ax=None):
    """Sigma against tau on log-log axes, with the fit and the predictions.

    Parameters
    ----------
    tau, sigma : ndarray
    predictions : dict, optional
        density-factor exponent -> Sigma predicted at the same tau.
    fit : (exponent, (lo, hi), prefactor), optional
    fit_tau : (lo, hi), optional
    preferred : float, optional
        The exponent the data follow (marked in the legend).
    """
    fig, ax = _axes(ax)
    tau = np.asarray(tau, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    ok = (tau > 0) & (sigma > 0)
    ax.loglog(tau[ok], sigma[ok], "o", ms=4, color="k", label="data")
    styles = {1.0: ("tab:blue", "--"), 1.5: ("tab:green", "-.")}
    for p, pred in (predictions or {}).items():
        pred = np.asarray(pred, dtype=float)
        sel = (tau > 0) & (pred > 0)
        c, ls = styles.get(float(p), ("tab:gray", ":"))
        mark = " (data follow)" if preferred is not None and float(p) == float(preferred) else ""
        ax.loglog(
            tau[sel],
            pred[sel],
            ls=ls,
            color=c,
            label=f"prediction, density factor$^{{{p:g}}}$" + mark,
        )
    if fit is not None and np.isfinite(fit[0]) and fit_tau is not None:
        xx = np.geomspace(fit_tau[0], fit_tau[1], 20)
        lo, hi = fit[1]
        ci = f" [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else ""
        ax.loglog(
            xx,
            fit[2] * xx ** fit[0],
            color="tab:red",
            lw=1.5,
            label=f"fit: exponent {fit[0]:.2f}{ci}",
        )
    if ok.any():  # predictions grow without bound; keep the data readable
        ax.set_ylim(0.5 * sigma[ok].min(), max(2.0, 3 * sigma[ok].max()))
    ax.set_xlabel(r"$\tau = t / t_{jam}$")
    ax.set_ylabel(r"$\Sigma = (E_0 - E_T)/E_0$")
    ax.legend(frameon=False, fontsize=7)
    return fig


def plot_late_decay(
    t_after, e_norm, *, gamma=None, gamma_ci=None, prefactor=None, fit_range=None, ax=None
):
    """E_T/E0 against t - t_jam on log-log axes, with the power-law fit."""
    fig, ax = _axes(ax)
    t_after = np.asarray(t_after, dtype=float)
    e_norm = np.asarray(e_norm, dtype=float)
    ok = (t_after > 0) & (e_norm > 0)
    ax.loglog(t_after[ok], e_norm[ok], ".", ms=3, color="k", label="data")
    if gamma is not None and np.isfinite(gamma) and fit_range is not None:
        xx = np.geomspace(fit_range[0], fit_range[1], 20)
        ci = ""
        if gamma_ci is not None and np.all(np.isfinite(gamma_ci)):
            ci = f" [{gamma_ci[0]:.2f}, {gamma_ci[1]:.2f}]"
        ax.loglog(
            xx, prefactor * xx ** (-gamma), color="tab:red", label=rf"$\gamma$ = {gamma:.2f}{ci}"
        )
    ax.set_xlabel(r"$t - t_{jam}$ (s)")
    ax.set_ylabel("$E_T / E_0$")
    ax.legend(frameon=False, fontsize=8)
    return fig


def plot_distribution(edges, P, times, *, floor=None, component="x", slopes=None, ax=None):
    """P(v/v0) at several times on log-linear axes, the one-particle floor shaded.

    Parameters
    ----------
    edges : ndarray of shape (k + 1,)
    P : ndarray of shape (n_times, k)
    times : ndarray of shape (n_times,), s from contact
    floor : ndarray of shape (n_times,), optional
    slopes : ndarray of shape (n_times,), optional
        Exponential tail slopes (d ln P / d|v|), drawn from the peak.
    """
    fig, ax = _axes(ax)
    edges = np.asarray(edges, dtype=float)
    centers = 0.5 * (edges[1:] + edges[:-1])
    colors = ["k", "tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange"]
    for i, t in enumerate(np.atleast_1d(times)):
        p = np.asarray(P[i], dtype=float)
        c = colors[i % len(colors)]
        sel = p > 0
        ax.semilogy(centers[sel], p[sel], "o-", ms=3, lw=0.7, color=c, label=f"t = {t:+.2f} s")
        if slopes is not None and np.isfinite(slopes[i]) and t > 0:  # no tail before contact
            peak = p.max()
            xx = np.linspace(0, edges[-1], 10)
            fit_label = f"exp. tail fit, slope {slopes[i]:.2f}"
            ax.semilogy(xx, peak * np.exp(slopes[i] * xx), ":", color=c, lw=1, label=fit_label)
            ax.semilogy(-xx, peak * np.exp(slopes[i] * xx), ":", color=c, lw=1)
    if floor is not None:
        fl = np.nanmax(np.asarray(floor, dtype=float)) if np.size(floor) else np.nan
        if np.isfinite(fl):
            ax.axhspan(ax.get_ylim()[0], fl, color="0.85", zorder=0, label="one particle")
    ax.set_xlabel(f"$v_{component} / v_0$")
    ax.set_ylabel(f"$P(v_{component})$")
    ax.legend(frameon=False, fontsize=7)
    return fig


def speed_image(binary, u, v, x_px, y_px, v0):
    """|v|/v0 painted on the white pixels of a frame (NaN on the background).

    Each white pixel takes the speed of the nearest PIV window centre.
    """
    h, w = binary.shape
    cols = np.arange(w) + 0.5
    rows_y = h - np.arange(h) - 0.5
    ix = np.clip(np.searchsorted(x_px, cols), 1, x_px.size - 1)
    ix -= (cols - x_px[ix - 1]) < (x_px[ix] - cols)
    order = np.argsort(y_px)
    ys = y_px[order]
    iy = np.clip(np.searchsorted(ys, rows_y), 1, ys.size - 1)
    iy -= (rows_y - ys[iy - 1]) < (ys[iy] - rows_y)
    iy = order[iy]
    sp = np.hypot(u, v) / v0
    img = sp[np.ix_(iy, ix)]
    return np.where(binary, img, np.nan)


def _nice_length(target: float) -> float:
    """1, 2 or 5 times a power of ten, at most ``target`` (for a scale bar)."""
    if not (np.isfinite(target) and target > 0):
        return float("nan")
    e = 10.0 ** np.floor(np.log10(target))
    return float(max(m * e for m in (1.0, 2.0, 5.0) if m * e <= target))


def plot_montage(binaries, u, v, x_px, y_px, v0, times, *, vmax=1.2, px_per_cm=None, ax=None):
    """Frames tiled in a grid, each particle coloured by its speed |v| (as the paper's Fig. 5).

    The colour map is viridis (perceptually uniform; the background is black), the colour bar
    in cm/s from 0 to ``vmax * v0``, and with ``px_per_cm`` a scale bar in cm on the first
    frame.

    Parameters
    ----------
    binaries : ndarray of shape (k, h, w), bool
    u, v : ndarray of shape (k, ny, nx), cm/s
    x_px, y_px : ndarray of shape (nx,), (ny,)
        Window centres, px (y up from the bottom).
    v0 : float, cm/s
    times : ndarray of shape (k,), s from contact
    vmax : float
        Top of the colour scale, in units of v0.
    px_per_cm : float, optional
        Image scale, for the scale bar.
    """
    k = len(binaries)
    ncol = min(4, max(k, 1))
    nrow = int(np.ceil(k / ncol)) if k else 1
    fig, ax = _axes(ax, figsize=(2.4 * ncol + 0.8, 2.4 * nrow * 1.0 + 0.4))
    if k == 0:
        ax.set_axis_off()
        return fig
    h, w = binaries[0].shape
    pad = max(2, w // 100)
    mosaic = np.full((nrow * (h + pad), ncol * (w + pad)), np.nan)
    for i in range(k):
        r, c = divmod(i, ncol)
        img = speed_image(binaries[i], u[i], v[i], x_px, y_px, 1.0)  # cm/s
        mosaic[r * (h + pad) : r * (h + pad) + h, c * (w + pad) : c * (w + pad) + w] = img
    cmap = _cmap()
    im = ax.imshow(mosaic, cmap=cmap, vmin=0, vmax=vmax * v0, interpolation="nearest")
    for i in range(k):
        r, c = divmod(i, ncol)
        ax.text(
            c * (w + pad) + 4,
            r * (h + pad) + 4,
            f"t = {times[i]:+.3f} s",
            color="w",
            fontsize=7,
            va="top",
        )
    if px_per_cm:
        length = _nice_length(0.25 * w / px_per_cm)  # cm, at most a quarter of a frame
        if np.isfinite(length):
            bar = length * px_per_cm
            y0 = h - max(6, h // 20)
            ax.plot([6, 6 + bar], [y0, y0], color="w", lw=2.5, solid_capstyle="butt")
            ax.text(6 + bar / 2, y0 - 4, f"{length:g} cm", color="w", fontsize=7,
                    ha="center", va="bottom")  # fmt: skip
    ax.set_axis_off()
    fig.colorbar(im, ax=ax, shrink=0.8, label=f"|v| (cm/s);  $v_0$ = {v0:.1f} cm/s")
    return fig


def _cmap():
    import matplotlib

    return matplotlib.colormaps["viridis"].with_extremes(bad="black")


PLOT_FORMATS = ("png", "pdf", "svg")


def run_label(input_name: str | None, version: str | None) -> str:
    """The footer naming a run: input file name and granpiv version."""
    name = Path(str(input_name)).name if input_name else "unknown input"
    return f"{name}  ·  granpiv {version or '?'}"


def write_plots(
    res, out_dir: str | Path, *, fmt: str = "png", label: str | None = None
) -> list[Path]:
    """Write every analysis plot of one result into ``out_dir``; return the paths.

    ``res``: :class:`granpiv.analysis.results.Results`; ``fmt`` is png, pdf or svg;
    ``label`` (default: see :func:`make_plots`) is written in the footer of every figure.
    """
    if fmt not in PLOT_FORMATS:
        from granpiv.errors import InputError

        raise InputError(f"plot format must be one of {', '.join(PLOT_FORMATS)}, got {fmt!r}")
    figs = make_plots(res, label=label)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from granpiv.io.safe import atomic_output

    paths = []
    for name, fig in figs.items():
        p = out / f"{name}.{fmt}"
        with atomic_output(p) as tmp:  # a plot is complete or the old one stays
            fig.savefig(tmp, dpi=110, format=fmt)
        paths.append(p)
    return paths


def make_plots(res, *, label: str | None = None) -> dict:
    """Every analysis figure of one result (:class:`granpiv.analysis.results.Results`), by
    name (no suffix), each with the run's footer ``label`` (default: the result's input file
    and granpiv version, see :func:`run_label`)."""
    label = label or run_label(res.run.input or res.path, res.run.granpiv_version)
    en, jm, di, mo, dc = res.energy, res.jamming, res.distributions, res.montage, res.decay
    t, e = en.time, en.E_T_norm
    t_jam = float(jm.t_jam)
    figs = {
        "energy_linear.png": plot_energy(t, e, t_jam=t_jam),
        "energy_log.png": plot_energy(t, e, log=True, t_jam=t_jam),
    }
    figs["sigma_tau.png"] = plot_sigma(
        jm.tau,
        jm.sigma,
        predictions=jm.predictions_by_exponent(),
        fit=(
            float(jm.exponent),
            tuple(np.asarray(jm.exponent_ci).ravel()),
            float(jm.prefactor),
        ),
        fit_tau=tuple(np.asarray(jm.fit_tau).ravel()),
        preferred=float(jm.preferred_density_exponent),
    )
    figs["late_decay.png"] = plot_late_decay(
        t - t_jam,
        e,
        gamma=float(dc.gamma),
        gamma_ci=np.asarray(dc.gamma_ci).ravel(),
        prefactor=float(dc.prefactor),
        fit_range=tuple(np.asarray(dc.fit_range).ravel()),
    )
    for comp, edges, P, slopes in (
        ("x", di.edges_vx, di.P_vx, di.exp_slope_vx),
        ("y", di.edges_vy, di.P_vy, di.exp_slope_vy),
    ):
        figs[f"P_v{comp}.png"] = plot_distribution(
            edges, P, di.times, floor=di.floor, component=comp, slopes=slopes
        )
    scale = float(res.px_per_cm)
    figs["montage.png"] = plot_montage(
        mo.frames(),
        res.montage_u,
        res.montage_v,
        res.piv.x * scale,
        res.piv.y * scale,
        float(di.v0),
        mo.time,
        px_per_cm=scale if scale > 0 else None,
    )
    named = {}
    for name, fig in figs.items():
        fig.text(0.995, 0.003, label, ha="right", va="bottom", fontsize=6, color="0.35")
        named[Path(name).stem] = fig
    return named

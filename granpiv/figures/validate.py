"""The page of ``granpiv validate``: one self-contained ``index.html`` (no network).

Plots (PNG, embedded as data URIs): E_T/E0 of the PIV against the truth for every seed and
the experiment itself; maps of the u and v errors (cm/s) of one pair during the collision; a
peak-locking histogram of the sub-pixel part of the measured displacements (experiment and
twin); and a real frame beside a synthetic one with the binarization drawn over both, so the
reader sees that the twin looks like the video.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from granpiv._version import __version__


def _fig(w=5.2, h=3.6, ncols=1):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h), layout="constrained")
    return fig, [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def plot_energy_vs_truth(runs: list[dict], experiment: dict | None = None):
    """E_T/E0 (PIV, solid) and truth (dashed) for each seed; the experiment's own curve."""
    fig, (ax,) = _fig()
    for k, r in enumerate(runs):
        c = f"C{k}"
        ax.plot(r["t"], r["piv"], "-", color=c, lw=1.2, label=f"twin {k}: PIV")
        ax.plot(r["t"], r["truth"], "--", color=c, lw=1.0, label=f"twin {k}: truth")
    if experiment is not None:
        ax.plot(experiment["t"], experiment["e_norm"], "k.", ms=3, label="your video: PIV")
    ax.axvline(0, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("t − t0 (s)")
    ax.set_ylabel("$E_T/E_0$")
    ax.legend(frameon=False, fontsize=7)
    return fig


def plot_error_maps(x_cm, y_cm, du, dv, *, title: str):
    """Maps of u(PIV) − u(truth) and v(PIV) − v(truth), cm/s, diverging colours about 0."""
    fig, axes = _fig(4.4, 3.4, ncols=2)
    lim = float(np.nanmax(np.abs(np.r_[du[np.isfinite(du)], dv[np.isfinite(dv)], 1e-9])))
    for ax, d, name in zip(axes, (du, dv), ("u", "v"), strict=True):
        im = ax.pcolormesh(x_cm, y_cm, d, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="nearest")
        ax.set_aspect("equal")
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        ax.set_title(f"{name}(PIV) − {name}(truth)", fontsize=9)
        fig.colorbar(im, ax=ax, label="cm/s", shrink=0.8)
    fig.suptitle(title, fontsize=9)
    return fig


def plot_peak_locking(experiment: np.ndarray, twin: np.ndarray, twin_truth: np.ndarray):
    """Histograms of the sub-pixel part of displacements.

    Peak locking shows as a measured histogram more peaked at 0 (whole pixels) than the truth's
    of the same windows; the video's own histogram is drawn for comparison (its shape also
    reflects the flow itself).
    """
    fig, (ax,) = _fig()
    bins = np.linspace(-0.5, 0.5, 21)
    curves = ((experiment, "your video (PIV)", "k", "-"), (twin, "twin (PIV)", "C1", "-"),
              (twin_truth, "twin (truth)", "C1", "--"))  # fmt: skip
    for frac, label, c, ls in curves:
        if frac.size:
            ax.hist(frac, bins=bins, density=True, histtype="step", color=c, ls=ls, lw=1.4,
                    label=label)  # fmt: skip
    ax.set_xlabel("displacement − nearest whole pixel (px)")
    ax.set_ylabel("density")
    ax.legend(frameon=False, fontsize=8)
    return fig


def plot_frames(real: np.ndarray, synthetic: np.ndarray, real_bin, syn_bin):
    """A frame of the video beside the twin's, each with its binary outline drawn over it."""
    fig, axes = _fig(4.6, 3.6, ncols=2)
    for ax, img, b, name in zip(
        axes, (real, synthetic), (real_bin, syn_bin), ("your video", "twin"), strict=True
    ):
        ax.imshow(img, cmap="gray", interpolation="nearest")
        if b is not None:
            ax.contour(b.astype(float), levels=[0.5], colors="tab:orange", linewidths=0.5)
        ax.set_title(name, fontsize=9)
        ax.set_axis_off()
    return fig


def _table(rows: list[tuple], header: tuple) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _warnings(lines: list[str]) -> str:
    if not lines:
        return ""
    items = "".join(f"<li>{html.escape(w)}</li>" for w in lines)
    return f'<ul class="warnings">{items}</ul>'


def _reason(twin: dict) -> str:
    return f"; {twin['reason']}" if twin.get("reason") else ""


def write_page(path: str | Path, report: dict, images: dict[str, str]) -> None:
    """Write the self-contained page (``images``: caption -> data URI)."""
    from granpiv.io.safe import atomic_output

    real = report["realism"]
    rows = [(k, _fmt(v)) for k, v in real.items()]
    errs = [(k, _fmt(v["mean"]), _fmt(v["worst"])) for k, v in report["errors"].items()]
    figs = "".join(
        f'<figure><img alt="{html.escape(c)}" src="{u}"><figcaption>{html.escape(c)}'
        "</figcaption></figure>"
        for c, u in images.items()
    )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>granpiv validate: {html.escape(Path(report["video"]).name)}</title>
<style>
body {{ font-family: sans-serif; max-width: 1100px; margin: 1em auto; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
td, th {{ border: 1px solid #bbb; padding: 3px 8px; text-align: right; }}
th {{ background: #eee; }} td:first-child {{ text-align: left; font-family: monospace; }}
figure {{ display: inline-block; margin: 0.5em; }} img {{ max-width: 100%; }}
.warnings {{ color: #a40; }}
footer {{ color: #777; font-size: small; margin-top: 2em; }}
</style></head><body>
<h1>How accurate are the numbers of <code>{html.escape(Path(report["video"]).name)}</code>?</h1>
<p>The truth: {html.escape(report["twin"]["kind"])}, {report["twin"]["n_particles"]}
disks{html.escape(_reason(report["twin"]))}.
It was filmed with the look measured on frame {report.get("look_frame")} of your video and the
same camera, with {report["twin"]["seeds"]} render seeds, and analysed with exactly your
settings. The errors below are those of the method on images like yours, against a truth
known exactly (times in frames, displacements in px, the rest relative or as the quantity).</p>
{_warnings(report.get("warnings", []))}<h2>Measured look</h2>
{_table(rows, ("quantity", "value"))}
<h2>Errors (PIV − truth)</h2>
{_table(errs, ("error", "mean over seeds", "worst seed"))}
<h2>Plots</h2>
{figs}
<footer>granpiv {html.escape(__version__)} · {html.escape(str(report["video"]))} ·
definitions in granpiv.validate</footer>
</body></html>
"""
    with atomic_output(path) as tmp:
        Path(tmp).write_text(page, encoding="utf-8")


def make_page(report: dict, data: dict, path: str | Path) -> None:
    """Draw the plots of :func:`granpiv.validate.page_data` and write the page."""
    em = data["error_map"]
    images = {
        "E_T/E0: PIV against the truth (twins) and your video's PIV": _png(
            plot_energy_vs_truth(data["runs"], data["experiment"])
        ),
        f"velocity errors of one pair, t − t0 = {em['t']:.3f} s (twin 0)": _png(
            plot_error_maps(
                em["x_cm"],
                em["y_cm"],
                em["du"],
                em["dv"],
                title="valid windows at least a quarter full",
            )  # fmt: skip
        ),
        "peak locking: sub-pixel part of the displacements": _png(
            plot_peak_locking(**data["peak_locking"])
        ),
        "your frame and the twin's, binarized as the analysis does": _png(
            plot_frames(**data["frames"])
        ),
    }
    write_page(path, report, images)

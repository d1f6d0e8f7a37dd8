"""The experiment against its twin (``granpiv twin --plots``): E_T/E0, Σ(τ) and the fronts.

Input: the dictionary of :func:`granpiv.synth.twin.read_twin`.  Figures are built on
:class:`matplotlib.figure.Figure` (no pyplot state), safe in batch jobs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

EXP_STYLE = {"color": "k", "marker": "o", "ms": 3, "lw": 0.8, "label": "experiment (PIV)"}
TWIN_STYLE = {"color": "tab:red", "lw": 1.4, "label": "twin (MD)"}


def plot_twin(data: dict):
    """Three panels: E_T/E0 (and the twin's E_R/E0) against t; Σ against τ = t/t_jam (each
    with its own t_jam, log-log); the jamming fronts' x against t.  Returns the figure."""
    from matplotlib.figure import Figure

    tw, ex = data["twin"], data["experiment"]
    fig = Figure(figsize=(12.0, 3.8), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    t = tw["time"]
    tj_t = float(tw["attrs"]["t_jam"])
    tj_e = float(ex["attrs"]["t_jam"]) if ex else float("nan")

    if ex and "E_T_norm" in ex:
        a.plot(ex["time"], ex["E_T_norm"], **EXP_STYLE)
    a.plot(t, tw["E_T_norm"], **TWIN_STYLE)
    a.plot(t, tw["E_R_norm"], color="tab:red", ls="--", lw=1.0, label="twin $E_R/E_0$")
    for tj, col in ((tj_e, "k"), (tj_t, "tab:red")):
        if np.isfinite(tj):
            a.axvline(tj, color=col, ls=":", lw=0.8)
    a.axvline(0.0, color="0.6", lw=0.6)
    a.set_xlabel("t − t0 (s)")
    a.set_ylabel("$E_T / E_0$")
    a.set_title("energy (dotted: $t_{jam}$)", fontsize=9)
    a.legend(frameon=False, fontsize=8)

    def sigma_tau(tt, e, tj):
        if not np.isfinite(tj) or tj <= 0:
            return np.zeros(0), np.zeros(0)
        tau, s = tt / tj, 1.0 - e
        ok = (tau > 0) & (s > 0)
        return tau[ok], s[ok]

    if ex and "E_T_norm" in ex:
        x, y = sigma_tau(ex["time"], ex["E_T_norm"], tj_e)
        if x.size:
            b.loglog(x, y, "o", ms=3, color="k", label="experiment")
    x, y = sigma_tau(t, tw["E_T_norm"], tj_t)
    if x.size:
        b.loglog(x, y, color="tab:red", lw=1.4, label="twin")
        ref = np.array([0.2, 1.0])
        b.loglog(ref, 0.5 * ref**1.5, color="0.5", ls="--", lw=0.8, label=r"$\propto\tau^{3/2}$")
    b.set_xlabel(r"$\tau = t / t_{jam}$")
    b.set_ylabel(r"$\Sigma = 1 - E_T/E_0$")
    b.set_title(r"$\Sigma(\tau)$", fontsize=9)
    b.legend(frameon=False, fontsize=8)

    for side, ls in (("front_left", "-"), ("front_right", "--")):
        if ex and side in ex:
            c.plot(ex["time"], ex[side], color="k", ls=ls, marker="o", ms=2, lw=0.8,
                   label=f"experiment {side[6:]}")  # fmt: skip
        c.plot(t, tw[side], color="tab:red", ls=ls, lw=1.4, label=f"twin {side[6:]}")
    c.set_xlabel("t − t0 (s)")
    c.set_ylabel("front x (cm)")
    c.set_title("jamming fronts", fontsize=9)
    c.legend(frameon=False, fontsize=8)
    hi = max(v for v in (2.5 * tj_e, 2.5 * tj_t, 0.05) if np.isfinite(v))
    c.set_xlim(-0.01, min(hi, float(t[-1])))
    return fig


def write_twin_plot(data: dict, out_dir, *, fmt: str = "png", overwrite: bool = True) -> Path:
    """Write ``twin_comparison.<fmt>`` (png, pdf or svg) into ``out_dir``, atomically (an
    existing plot is replaced only with ``overwrite``); return its path."""
    from granpiv.io.safe import atomic_output

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"twin_comparison.{fmt}"
    fig = plot_twin(data)
    with atomic_output(path, overwrite=overwrite) as tmp:
        fig.savefig(tmp, dpi=120, format=fmt)
    return path


def twin_as_simulation(path, exp: dict) -> dict:
    """A twin file (``granpiv twin``) as the "direct simulation" of its experiment ``exp``
    (:func:`granpiv.figures.experiment.load_result`): the keys of the synthetic experiments'
    simulation records the figures and :mod:`granpiv.figures.measures` read.

    Energies are the twin's (E0: its measured pre-contact E_T; ``E_T_norm_md_start`` is its
    E_T/E0 at the last frame before the experiment's t0, the first frame in which the clusters
    touch, so contact lies between the two); ``t_jam`` by analyze's share definition (the
    twin's own), ``t_jam_front`` from the twin's fronts on the experiment's pre-contact
    geometry; the velocities at the last pre-contact frame, 0.5 s and 9 s (clipped to the
    run) for Fig. 8.
    """
    import h5py

    from granpiv.figures.measures import piv_t_jam_front
    from granpiv.synth.twin import read_twin

    d = read_twin(path)
    tw = d["twin"]
    t = np.asarray(tw["time"], dtype=np.float64)
    pre = np.flatnonzero(t < 0)
    idx = [int(pre[-1]) if pre.size else 0] + [int(np.argmin(np.abs(t - w))) for w in (0.5, 9.0)]
    with h5py.File(path, "r") as f:
        vel = np.stack([f["twin"]["velocities_cm_s"][i] for i in idx])
        pos0 = f["twin"]["positions_cm"][0]
    E0 = float(tw["attrs"]["E0"])
    fronts = (t, np.asarray(tw["front_left"]), np.asarray(tw["front_right"]))
    return {
        "time": t, "is_frame": np.ones(t.size, bool), "E_T": np.asarray(tw["E_T"]),
        "E_R": np.asarray(tw["E_R"]), "E0": E0, "t_jam": float(tw["attrs"]["t_jam"]),
        "t_jam_front": piv_t_jam_front(exp, fronts), "front_left": fronts[1],
        "front_right": fronts[2], "v0": float(tw["attrs"]["v0"]),
        "x_contact": float(exp["result"].geometry.x_contact),
        "E_T_norm_md_start": float(tw["E_T_norm"][idx[0]]),
        "dist_time": t[idx], "dist_velocities": vel, "snap_positions": pos0[None],
        "md_seconds": float(tw["attrs"].get("run_seconds", np.nan)), "kind": "twin",
        "path": str(path),
    }  # fmt: skip

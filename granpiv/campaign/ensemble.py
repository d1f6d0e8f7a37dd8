"""``granpiv ensemble``'s file: result files in, averages over the experiments out.

:func:`read_member` takes what the averages need from one result (small arrays), checks in
:func:`incompatibilities` that the members were analysed with the same definitions (v0,
jamming thresholds, fit ranges, distribution bins and times), :func:`compute_ensemble`
averages them with :mod:`granpiv.analysis.ensemble`, and :func:`write_ensemble` writes
``ENSEMBLE.h5``:

- ``/ensemble/energy``: ``time`` (s from each member's t0, on the common grid over the range
  all members cover), ``E_T_norm_mean``, ``E_T_norm_sd``, ``E_T_norm_min``,
  ``E_T_norm_max``, ``n``;
- ``/ensemble/jamming``: ``tau`` (t / each member's own t_jam), ``sigma_mean``,
  ``sigma_sd``, ..., and as attributes the ensemble's Sigma exponent with its interval
  (fitted to the mean curve over ``fit_tau``) and the members' own exponents;
- ``/ensemble/decay``: ``time_after_jam`` (s), ``E_T_norm_mean``, ... and gamma with its
  interval;
- ``/ensemble/distributions``: ``P_vx_mean``/``_sd`` and ``P_vy_mean``/``_sd`` of shape
  (times, bins) pooled over the members (each weighs the same) at the configured times;
- root attributes naming the members (``member_labels``, ``member_paths``,
  ``member_input_sha256``, JSON ``members``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import FormatError, GranpivError, InputError

#: config keys whose values must agree between members (the definitions the averages assume)
COMPATIBLE_KEYS = (
    ("geometry", "v0_pairs"),
    ("jamming", "velocity_fraction"),
    ("jamming", "jammed_fraction"),
    ("jamming", "fit_tau"),
    ("jamming", "phi_j"),
    ("energy", "plateau_pairs"),
    ("decay", "fit_range"),
    ("distributions", "times"),
    ("distributions", "bins"),
    ("distributions", "v_max"),
)
#: ``report ENSEMBLE.h5 --json``'s top-level keys
JSON_KEYS = ("sigma_exponent", "sigma_exponent_ci", "gamma", "gamma_ci", "n_members")


def _s(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def read_member(path: str | Path) -> dict[str, Any]:
    """What the ensemble needs from one finished result file."""
    from granpiv.analysis.results import is_video_result, read_result
    from granpiv.io.results import open_result

    p = Path(path)
    with open_result(p) as f:
        if not is_video_result(f):
            raise FormatError(f"{p} is not a result of one video (no /energy, /jamming)")
        r = read_result(f)
    en, jm, di = r.energy, r.jamming, r.distributions
    label = r.run.campaign_label
    return {
        "label": label if label is not None else p.name.removesuffix(".result.h5"),
        "path": str(p.resolve()),
        "input_sha256": r.run.input_sha256 or "unknown",
        "config": r.config or {},
        "t": en.time,
        "E_T_norm": en.E_T_norm,
        "tau": jm.tau,
        "sigma": jm.sigma,
        "t_jam": float(jm.t_jam),
        "t_jam_definition": r.summary["t_jam_definition"],
        "fit_tau": tuple(np.asarray(jm.fit_tau, dtype=float).ravel()),
        "dt": float(np.median(r.piv.dt)),
        "edges": di.edges_vx,
        "dist_times": di.times,
        "P_vx": di.P_vx,
        "P_vy": di.P_vy,
        "summary": r.summary,
    }


def _get(cfg: dict, sec: str, key: str):
    return cfg.get(sec, {}).get(key, "(not recorded)")


def incompatibilities(members: Sequence[dict]) -> list[str]:
    """The settings (:data:`COMPATIBLE_KEYS`), t_jam's definition (``[jamming] t_jam``, as
    each result stored it) and the distribution bins on which the members differ, one line
    each."""
    out = []
    defs = [m.get("t_jam_definition", "share") for m in members]
    if any(d != defs[0] for d in defs[1:]):
        shown = ", ".join(f"{m['label']}={d}" for m, d in zip(members, defs, strict=True))
        out.append(f"jamming.t_jam (t_jam's definition) differs ({shown})")
    for sec, key in COMPATIBLE_KEYS:
        vals = [_get(m["config"], sec, key) for m in members]
        if any(v != vals[0] for v in vals[1:]):
            shown = ", ".join(f"{m['label']}={v}" for m, v in zip(members, vals, strict=True))
            out.append(f"{sec}.{key} differs ({shown})")
    edges = [np.asarray(m["edges"]) for m in members]
    if any(e.shape != edges[0].shape or not np.allclose(e, edges[0]) for e in edges[1:]):
        out.append("the velocity-distribution bins differ")
    return out


def _stats_dict(st, prefix: str) -> dict:
    return {
        f"{prefix}_mean": st.mean,
        f"{prefix}_sd": st.sd,
        f"{prefix}_min": st.min,
        f"{prefix}_max": st.max,
    }


def compute_ensemble(members: Sequence[dict], *, allow_mixed: bool = False) -> dict[str, Any]:
    """Average the members (see the module docstring); returns the groups to write.

    Raises
    ------
    InputError
        Fewer than one member, incompatible settings (unless ``allow_mixed``: then they are
        listed in ``flags``), a member without t_jam, or no common time range.
    """
    from granpiv.analysis import ensemble as ens

    if not members:
        raise InputError("an ensemble needs at least one result file")
    sha = [m["input_sha256"] for m in members]
    flags = incompatibilities(members)
    if flags and not allow_mixed:
        raise InputError(
            "the members were analysed with different settings: "
            + "; ".join(flags)
            + " (use --allow-mixed to average them anyway, flagged in the file)"
        )
    dup = sorted({s for s in sha if sha.count(s) > 1 and s != "unknown"})
    notes = [f"the same input ({s[:12]}...) is a member more than once" for s in dup]
    missing = [m["label"] for m in members if not (np.isfinite(m["t_jam"]) and m["t_jam"] > 0)]
    if missing:
        raise InputError(f"no t_jam in {', '.join(missing)}: Sigma(tau) cannot be averaged")

    energy = ens.curve_stats([m["t"] for m in members], [m["E_T_norm"] for m in members])
    jam = ens.curve_stats([m["tau"] for m in members], [m["sigma"] for m in members])
    fit_tau = members[0]["fit_tau"]
    try:
        sfit = ens.sigma_exponent(jam.grid, jam.mean, fit_tau=fit_tau)
        s_exp, s_ci, s_n = sfit.exponent, sfit.exponent_ci, sfit.n
    except GranpivError as exc:
        notes.append(f"Sigma fit: {exc}")
        s_exp, s_ci, s_n = float("nan"), (float("nan"),) * 2, 0
    after = [m["t"] - m["t_jam"] for m in members]
    t_jam_mean = float(np.mean([m["t_jam"] for m in members]))
    dt = float(np.median([m["dt"] for m in members]))
    dec = ens.curve_stats(after, [m["E_T_norm"] for m in members], lo=0.0)
    fr = members[0]["config"].get("decay", {}).get("fit_range") or None
    try:
        dfit = ens.decay_gamma(dec.grid, dec.mean, t_jam=t_jam_mean, dt=dt, fit_range=fr)
        gamma, g_ci, g_range, g_n = dfit.gamma, dfit.gamma_ci, dfit.fit_range, dfit.fit.n
    except GranpivError as exc:
        notes.append(f"late decay: {exc}")
        gamma, g_ci, g_range, g_n = float("nan"), (float("nan"),) * 2, (float("nan"),) * 2, 0
    k = min(np.asarray(m["P_vx"]).shape[0] for m in members)
    dist: dict[str, Any] = {"edges": np.asarray(members[0]["edges"])}
    for comp in ("P_vx", "P_vy"):
        means, sds = [], []
        for i in range(k):
            st = ens.pooled_distribution([m[comp][i] for m in members], dist["edges"])
            means.append(st.mean)
            sds.append(st.sd)
        nb = dist["edges"].size - 1
        dist[f"{comp}_mean"] = np.asarray(means).reshape(k, nb)
        dist[f"{comp}_sd"] = np.asarray(sds).reshape(k, nb)
    dist["times_mean"] = np.mean([np.asarray(m["dist_times"])[:k] for m in members], axis=0)
    dist["times_sd"] = np.std([np.asarray(m["dist_times"])[:k] for m in members], axis=0)

    def member_value(key):
        return np.array([np.nan if m["summary"][key] is None else m["summary"][key]
                         for m in members], dtype=float)  # fmt: skip

    return {
        "energy": {"time": energy.grid, **_stats_dict(energy, "E_T_norm"), "n": energy.n},
        "jamming": {"tau": jam.grid, **_stats_dict(jam, "sigma"), "n": jam.n},
        "decay": {"time_after_jam": dec.grid, **_stats_dict(dec, "E_T_norm"), "n": dec.n},
        "distributions": dist,
        "attrs": {
            "sigma_exponent": s_exp,
            "sigma_exponent_ci": tuple(s_ci),
            "sigma_exponent_n": s_n,
            "fit_tau": tuple(fit_tau),
            "gamma": gamma,
            "gamma_ci": tuple(g_ci),
            "gamma_fit_range": tuple(g_range),
            "t_jam_mean": t_jam_mean,
            "t_jam_sd": float(np.std([m["t_jam"] for m in members], ddof=1))
            if len(members) > 1
            else 0.0,
            "member_sigma_exponent": member_value("sigma_exponent"),
            "member_gamma": member_value("gamma"),
            "member_t_jam": np.array([m["t_jam"] for m in members]),
            "member_E0": member_value("E0"),
            "n_members": len(members),
            "flags": flags,
            "notes": notes,
            "warnings": _fit_warnings(s_exp, s_ci, gamma, g_ci, g_range, g_n),
        },
    }


def _fit_warnings(s_exp, s_ci, gamma, g_ci, g_range, g_n) -> list[str]:
    """What the ensemble's fits cannot support (:mod:`granpiv.analysis.warnings`, as for
    one video)."""
    from granpiv.analysis.warnings import decay_warnings, fit_warnings

    out = fit_warnings("ensemble Sigma exponent", s_exp, s_ci)
    out += fit_warnings("ensemble late decay gamma", gamma, g_ci)
    out += [f"ensemble {w}" for w in decay_warnings(gamma, g_range, g_n)]
    for name, v, ci in (("Sigma exponent", s_exp, s_ci), ("late decay gamma", gamma, g_ci)):
        if np.isfinite(v) and not np.all(np.isfinite(ci)):
            out.append(f"ensemble {name} = {v:.3g} has no 95 % interval: not a measurement")
    return out


_UNITS = {
    "time": "s from each member's t0",
    "tau": "1 (t / each member's t_jam)",
    "time_after_jam": "s (t - each member's t_jam)",
    "edges": "1 (v/v0)",
    "n": "members",
    "times_mean": "s from t0",
    "times_sd": "s",
}


def write_ensemble(
    out: str | Path, ens: dict, members: Sequence[dict], *, overwrite: bool = False
) -> Path:
    """Write ``ENSEMBLE.h5`` (atomically; an existing file only with ``overwrite``)."""
    import h5py

    from granpiv._version import __version__
    from granpiv.io.provenance import run_provenance, utc_now
    from granpiv.io.safe import atomic_output, check_output

    path = check_output(
        out, overwrite=overwrite, inputs=[m["path"] for m in members], what="ensemble file"
    )
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["granpiv_version"] = __version__
        f.attrs["kind"] = "ensemble"
        for k, v in run_provenance().items():
            f.attrs[k] = v
        f.attrs["member_labels"] = [m["label"] for m in members]
        f.attrs["member_paths"] = [m["path"] for m in members]
        f.attrs["member_input_sha256"] = [m["input_sha256"] for m in members]
        f.attrs["members"] = json.dumps(
            [{k: m[k] for k in ("label", "path", "input_sha256")} for m in members]
        )
        g = f.create_group("ensemble")
        for name in ("energy", "jamming", "decay", "distributions"):
            sub = g.create_group(name)
            for key, arr in ens[name].items():
                d = sub.create_dataset(key, data=np.asarray(arr))
                default = "1 (per unit v/v0)" if key.startswith("P_") else "1"
                d.attrs["units"] = _UNITS.get(key, default)
        a = ens["attrs"]
        for key in ("sigma_exponent", "sigma_exponent_ci", "sigma_exponent_n", "fit_tau",
                    "member_sigma_exponent"):  # fmt: skip
            g["jamming"].attrs[key] = np.asarray(a[key]) if isinstance(a[key], tuple) else a[key]
        for key in ("gamma", "gamma_ci", "gamma_fit_range", "member_gamma"):
            g["decay"].attrs[key] = np.asarray(a[key]) if isinstance(a[key], tuple) else a[key]
        g["decay"].attrs["gamma_fit_range_units"] = "s after t_jam"
        for key in ("t_jam_mean", "t_jam_sd", "member_t_jam", "member_E0", "n_members"):
            g.attrs[key] = a[key]
        g.attrs["flags"] = json.dumps(a["flags"])
        g.attrs["notes"] = json.dumps(a["notes"])
        g.attrs["warnings"] = json.dumps(a["warnings"])
        f.attrs["finished_utc"] = utc_now()
        f.attrs["complete"] = True
    return path


def is_ensemble(path: str | Path) -> bool:
    """Whether ``path`` is an ensemble file (``granpiv report`` shows those differently)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "ensemble" in f and _s(f.attrs.get("kind", "")) == "ensemble"
    except OSError:
        return False


def _f(x):
    v = float(x)
    return v if np.isfinite(v) else None


def ensemble_summary(path: str | Path) -> dict[str, Any]:
    """The summary of an ensemble file, JSON-safe (NaN becomes None)."""
    import h5py

    with h5py.File(path, "r") as f:
        if not f.attrs.get("complete", False):
            raise FormatError(f"{path} is not a complete ensemble file")
        g = f["ensemble"]
        j, d = g["jamming"].attrs, g["decay"].attrs
        return {
            "sigma_exponent": _f(j["sigma_exponent"]),
            "sigma_exponent_ci": [_f(v) for v in np.asarray(j["sigma_exponent_ci"]).ravel()],
            "gamma": _f(d["gamma"]),
            "gamma_ci": [_f(v) for v in np.asarray(d["gamma_ci"]).ravel()],
            "n_members": int(g.attrs["n_members"]),
            "fit_tau": [float(v) for v in np.asarray(j["fit_tau"]).ravel()],
            "gamma_fit_range": [_f(v) for v in np.asarray(d["gamma_fit_range"]).ravel()],
            "t_jam_mean": _f(g.attrs["t_jam_mean"]),
            "t_jam_sd": _f(g.attrs["t_jam_sd"]),
            "member_sigma_exponent": [_f(v) for v in np.asarray(j["member_sigma_exponent"])],
            "member_gamma": [_f(v) for v in np.asarray(d["member_gamma"])],
            "members": json.loads(_s(f.attrs["members"])),
            "flags": json.loads(_s(g.attrs["flags"])),
            "notes": json.loads(_s(g.attrs["notes"])),
            "warnings": json.loads(_s(g.attrs.get("warnings", "[]"))),
            "common_time_range_s": [
                _f(g["energy"]["time"][0]),
                _f(g["energy"]["time"][-1]),
            ],
        }


def read_ensemble_plot_data(path: str | Path) -> dict[str, Any]:
    """The ensemble file's groups as arrays (small), for :mod:`granpiv.figures.campaign`."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["ensemble"]
        data = {name: {k: g[name][k][()] for k in g[name]} for name in g}
    data["summary"] = ensemble_summary(path)
    return data


def format_ensemble(s: dict) -> str:
    """The human-readable summary ``granpiv report ENSEMBLE.h5`` prints."""

    def ci(c):
        return "(n/a)" if not c or None in c else f"[{c[0]:.3g}, {c[1]:.3g}]"

    def num(v, fmt="{:.3g}"):
        return "n/a" if v is None else fmt.format(v)

    lines = [
        f"members             {s['n_members']}: " + ", ".join(m["label"] for m in s["members"]),
        f"common time range   {num(s['common_time_range_s'][0], '{:+.4f}')} to "
        f"{num(s['common_time_range_s'][1], '{:+.4f}')} s from t0",
        f"t_jam               {num(s['t_jam_mean'], '{:.4f}')} +- "
        f"{num(s['t_jam_sd'], '{:.4f}')} s (mean +- sd of the members)",
        f"Sigma exponent      {num(s['sigma_exponent'])} {ci(s['sigma_exponent_ci'])} (95 %, "
        f"fit of the mean Sigma over tau in {s['fit_tau']}); members: "
        + ", ".join(num(v) for v in s["member_sigma_exponent"]),
        f"late decay gamma    {num(s['gamma'])} {ci(s['gamma_ci'])} (95 %, over t - t_jam "
        f"in {ci(s['gamma_fit_range'])} s); members: "
        + ", ".join(num(v) for v in s["member_gamma"]),
    ]
    lines += [f"flag: {x}" for x in s["flags"]]
    lines += [f"note: {x}" for x in s["notes"]]
    lines += [f"WARNING: {x}" for x in s["warnings"]]
    return "\n".join(lines)


def report_ensemble(
    path: str | Path,
    *,
    as_json: bool,
    plots: str | None,
    echo: Callable[[str], None],
    overwrite: bool = False,
    fmt: str = "png",
) -> None:
    """``granpiv report ENSEMBLE.h5 [--json] [--plots DIR [--overwrite]]``."""
    if plots:
        check_ensemble_plots(plots, overwrite=overwrite, inputs=[path], fmt=fmt)
    s = ensemble_summary(path)
    if as_json:
        out = {k: s[k] for k in JSON_KEYS}
        out["warnings"] = s["warnings"]
        out["details"] = {k: v for k, v in s.items() if k not in (*JSON_KEYS, "warnings")}
        echo(json.dumps(out, indent=2))
    else:
        echo(format_ensemble(s))
    if plots:
        written = write_ensemble_plots(path, plots, overwrite=overwrite, fmt=fmt)
        if not as_json:
            echo(f"plots: {len(written)} {fmt.upper()} files in {plots}")


def check_ensemble_plots(plots_dir, *, overwrite: bool, inputs=(), fmt: str = "png") -> Path:
    """Refuse a plot folder that is (inside) an input or already holds ensemble plots,
    unless ``overwrite`` (before any work)."""
    from granpiv.figures.campaign import ENSEMBLE_PLOTS
    from granpiv.io.safe import check_folder_output

    names = [f"{n}.{fmt}" for n in ENSEMBLE_PLOTS]
    return check_folder_output(plots_dir, names=names, overwrite=overwrite, inputs=inputs)


def write_ensemble_plots(
    path: str | Path, plots_dir: str | Path, *, overwrite: bool = False, fmt: str = "png"
) -> list[Path]:
    """The ensemble file's plots (png, pdf or svg) into ``plots_dir``, each file atomically
    (rendered beside, moved into place when all are done); an existing plot only with
    ``overwrite``.  Returns the final paths."""
    from granpiv.figures.campaign import ensemble_plots
    from granpiv.io.safe import atomic_files

    check_ensemble_plots(plots_dir, overwrite=overwrite, inputs=[path], fmt=fmt)
    data = read_ensemble_plot_data(path)
    with atomic_files(plots_dir, overwrite=overwrite) as tmp:
        names = [p.name for p in ensemble_plots(data, tmp, fmt=fmt)]
    return [Path(plots_dir) / n for n in names]


def campaign_members(folder: str | Path) -> list[Path]:
    """The finished results of a campaign folder (``summary.json``'s ok rows, else every
    ``*.result.h5``)."""
    d = Path(folder)
    if not d.is_dir():
        raise InputError(f"campaign folder not found: {d}")
    sj = d / "summary.json"
    if sj.exists():
        rows = json.loads(sj.read_text(encoding="utf-8")).get("videos", [])
        paths = [d / r["result"] for r in rows if r.get("status") == "ok" and r.get("result")]
    else:
        paths = sorted(d.glob("*.result.h5"))
    if not paths:
        raise InputError(f"no finished results in the campaign folder {d}")
    return paths


def build_ensemble(
    results: Sequence[str | Path],
    out: str | Path,
    *,
    overwrite: bool = False,
    allow_mixed: bool = False,
) -> Path:
    """Read the members, average them and write ``out``; returns its path."""
    from granpiv.io.safe import check_output

    if not results:
        raise InputError("give result files or --campaign DIR")
    check_output(out, overwrite=overwrite, inputs=list(results), what="ensemble file")
    members = [read_member(p) for p in results]
    ens = compute_ensemble(members, allow_mixed=allow_mixed)
    return write_ensemble(out, ens, members, overwrite=overwrite)

"""The numbers the figures state, computed from analysed experiments and their simulations.

No matplotlib here.  Each experiment is a dict of :func:`granpiv.figures.experiment.
load_experiment` (``result``: :func:`granpiv.analysis.results.read_result`, ``config``, ``sim``).

Definitions (DESIGN §6; every exponent states its range and comes with a sensitivity band):

* t_jam, "share": the jammed share of the mass reaches ``[jamming] jammed_fraction`` (the
  pipeline's t_jam).  "front": both jamming fronts have reached their cluster's rear edge
  (:func:`granpiv.analysis.jamming.t_jam_front`, the paper's "when the jamming front has
  encompassed all of the particles").
* Σ exponent: power law of Σ = 1 − E_T/E0 against τ = t/t_jam over a τ range.
* γ: power law of E_T/E0 against t − t_jam from a start s to the end of the video.
"""

from __future__ import annotations

import numpy as np

from granpiv.errors import GranpivError, InputError

#: The τ ranges of the Σ sensitivity band: from SIGMA_BAND_LO (about two frames of a
#: 100 frames/s video when t_jam ≈ 0.15 s) to each of SIGMA_BAND_HI.
SIGMA_BAND_LO = 0.1
SIGMA_BAND_HI = (0.3, 0.5, 0.8, 1.0)
#: Fit starts of the γ sensitivity band, s after t_jam (issue 16: "from 0 to 2 s after t_jam");
#: 0 means the first pair after t_jam.
GAMMA_BAND_STARTS = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0)
#: A γ range shorter than this ratio hi/lo (less than half a decade) is not fitted.
GAMMA_MIN_DECADE_RATIO = 3.0
#: Floor of the paper's Fig. 8 distributions (one particle in one bin), quoted for comparison.
PAPER_FLOOR = 6e-2


def _num(x) -> float | None:
    v = float(x)
    return v if np.isfinite(v) else None


def piv_t_jam_front(exp: dict, fronts: tuple | None = None) -> float:
    """The "front" t_jam (s) of an analysed experiment, from its fronts and geometry.

    The rear edges are the clusters' centroids at the contact frame minus/plus their
    semi-axis along the motion (``/geometry``); the rear moves with its cluster's mean
    pre-contact velocity; a front (a window-column centre) has reached the edge within half
    a PIV window.  ``fronts``: other ``(time, front_left, front_right)`` on the same geometry
    (a twin's), instead of the result's.
    """
    from granpiv.analysis.jamming import t_jam_front

    r = exp["result"]
    g, jm = r.geometry, r.jamming
    t, fl, fr = fronts if fronts is not None else (jm.time, jm.front_left, jm.front_right)
    side = [s.decode() if isinstance(s, bytes) else str(s) for s in g.side]
    il, ir = side.index("left"), side.index("right")
    half_window = 0.5 * float(exp["config"]["piv"]["window"]) / float(r.px_per_cm)
    return t_jam_front(
        t, fl, fr,
        rear_left=float(g.x_cm[il] - g.a_cm[il]),
        rear_right=float(g.x_cm[ir] + g.a_cm[ir]),
        u_left=float(g.mean_u[il]), u_right=float(g.mean_u[ir]), tolerance=half_window,
    ).t_jam  # fmt: skip


def t_jam_of(exp: dict, kind: str, who: str = "piv") -> float:
    """t_jam (s) of one experiment: ``kind`` "share" or "front", ``who`` "piv" or "md"."""
    if kind not in ("share", "front") or who not in ("piv", "md"):
        raise InputError(f"t_jam kind {kind!r} / source {who!r}: use share|front and piv|md")
    if who == "md":
        s = exp.get("sim")
        return (
            float("nan") if s is None else float(s["t_jam" if kind == "share" else "t_jam_front"])
        )
    jm = exp["result"].jamming  # both stored by the pipeline ([jamming] t_jam picks "t_jam")
    if kind == "share":  # a result of an older revision: its t_jam is the share's
        return float(jm.t_jam_share)
    if jm.t_jam_front is not None:
        return float(jm.t_jam_front)
    return piv_t_jam_front(exp)  # not recorded by an older revision


def sigma_curve(exp: dict, who: str) -> tuple[np.ndarray, np.ndarray]:
    """(t s, Σ) of an experiment's PIV (``who="piv"``) or of its simulation (``"md"``)."""
    if who == "piv":
        en = exp["result"].energy
        return np.asarray(en.time), 1.0 - np.asarray(en.E_T_norm)
    s = exp["sim"]
    return np.asarray(s["time"]), 1.0 - np.asarray(s["E_T"]) / float(s["E0"])


def sigma_fit(t, sigma, t_jam: float, tau_range):
    """Power law of Σ against τ = t/t_jam over ``tau_range`` (a PowerLawFit)."""
    from granpiv.analysis.fits import power_law_fit

    if not (np.isfinite(t_jam) and t_jam > 0):
        raise InputError("t_jam is undefined: the jamming front never swept the clusters")
    return power_law_fit(np.asarray(t) / t_jam, sigma, x_range=tuple(tau_range))


def _fit_entry(rng, fn) -> dict:
    try:
        f = fn()
        return {"range": [float(v) for v in rng], "exponent": _num(f[0]),
                "ci": [_num(v) for v in f[1]], "n": int(f[2])}  # fmt: skip
    except GranpivError as exc:
        return {"range": [float(v) for v in rng], "exponent": None, "ci": [None, None],
                "n": 0, "note": str(exc)}  # fmt: skip


def sigma_band(exps: list[dict], *, kind: str, who: str) -> list[dict]:
    """Σ exponent of the runs pooled (every run's Σ against its own τ), per τ range.

    Returns a list of ``{range: [lo, hi], exponent, ci, n, t_jam, source}`` over
    ``[SIGMA_BAND_LO, hi]`` for each ``hi`` of SIGMA_BAND_HI.
    """
    taus, sig = [], []
    for e in exps:
        tj = t_jam_of(e, kind, who)
        if np.isfinite(tj) and tj > 0:
            t, s = sigma_curve(e, who)
            taus.append(t / tj)
            sig.append(s)
    tau = np.concatenate(taus) if taus else np.zeros(0)
    s = np.concatenate(sig) if sig else np.zeros(0)
    out = []
    for hi in SIGMA_BAND_HI:
        rng = (SIGMA_BAND_LO, hi)

        def fit(rng=rng):
            from granpiv.analysis.fits import power_law_fit

            f = power_law_fit(tau, s, x_range=rng)
            return f.exponent, f.exponent_ci, f.n

        out.append({**_fit_entry(rng, fit), "t_jam": kind, "source": who})
    return out


def gamma_band(exps: list[dict], *, kind: str = "share", who: str = "piv") -> list[dict]:
    """γ of the runs pooled (E_T/E0 against t − t_jam of each run), per fit start.

    Returns ``{range: [start, end], exponent (γ), ci, n, t_jam, source}`` for each start of
    GAMMA_BAND_STARTS (end: the shortest run's last delay); a range shorter than
    GAMMA_MIN_DECADE_RATIO is reported with ``exponent`` None and a note.
    """
    from granpiv.analysis.decay import PER_DECADE
    from granpiv.analysis.fits import power_law_fit

    xs, ys, dts = [], [], []
    for e in exps:
        tj = t_jam_of(e, kind, who)
        if not np.isfinite(tj):
            continue
        if who == "piv":
            en = e["result"].energy
            t, y = np.asarray(en.time), np.asarray(en.E_T_norm)
        else:
            s = e["sim"]
            fr = s["is_frame"].astype(bool)
            t, y = np.asarray(s["time"])[fr], np.asarray(s["E_T"])[fr] / float(s["E0"])
        xs.append(t - tj)
        ys.append(y)
        dts.append(float(np.median(np.diff(t))))
    out = []
    if not xs:
        return [{"range": [s, None], "exponent": None, "ci": [None, None], "n": 0,
                 "note": "t_jam undefined", "t_jam": kind, "source": who}
                for s in GAMMA_BAND_STARTS]  # fmt: skip
    x, y = np.concatenate(xs), np.concatenate(ys)
    end = min(float(np.max(a)) for a in xs)
    for start in GAMMA_BAND_STARTS:
        lo = max(start, max(dts))
        rng = (lo, end)

        def fit(rng=rng):
            if rng[1] < GAMMA_MIN_DECADE_RATIO * rng[0]:
                raise InputError(f"range {rng[0]:.3g}–{rng[1]:.3g} s is shorter than half a "
                                 "decade")  # fmt: skip
            f = power_law_fit(x, y, x_range=rng, per_decade=PER_DECADE)
            lo_, hi_ = f.exponent_ci
            return -f.exponent, (-hi_, -lo_), f.n

        out.append({**_fit_entry(rng, fit), "start_s": float(start), "t_jam": kind,
                    "source": who})  # fmt: skip
    return out


def front_speeds(exp: dict) -> dict:
    """The measured front speeds (cm/s) against v0 and the mass-conservation prediction."""
    from granpiv.analysis.jamming import front_speed, front_speed_prediction

    ja = exp["result"].jamming
    v0, phi0 = float(ja.v0_com), float(ja.phi0)
    meas = [float(ja.front_speed_left), float(ja.front_speed_right)]
    s = exp.get("sim")
    md = []
    tj = float(s["t_jam_front"]) if s is not None else float("nan")
    for name in ("front_left", "front_right"):
        if np.isfinite(tj):
            md.append(front_speed(s["time"], s[name], float(s["x_contact"]), t_jam=tj)[0])
        else:
            md.append(float("nan"))
    pred = front_speed_prediction(v0, phi0, float(ja.phi_j))
    mean = float(np.nanmean(meas)) if np.any(np.isfinite(meas)) else float("nan")
    return {
        "piv_left_right_cm_s": [_num(v) for v in meas],
        "md_left_right_cm_s": [_num(v) for v in md],
        "v0_cm_s": _num(v0),
        "phi0": _num(phi0),
        "predicted_cm_s": _num(pred),
        "piv_over_v0": _num(mean / v0),
        "faster_than_v0": bool(np.isfinite(mean) and mean > v0),
        "definition": "lab-frame speed of each front away from the contact plane, a line "
        "fitted over 0 < t <= t_jam; predicted v0 phi0 / (phi_J - phi0)",
    }


def kurtosis_spread(exps: list[dict]) -> list[dict]:
    """Kurtosis of P(v_x), P(v_y) at each distribution time: mean, sd and range over runs."""
    di = [e["result"].distributions for e in exps]
    k = min(len(d.times) for d in di)
    out = []
    for i in range(k):
        row = {"time_s": _num(np.mean([d.times[i] for d in di]))}
        for comp in ("vx", "vy"):
            v = np.array([float(getattr(d, f"kurtosis_{comp}")[i]) for d in di])
            v = v[np.isfinite(v)]
            row[f"kurtosis_{comp}"] = {
                "mean": _num(v.mean()) if v.size else None,
                "sd": _num(v.std(ddof=1)) if v.size > 1 else None,
                "min": _num(v.min()) if v.size else None,
                "max": _num(v.max()) if v.size else None,
                "n": int(v.size),
            }
        out.append(row)
    return out


def sweep_time(exp: dict) -> float:
    """The predicted time (s) for the front to cross a cluster, ``2 a (φ_J − φ0) / (φ_J v0)``,
    from the result's measured a, φ0 and v0 (NaN for an over-dense φ0)."""
    ja = exp["result"].jamming
    a, phi0, v0, pj = (float(getattr(ja, k)) for k in ("a", "phi0", "v0_com", "phi_j"))
    if not (0 < phi0 < pj) or v0 <= 0:
        return float("nan")
    return 2.0 * a * (pj - phi0) / (pj * v0)


def residual_at(t: np.ndarray, e_norm: np.ndarray, t_at: float) -> float:
    """E_T/E0 at ``t_at`` (linear interpolation; NaN outside the samples or undefined)."""
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(e_norm, dtype=np.float64)
    if not np.isfinite(t_at) or t_at < t[0] or t_at > t[-1]:
        return float("nan")
    return float(np.interp(t_at, t, e))


def residual_energy(exps: list[dict], ellipses: list[dict] | None = None) -> dict:
    """The energy left when the front has passed ("5–20 % of E0 left after the front"): E_T/E0
    at t_jam of each definition, PIV and MD, per run, with mean and sd over the runs."""

    def stats(v):
        v = np.asarray([x for x in v if x is not None and np.isfinite(x)])
        return {"mean": _num(v.mean()) if v.size else None,
                "sd": _num(v.std(ddof=1)) if v.size > 1 else None, "n": int(v.size)}  # fmt: skip

    rows = {}
    for kind in ("share", "front"):
        for who in ("piv", "md"):
            each = []
            for e in exps:
                tj = t_jam_of(e, kind, who)
                if who == "piv":
                    en = e["result"].energy
                    each.append(residual_at(en.time, en.E_T_norm, tj))
                elif e.get("sim") is not None:
                    s = e["sim"]
                    each.append(residual_at(s["time"], np.asarray(s["E_T"]) / float(s["E0"]), tj))
            rows[f"{who}_{kind}"] = {"each": [_num(v) for v in each], **stats(each)}
    out = {
        "n_disks_per_run": [int(np.asarray(e["sim"]["snap_positions"]).shape[1])
                            if e.get("sim") is not None else None for e in exps],
        "experiments": rows,
        "definition": "E_T/E0 at t_jam (share or front), interpolated; piv: the analysis, md: "
        "the direct simulation",
    }  # fmt: skip
    if ellipses:
        out["ellipses_share"] = [
            {"aspect_b_over_a": _num(d["aspect"]), "n_disks": int(len(d["initial_positions"])),
             "E_T_norm_at_t_jam": _num(residual_at(d["time"], 1.0 - np.asarray(d["sigma"]),
                                                   float(d["t_jam"])))}
            for d in ellipses
        ]  # fmt: skip
        out["ellipses_note"] = "front-based t_jam is not computed for the ellipse runs (their "
        out["ellipses_note"] += "snapshots are not kept)"
    return out

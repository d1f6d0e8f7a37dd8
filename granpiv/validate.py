"""How accurate are *this* video's numbers?  A synthetic twin that looks the same, analysed alike.

``validate_video`` (``granpiv validate``):

1. analyses the user's video with the user's config (or reads ``--result``);
2. measures its look (:func:`granpiv.synth.look.estimate_realism`) on a pre-contact frame;
3. builds a truth whose answer is known — a two-cluster collision of the measured geometry
   (disk radius, cluster size and area fraction, speed v0, contact time), simulated by the
   bundled MD engine and filmed with the video's camera (size, px/cm, fps, bit depth) and the
   measured realism, with ``seeds`` render seeds;
4. analyses each synthetic video with exactly the user's config and compares it with its
   truth (:func:`collision_errors`).

The errors are those of the method on images like the user's; they say nothing of physics the
twin lacks.  Definitions (truth from the particles' displacements between the two frames of a
pair, E_T with m = disk area in px, as PIV's mass):

- ``E_T_rel_before_max``: max |E_T(PIV)/E_T(truth) − 1| over the pairs before contact;
- ``E_T_rel_after_max``: the same after contact, until E_T(truth) first falls below
  ``AFTER_FLOOR`` E0;
- ``E_T_norm_max_abs``: max |E_T/E0 (PIV) − E_T/E0 (truth)|, each with its own E0;
- ``t0_frames``, ``t_jam_frames``: PIV minus truth, in frames;
- ``sigma_exponent``, ``gamma``: PIV minus truth, both fitted by the same functions and ranges;
- ``v0_rel``: v0(PIV)/v0(truth) − 1; ``phi0``: PIV minus truth;
- ``piv_bias_px``, ``piv_rms_px``: mean and rms of the displacement error of valid vectors in
  windows at least ``MASS_SHARE`` full, against the truth's mass-weighted window velocity;
  ``outlier_share``: share of those vectors off by more than ``OUTLIER_PX``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import GranpivError, InputError

#: E_T after contact is compared until the truth's E_T falls below this share of E0
AFTER_FLOOR = 0.02
#: windows compared with the truth hold at least this share of white pixels
MASS_SHARE = 0.25
#: a PIV vector is an outlier when its displacement is off by more than this (px)
OUTLIER_PX = 1.0
#: the look is measured this many frames before first contact (clear of the contact's blur)
LOOK_FRAMES_BEFORE_T0 = 2
ERROR_KEYS = (
    "E_T_rel_before_max",
    "E_T_rel_after_max",
    "E_T_norm_max_abs",
    "t0_frames",
    "t_jam_frames",
    "sigma_exponent",
    "gamma",
    "v0_rel",
    "phi0",
    "piv_bias_px",
    "piv_rms_px",
    "outlier_share",
)


def _nan_to_none(x):
    return None if x is None or not math.isfinite(float(x)) else float(x)


# --------------------------------------------------------------------------- the truth


def collision_truth(truth_path, cfg: dict) -> dict:
    """Per-pair truth of a synthetic two-cluster collision (granpiv truth file).

    Uses the analysis' own definitions and settings: contact when two disks of different
    clusters are within ``[contact] touch_px`` edge to edge, E0 the mean of the last
    ``[energy] plateau_pairs`` pairs before it, the jammed share and t_jam of ``[jamming]``.
    The clusters are told apart by the sign of each particle's first x velocity relative to
    the centre of mass.
    """
    import h5py

    from granpiv.analysis.jamming import jammed_share, jamming_time

    with h5py.File(truth_path, "r") as f:
        pos = f["positions_px"][()]
        t = f["time"][()]
        mass = float(f.attrs["mass_px"])
        radius = float(f.attrs["radius_px"])
        scale = float(f.attrs["px_per_cm"])
        phi0 = float(f.attrs["phi0"]) if "phi0" in f.attrs else None
    dt = np.diff(t)
    vel = np.diff(pos, axis=0) / dt[:, None, None] / scale  # cm/s, per pair
    energy = 0.5 * mass * np.sum(vel**2, axis=(1, 2))
    # the clusters: which way each particle first moves along x (relative to the centre of mass)
    right = vel[0, :, 0] > vel[0, :, 0].mean()
    if right.all() or not right.any():
        raise InputError("the synthetic video shows no two clusters moving towards each other")
    gap = np.array([np.min(np.linalg.norm(p[right, None] - p[None, ~right], axis=2)) for p in pos])
    touching = np.flatnonzero(gap - 2 * radius <= cfg["contact"]["touch_px"])
    if touching.size == 0:
        raise InputError("the synthetic clusters never touch: the video ends before contact")
    k0 = int(touching[0])
    t_mid = 0.5 * (t[1:] + t[:-1])
    t0 = float(t[k0])
    before = energy[t_mid < t0]
    if before.size == 0:
        raise InputError("the synthetic collision starts in contact: no pair before it")
    e0 = float(before[-cfg["energy"]["plateau_pairs"] :].mean())
    dirs = np.where(right, 1.0, -1.0)
    v0 = float(np.mean(np.abs(vel[0, :, 0])))
    cj = cfg["jamming"]
    share = np.array(
        [jammed_share(v[:, 0] * dirs, np.ones(dirs.size), v0, cj["velocity_fraction"]) for v in vel]
    )
    t_jam = jamming_time(t_mid - t0, share, cj["jammed_fraction"])
    return {
        "t": t,
        "t_mid": t_mid,
        "positions_px": pos,
        "velocities": vel,
        "energy": energy,
        "e0": e0,
        "t0": t0,
        "contact_frame": k0,
        "share": share,
        "t_jam": t_jam,
        "v0": v0,
        "radius_px": radius,
        "px_per_cm": scale,
        "mass_px": mass,
        "phi0": phi0,
        "directions": dirs,
    }


def _fits(t_from_t0, e_norm, t_jam, dt, cfg) -> tuple[float, float]:
    """Sigma exponent and gamma of an E_T/E0 curve, as the analysis fits them."""
    from granpiv.analysis.decay import late_decay
    from granpiv.analysis.fits import power_law_fit

    s_exp = g = float("nan")
    if np.isfinite(t_jam) and t_jam > 0:
        try:
            s_exp = power_law_fit(
                t_from_t0 / t_jam, 1.0 - e_norm, x_range=tuple(cfg["jamming"]["fit_tau"])
            ).exponent
        except GranpivError:
            pass
        try:
            fr = tuple(cfg["decay"]["fit_range"]) or None
            g = late_decay(t_from_t0, e_norm, t_jam=t_jam, dt=dt, fit_range=fr).gamma
        except GranpivError:
            pass
    return float(s_exp), float(g)


def window_truth(truth: dict, pair: int, x_px, y_px, window: int, shape) -> tuple:
    """Mass and mass-weighted velocity (cm/s) of the truth's disks in each PIV window of a pair.

    The disks are placed at the pair's mid positions with their exact pixel coverage; windows
    follow DESIGN §2 (centre ``x = c0 + window/2``, ``y = H - r0 - window/2``).

    Returns
    -------
    mass, u, v : ndarrays of shape (ny, nx)
    """
    from granpiv.synth._kernels import coverage_add

    h, w = shape
    pos = 0.5 * (truth["positions_px"][pair] + truth["positions_px"][pair + 1])
    vel = truth["velocities"][pair]
    r = truth["radius_px"]
    m = np.zeros((h, w))
    mu = np.zeros((h, w))
    mv = np.zeros((h, w))
    side = int(2 * math.ceil(r) + 3)
    for (x, y), (u, v) in zip(pos, vel, strict=True):
        c0 = int(math.floor(x - r)) - 1
        yb = int(math.floor(y - r)) - 1  # patch's bottom edge, px from the image's bottom
        patch = np.zeros((side, side))
        coverage_add(patch, np.array([x - c0]), np.array([y - yb]), r)
        r0 = h - (yb + side)  # the patch's top row in the image
        rs, cs = slice(max(r0, 0), min(r0 + side, h)), slice(max(c0, 0), min(c0 + side, w))
        p = patch[rs.start - r0 : rs.stop - r0, cs.start - c0 : cs.stop - c0]
        m[rs, cs] += p
        mu[rs, cs] += p * u
        mv[rs, cs] += p * v
    ii = [np.pad(a, ((1, 0), (1, 0))).cumsum(0).cumsum(1) for a in (m, mu, mv)]
    c0 = np.clip(np.round(np.asarray(x_px) - window / 2).astype(int), 0, w - window)
    r0 = np.clip(np.round(h - np.asarray(y_px) - window / 2).astype(int), 0, h - window)
    R, C = np.meshgrid(r0, c0, indexing="ij")
    sums = [a[R + window, C + window] - a[R, C + window] - a[R + window, C] + a[R, C] for a in ii]
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums[0], sums[1] / sums[0], sums[2] / sums[0]


def collision_errors(result_path, truth_path, cfg: dict) -> dict:
    """The errors of one analysed synthetic collision against its truth (module docstring)."""
    from granpiv.io.results import open_result, summary

    tr = collision_truth(truth_path, cfg)
    with open_result(result_path) as f:
        s = summary(f)
        a = int(f.attrs["frame_range"][0])
        e_piv = f["piv"]["E_T"][()]
        t0, e0 = float(f["energy"].attrs["t0"]), float(f["energy"].attrs["E0"])
        h, w = int(f["frames"].attrs["height"]), int(f["frames"].attrs["width"])
        scale = float(f.attrs["px_per_cm"])
        x_px, y_px = f["piv"]["x"][()] * scale, f["piv"]["y"][()] * scale
        pairs = _compared_pairs(len(e_piv), tr, a)
        disp_err = []
        for i in pairs:
            mass, ut, vt = window_truth(tr, a + i, x_px, y_px, cfg["piv"]["window"], (h, w))
            dt = float(f["piv"]["dt"][i])
            ok = f["piv"]["valid"][i] & (mass >= MASS_SHARE * cfg["piv"]["window"] ** 2)
            du = (f["piv"]["u"][i] - ut)[ok] * dt * scale
            dv = (f["piv"]["v"][i] - vt)[ok] * dt * scale
            disp_err.append(np.column_stack([du, dv]))
    err = np.concatenate(disp_err) if disp_err else np.empty((0, 2))
    e_true = tr["energy"][a : a + len(e_piv)]
    t_mid = tr["t_mid"][a : a + len(e_piv)]
    fps = 1.0 / float(np.median(np.diff(tr["t"])))
    before = t_mid < tr["t0"]
    after = ~before
    below = np.flatnonzero(after & (e_true < AFTER_FLOOR * tr["e0"]))
    after &= np.arange(len(e_true)) < (below[0] if below.size else len(e_true))
    rel = np.abs(e_piv / e_true - 1)
    t_true_from_t0 = t_mid - tr["t0"]
    s_true, g_true = _fits(t_true_from_t0, e_true / tr["e0"], tr["t_jam"], 1 / fps, cfg)
    t_piv_from_t0 = t_mid - t0
    s_piv, g_piv = _fits(t_piv_from_t0, e_piv / e0, s["t_jam"] or np.nan, 1 / fps, cfg)
    phi0_true = tr["phi0"]
    if phi0_true is None:  # no recorded lattice density: the first frame's right-moving cluster
        left = tr["positions_px"][0][tr["directions"] > 0]
        hull = _cluster_area_px(left, tr["radius_px"])
        phi0_true = len(left) * math.pi * tr["radius_px"] ** 2 / hull
    norm = np.hypot(err[:, 0], err[:, 1]) if err.size else np.empty(0)
    return {
        "E_T_rel_before_max": float(rel[before].max()) if before.any() else None,
        "E_T_rel_after_max": float(rel[after].max()) if after.any() else None,
        "E_T_norm_max_abs": float(np.max(np.abs(e_piv / e0 - e_true / tr["e0"]))),
        "t0_frames": (t0 - tr["t0"]) * fps,
        "t_jam_frames": _nan_to_none(((s["t_jam"] or np.nan) - tr["t_jam"]) * fps),
        "sigma_exponent": _nan_to_none(s_piv - s_true),
        "gamma": _nan_to_none(g_piv - g_true),
        "v0_rel": _nan_to_none((s["v0_cm_s"] or np.nan) / tr["v0"] - 1),
        "phi0": _nan_to_none((s["phi0"] or np.nan) - phi0_true),
        "piv_bias_px": float(err.mean()) if err.size else None,
        "piv_rms_px": float(np.sqrt(np.mean(norm**2))) if norm.size else None,
        "outlier_share": float(np.mean(norm > OUTLIER_PX)) if norm.size else None,
        "n_vectors": int(norm.size),
        "truth": {"t0": tr["t0"], "t_jam": _nan_to_none(tr["t_jam"]), "v0_cm_s": tr["v0"],
                  "sigma_exponent": _nan_to_none(s_true), "gamma": _nan_to_none(g_true)},
    }  # fmt: skip


def _compared_pairs(n_pairs: int, truth: dict, first: int) -> list[int]:
    """A few pairs before contact, at contact, and through the jamming (the window check)."""
    k0 = truth["contact_frame"] - first
    tj = truth["t_jam"]
    span = int(round(2 * tj * (1 / np.median(np.diff(truth["t"]))))) if np.isfinite(tj) else 10
    wanted = {k0 - 3, k0 - 1, k0, k0 + 1, k0 + max(span // 4, 2), k0 + max(span // 2, 3)}
    return sorted(i for i in wanted if 0 <= i < n_pairs)


def _cluster_area_px(pos: np.ndarray, r: float) -> float:
    """Area of a cluster's convex hull grown by one radius (its outline), px²."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pos)
    return float(hull.volume + hull.area * r + math.pi * r * r)


# --------------------------------------------------------------------------- the twin


def generic_collision(summary: dict, look, src_shape, *, px_per_cm, fps, bit_depth, n_frames,
                      seed: int = 1) -> tuple:  # fmt: skip
    """Setup, camera and phi0 of a two-cluster collision with the measured geometry.

    Cluster radius ``a``, area fraction ``phi0`` and speed ``v0`` come from the analysis; the
    disk radius from the measured look; the gap is set so that the clusters touch at the
    experiment's contact time.  Built through :func:`granpiv.simconfig.setup_from_dict`, the
    same path as ``granpiv simulate``.
    """
    from granpiv.simconfig import setup_from_dict
    from granpiv.synth import camera_from_config

    r_cm = look.radius_px / px_per_cm
    a, phi0, v0, t0 = summary["a_cm"], summary["phi0"], summary["v0_cm_s"], summary["t0"]
    if not all(x is not None and math.isfinite(x) and x > 0 for x in (a, phi0, v0)):
        raise InputError("the analysis gives no cluster size, area fraction and v0 to copy")
    phi0 = min(phi0, 0.85)  # the lattice builder needs phi0 below close packing
    n = max(int(round(phi0 * (a / r_cm) ** 2)), 3)
    h, w = src_shape
    data = {
        "seed": int(seed),
        "physical": True,
        "units": {"sigma_cm": r_cm},
        "clusters": {"n": n, "phi0": phi0, "v0": v0, "gap": max(2 * v0 * t0, 0.05 * r_cm),
                     "disorder": 0.3},
        "box": {"width": w / px_per_cm, "height": h / px_per_cm},
        "run": {"t_end": (n_frames - 1) / fps, "snapshots": n_frames},
        "camera": {"px_per_cm": px_per_cm, "width": w, "height": h, "fps": fps,
                   "bit_depth": int(bit_depth)},
    }  # fmt: skip
    setup = setup_from_dict(data)
    cam = camera_from_config(
        setup.camera, box_size=(setup.box.width, setup.box.height), units=setup.units
    )
    return setup, cam, phi0


# --------------------------------------------------------------------------- the command


def validate_video(
    video,
    *,
    out_dir,
    config: dict,
    config_text: str = "",
    result=None,
    seeds: int = 3,
    px_per_cm: float | None = None,
    fps: float | None = None,
    overwrite: bool = False,
    log: Callable[[str], None] = lambda _m: None,
) -> dict:
    """Validate the analysis of ``video`` on synthetic twins; write ``out_dir/validate.json``.

    Returns the report (also written as JSON): ``realism`` (the measured look), ``errors``
    (per key: ``mean`` and ``worst`` over the seeds, and ``per_seed``), ``experiment`` (the
    video's own summary), the settings used and the files written.
    """
    from granpiv.io import open_frames
    from granpiv.io.results import open_result, summary
    from granpiv.io.safe import atomic_output, check_output
    from granpiv.pipeline import analyze_video
    from granpiv.synth.look import estimate_realism

    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= 20:
        raise InputError(f"--seeds must be a whole number from 1 to 20, got {seeds!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report_path = check_output(out / "validate.json", overwrite=overwrite, inputs=[video])
    if result is None:
        result = out / "experiment.result.h5"
        check_output(result, overwrite=overwrite, inputs=[video])
        log("analysing the video with your settings")
        analyze_video(video, out=result, config=config, config_text=config_text,
                      px_per_cm=px_per_cm, fps=fps)  # fmt: skip
    with open_result(result) as f:
        exp = summary(f)
        scale = float(f.attrs["px_per_cm"])
        fr = f["frames"].attrs
        cam_fps = float(fr["fps"])
        bit_depth = int(fr["bit_depth"]) or 8
        first, k0 = int(f.attrs["frame_range"][0]), int(f["energy"].attrs["t0_frame"])
        n_frames = int(fr["count"])
    src = open_frames(video)
    try:
        look_frame = max(k0 - LOOK_FRAMES_BEFORE_T0, first)
        realism, look = estimate_realism(src, frame=look_frame)
        real_frame = src.read(look_frame)
    finally:
        src.close()
    log(f"measured look: radius {look.radius_px:.2f} px, noise {look.noise_sd:.4f}, "
        f"blur {look.blur_px:.2f} px")  # fmt: skip
    exp_t0 = exp["t0"] - first / cam_fps
    setup, cam, phi0_md = generic_collision({**exp, "t0": exp_t0}, look, real_frame.shape,
                                   px_per_cm=scale, fps=cam_fps, bit_depth=bit_depth,
                                   n_frames=n_frames)  # fmt: skip
    from granpiv.md import simulate
    from granpiv.synth.video import make_video

    log(f"simulating the twin: {setup.state.n} disks over {(n_frames - 1) / cam_fps:.3g} s")
    traj = simulate(setup.state, box=setup.box, model=setup.model,
                    t_end=float(cam.md_snapshot_times(n_frames, setup.units)[-1]),
                    snapshot_times=cam.md_snapshot_times(n_frames, setup.units))  # fmt: skip
    per_seed = []
    files = {}
    syn_cfg = json.loads(json.dumps(config))
    syn_cfg["scale"].update(px_per_cm=scale, fps=cam_fps)
    for k in range(seeds):
        vid = out / f"twin_{k}.cine"
        truth = out / f"twin_{k}.truth.h5"
        res = out / f"twin_{k}.result.h5"
        for p in (vid, truth, res):
            check_output(p, overwrite=overwrite, inputs=[video])
        log(f"seed {k + 1}/{seeds}: filming the twin and analysing it with your settings")
        make_video(traj, cam, vid, realism=realism, truth_path=truth, units=setup.units,
                   seed=1000 + k, overwrite=overwrite,
                   truth_attrs={"phi0": phi0_md})  # fmt: skip
        analyze_video(vid, out=res, config=syn_cfg, config_text=config_text)
        per_seed.append(collision_errors(res, truth, syn_cfg))
        files[f"seed_{k}"] = {"video": vid.name, "truth": truth.name, "result": res.name}
    errors = {}
    for key in ERROR_KEYS:
        vals = [e[key] for e in per_seed if e[key] is not None]
        errors[key] = {
            "mean": float(np.mean(vals)) if vals else None,
            "worst": float(max(vals, key=abs)) if vals else None,
        }
    report = {
        "video": str(video),
        "result": str(result),
        "realism": {
            "radius_px": look.radius_px,
            "brightness_mean": look.brightness_mean,
            "brightness_sd": look.brightness_sd,
            "background": look.background,
            "background_unevenness": look.background_unevenness,
            "noise_sd": look.noise_sd,
            "blur_px": look.blur_px,
            "specks_per_mpx": look.specks_per_mpx,
            "look_frame": look_frame,
        },
        "twin": {"kind": "generic collision with the measured geometry",
                 "n_per_cluster": int(setup.state.n // 2), "seeds": seeds},
        "errors": errors,
        "per_seed": per_seed,
        "experiment": exp,
        "definitions": {"after_floor": AFTER_FLOOR, "mass_share": MASS_SHARE,
                        "outlier_px": OUTLIER_PX},
        "config_effective": config,
        "files": files,
    }  # fmt: skip
    with atomic_output(report_path) as tmp:
        tmp.write_text(json.dumps(report, indent=2, default=_json_default))
    return report


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


# --------------------------------------------------------------------------- the page's data

#: at most this many pairs are read for the peak-locking histogram (memory stays bounded)
PEAK_LOCK_PAIRS = 100


def _binary(source, cfg: dict, index: int) -> np.ndarray:
    """Frame ``index`` binarized exactly as the analysis does (one level for the video)."""
    from granpiv.pipeline import _binarizer
    from granpiv.piv.video import video_binarization

    bz = video_binarization(source, cfg, 0, len(source))
    return _binarizer(bz.options, bz.level)(source.read(index))


def subpixel_displacements(result_path, window: int, truth: dict | None = None):
    """Sub-pixel part (px, in [-0.5, 0.5)) of the valid, well-filled windows' displacements.

    With the twin's ``truth`` (:func:`collision_truth`), also the same of the truth's window
    displacements, so that peak locking shows as a measured histogram peaked where the true one
    is not.  Returns ``(measured, true)`` (``true`` empty without a truth).
    """
    from granpiv.io.results import open_result

    meas, true = [], []
    with open_result(result_path) as f:
        g = f["piv"]
        scale = float(f.attrs["px_per_cm"])
        a = int(f.attrs["frame_range"][0])
        h, w = int(f["frames"].attrs["height"]), int(f["frames"].attrs["width"])
        x_px, y_px = g["x"][()] * scale, g["y"][()] * scale
        n = g["u"].shape[0]
        for i in np.unique(np.linspace(0, n - 1, min(n, PEAK_LOCK_PAIRS)).astype(int)):
            ok = g["valid"][i] & (g["mass"][i] >= MASS_SHARE * window**2)
            dt = float(g["dt"][i])
            fields = [g["u"][i], g["v"][i]]
            if truth is not None:
                _m, ut, vt = window_truth(truth, a + i, x_px, y_px, window, (h, w))
                ok &= np.isfinite(ut)
                true += [(c[ok] * dt * scale) for c in (ut, vt)]
            meas += [(c[ok] * dt * scale) for c in fields]

    def frac(parts):
        d = np.concatenate(parts) if parts else np.empty(0)
        return d - np.round(d)

    return frac(meas), frac(true)


def page_data(report: dict, out_dir, cfg: dict) -> dict:
    """The arrays the validate page plots, read back from the files the run wrote."""
    from granpiv.io import open_frames
    from granpiv.io.results import open_result

    out = Path(out_dir)
    syn_cfg = json.loads(json.dumps(cfg))
    runs = []
    for k, files in enumerate(report["files"].values()):
        tr = collision_truth(out / files["truth"], syn_cfg)
        with open_result(out / files["result"]) as f:
            e = f["piv"]["E_T"][()]
            e0 = float(f["energy"].attrs["E0"])
            t = tr["t_mid"][: len(e)] - tr["t0"]
            runs.append({"t": t, "piv": e / e0, "truth": tr["energy"][: len(e)] / tr["e0"]})
            if k == 0:
                scale = float(f.attrs["px_per_cm"])
                x_cm, y_cm = f["piv"]["x"][()], f["piv"]["y"][()]
                h, w = int(f["frames"].attrs["height"]), int(f["frames"].attrs["width"])
                pairs = _compared_pairs(len(e), tr, 0)
                i = pairs[min(len(pairs) - 1, len(pairs) // 2 + 1)]
                win = cfg["piv"]["window"]
                mass, ut, vt = window_truth(tr, i, x_cm * scale, y_cm * scale, win, (h, w))
                ok = f["piv"]["valid"][i] & (mass >= MASS_SHARE * win**2)
                du = np.where(ok, f["piv"]["u"][i] - ut, np.nan)
                dv = np.where(ok, f["piv"]["v"][i] - vt, np.nan)
                err_map = {"x_cm": x_cm, "y_cm": y_cm, "du": du, "dv": dv,
                           "t": float(tr["t_mid"][i] - tr["t0"])}  # fmt: skip
    with open_result(report["result"]) as f:
        experiment = {"t": f["energy"]["time"][()], "e_norm": f["energy"]["E_T_norm"][()]}
    first = report["files"]["seed_0"]
    look_frame = int(report["realism"]["look_frame"])
    real_src = open_frames(report["video"])
    twin_src = open_frames(out / first["video"])
    try:
        frames = {
            "real": real_src.read(look_frame),
            "synthetic": twin_src.read(min(look_frame, len(twin_src) - 1)),
            "real_bin": _binary(real_src, cfg, look_frame),
            "syn_bin": _binary(twin_src, syn_cfg, min(look_frame, len(twin_src) - 1)),
        }
    finally:
        real_src.close()
        twin_src.close()
    window = cfg["piv"]["window"]
    return {
        "runs": runs,
        "experiment": experiment,
        "error_map": err_map,
        "peak_locking": dict(
            zip(
                ("twin", "twin_truth"),
                subpixel_displacements(
                    out / first["result"], window, collision_truth(out / first["truth"], syn_cfg)
                ),
                strict=True,
            ),
            experiment=subpixel_displacements(report["result"], window)[0],
        ),
        "frames": frames,
    }

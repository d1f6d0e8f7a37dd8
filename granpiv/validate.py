"""How accurate are *this* video's numbers?  A synthetic twin that looks the same, analysed alike.

``validate_video`` (``granpiv validate``):

1. analyses the user's video with the user's config (or reads ``--result``);
2. measures its look (:func:`granpiv.synth.look.estimate_realism`) on a pre-contact frame;
3. builds a truth whose answer is known (:func:`build_truth`): the **experiment's twin**, the
   bundled MD engine started from the particles measured in a pre-contact frame
   (:mod:`granpiv.synth.twin`), or, when no twin can be built (or ``truth="generic"``), a
   two-cluster collision of the measured geometry (disk radius, cluster size and area
   fraction, speed v0, contact time); it is filmed with the video's camera (size, px/cm, fps,
   bit depth) and the measured realism, with ``seeds`` render seeds;
4. analyses each synthetic video with exactly the user's config and compares it with its
   truth (:func:`collision_errors`).

The errors are those of the method on images like the user's; they say nothing of physics the
twin lacks.  Definitions (truth from the particles' displacements between the two frames of a
pair, E_T with m = disk area in px, as PIV's mass):

- ``E_T_rel_before_max``: max |E_T(PIV)/E_T(truth) − 1| over the pairs before contact;
- ``E_T_rel_after_max``: the same after contact, until E_T(truth) first falls below
  ``AFTER_FLOOR`` E0;
- ``E_T_norm_max_abs``: max |E_T/E0 (PIV) − E_T/E0 (truth)|, each with its own E0;
- ``t0_frames``, ``t_jam_frames``: PIV minus truth, in frames (t_jam by the truth's
  definition, the jammed share's crossing, whatever ``[jamming] t_jam`` analyze reports);
- ``sigma_exponent``, ``gamma``: PIV minus truth, both fitted by the same functions and ranges;
- ``v0_rel``: v0(PIV)/v0(truth) − 1; ``phi0``: PIV minus truth, the truth by the analysis'
  outline definition on exactly drawn disks (:func:`outline_phi0`);
- ``piv_bias_px``, ``piv_rms_px``: mean and rms of the displacement error of valid vectors in
  windows at least ``MASS_SHARE`` full, against the truth's mass-weighted window velocity;
  ``outlier_share``: share of those vectors off by more than ``OUTLIER_PX``.

A seed's predicted ``t_jam_frames`` is :func:`transferred_t_jam_error`: the twin's
jammed-share error carried onto the experiment's own share curve (the twin's own t_jam error,
kept as ``t_jam_frames_twin``, depends on how the chaotic twin's share happens to cross).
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
#: t_jam is ill-conditioned where the jammed share lingers within this band of jammed_fraction
SHARE_BAND = 0.02
#: ... for more than this many pairs (then a warning says so)
SHARE_BAND_PAIRS = 4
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


def synthetic_truth(truth_path, cfg: dict) -> dict:
    """Per-pair truth of a synthetic two-cluster collision (a granpiv truth file).

    :func:`granpiv.synth.truth.pair_truth` with the analysis' own settings (contact within
    ``[contact] touch_px``, E0 over ``[energy] plateau_pairs``, ``[jamming]``'s fractions);
    the clusters are told apart by the sign of each particle's first x velocity relative to
    the centre of mass (a twin's particles come in detection order).  Returns a dict of the
    pair truth's fields with the particles' positions and per-pair velocities (cm/s).
    """
    import warnings

    from granpiv.synth.truth import left_by_first_velocity, pair_truth, read_collision_truth

    raw = read_collision_truth(truth_path)
    left = left_by_first_velocity(raw)
    cj = cfg["jamming"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no pre-contact pair: refused below
        pt = pair_truth(raw, left=left, touch_px=cfg["contact"]["touch_px"],
                        plateau_pairs=cfg["energy"]["plateau_pairs"],
                        velocity_fraction=cj["velocity_fraction"],
                        jammed_fraction=cj["jammed_fraction"])  # fmt: skip
    if not np.isfinite(pt.e0):
        raise InputError("the synthetic collision starts in contact: no pair before it")
    pos, t = raw["positions_px"], raw["time"]
    return {
        "t": t,
        "t_mid": pt.t_mid,
        "positions_px": pos,
        "velocities": np.diff(pos, axis=0) / np.diff(t)[:, None, None] / raw["px_per_cm"],
        "energy": pt.energy,
        "e0": pt.e0,
        "t0": pt.t0,
        "contact_frame": pt.contact_frame,
        "share": pt.share,
        "t_jam": pt.t_jam,
        "v0": pt.v0,
        "radius_px": raw["radius_px"],
        "px_per_cm": raw["px_per_cm"],
        "mass_px": raw["mass_px"],
        "phi0": raw["phi0"],
        "directions": np.where(left, 1.0, -1.0),
    }


def share_band_pairs(share, fraction: float, band: float = SHARE_BAND) -> int:
    """Pairs whose jammed share lies within ``band`` of ``fraction`` (t_jam's conditioning).

    t_jam is the share's first crossing of ``fraction``: where the share lingers near it, a
    small error in the share moves t_jam by up to this many frames, whatever the images.
    """
    s = np.asarray(share, dtype=np.float64)
    return int(np.sum(np.abs(s[np.isfinite(s)] - fraction) < band))


def share_error(result_path, truth_path, cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """(time from t0 in s, jammed share of the PIV minus the truth's) per pair of an analysed
    synthetic collision."""
    from granpiv.analysis.results import read_result

    tr = synthetic_truth(truth_path, cfg)
    r = read_result(result_path)
    a, t, share = r.run.frame_range[0], r.energy.time, r.jamming.jammed_share
    n = min(len(share), len(tr["share"]) - a)
    return t[:n], share[:n] - tr["share"][a : a + n]


def transferred_t_jam_error(exp_time, exp_share, err_time, share_err, fraction: float,
                            fps: float) -> float:  # fmt: skip
    """The t_jam error (frames) a twin predicts for the experiment: how far the experiment's
    own first crossing of ``fraction`` moves when its measured jammed share is corrected by
    the twin's share error (PIV minus truth, at the same time from t0; NaN where there is
    none).

    The twin's own t_jam error is not that prediction: it is set by how the *twin's* share
    crosses ``fraction``, and after contact the twin's particles part from the experiment's
    (the collision is chaotic: starts 0.03 px apart are 2.7 px apart 11 frames after
    contact), so one rim particle near the velocity threshold can make the twin's share
    linger at the crossing and its t_jam error frames long where the experiment's is not.
    The share error is what the images make; the crossing's conditioning is the
    experiment's own.
    """
    from granpiv.analysis.jamming import jamming_time

    et, es = np.asarray(exp_time, np.float64), np.asarray(exp_share, np.float64)
    tt, de = np.asarray(err_time, np.float64), np.asarray(share_err, np.float64)
    ok = np.isfinite(tt) & np.isfinite(de)
    if not ok.any():
        return float("nan")
    corrected = es - np.interp(et, tt[ok], de[ok])
    return (jamming_time(et, es, fraction) - jamming_time(et, corrected, fraction)) * fps


def validate_warnings(report: dict, experiment_share, fraction: float) -> list[str]:
    """What the report's numbers cannot support, as sentences (empty when all is well)."""
    out = []
    n_exp = share_band_pairs(experiment_share, fraction)
    n_twin = max((e["t_jam_band_pairs"] for e in report["per_seed"]), default=0)
    if max(n_exp, n_twin) > SHARE_BAND_PAIRS:
        out.append(
            f"t_jam is ill-conditioned: the jammed share stays within {SHARE_BAND} of "
            f"{fraction} for {n_exp} pair(s) in your video and {n_twin} in the twin's truth, so "
            f"t_jam errors of that many frames come from the definition, not the images"
        )
    if report["truth"] == "generic":
        out.append(f"the truth is a generic collision, not your experiment's twin "
                   f"({report['twin'].get('reason', '')})")  # fmt: skip
    return out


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
    from granpiv.analysis.results import read_result
    from granpiv.io.results import open_result, read_piv_pair

    tr = synthetic_truth(truth_path, cfg)
    with open_result(result_path) as f:
        r = read_result(f)
        s = r.summary
        # the truth's t_jam is the share's crossing (pair_truth): compare the PIV's by the
        # same definition, whatever [jamming] t_jam made analyze report (an older result's
        # t_jam is the share's)
        t_jam_piv = float(r.jamming.t_jam_share)
        a = r.run.frame_range[0]
        e_piv = r.piv.E_T
        t0, e0 = float(r.energy.t0), float(r.energy.E0)
        h, w = r.frames.height, r.frames.width
        scale = float(r.px_per_cm)
        x_px, y_px = r.piv.x * scale, r.piv.y * scale
        pairs = _compared_pairs(len(e_piv), tr, a)
        disp_err = []
        for i in pairs:
            mass, ut, vt = window_truth(tr, a + i, x_px, y_px, cfg["piv"]["window"], (h, w))
            dt = float(r.piv.dt[i])
            p = read_piv_pair(f, i)
            ok = p.valid & (mass >= MASS_SHARE * cfg["piv"]["window"] ** 2)
            du = (p.u - ut)[ok] * dt * scale
            dv = (p.v - vt)[ok] * dt * scale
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
    s_piv, g_piv = _fits(t_piv_from_t0, e_piv / e0, t_jam_piv, 1 / fps, cfg)
    phi0_true = outline_phi0(tr, cfg, (h, w))  # the same definition, on exact disks
    norm = np.hypot(err[:, 0], err[:, 1]) if err.size else np.empty(0)
    return {
        "E_T_rel_before_max": float(rel[before].max()) if before.any() else None,
        "E_T_rel_after_max": float(rel[after].max()) if after.any() else None,
        "E_T_norm_max_abs": float(np.max(np.abs(e_piv / e0 - e_true / tr["e0"]))),
        "t0_frames": (t0 - tr["t0"]) * fps,
        "t_jam_frames": _nan_to_none((t_jam_piv - tr["t_jam"]) * fps),
        "sigma_exponent": _nan_to_none(s_piv - s_true),
        "gamma": _nan_to_none(g_piv - g_true),
        "v0_rel": _nan_to_none((s["v0_cm_s"] or np.nan) / tr["v0"] - 1),
        "phi0": _nan_to_none((s["phi0"] or np.nan) - phi0_true),
        "piv_bias_px": float(err.mean()) if err.size else None,
        "piv_rms_px": float(np.sqrt(np.mean(norm**2))) if norm.size else None,
        "outlier_share": float(np.mean(norm > OUTLIER_PX)) if norm.size else None,
        "n_vectors": int(norm.size),
        "t_jam_band_pairs": share_band_pairs(tr["share"], cfg["jamming"]["jammed_fraction"]),
        "truth": {"t0": tr["t0"], "t_jam": _nan_to_none(tr["t_jam"]), "v0_cm_s": tr["v0"],
                  "phi0": phi0_true, "phi0_nominal": tr["phi0"],
                  "sigma_exponent": _nan_to_none(s_true), "gamma": _nan_to_none(g_true)},
    }  # fmt: skip


def _compared_pairs(n_pairs: int, truth: dict, first: int) -> list[int]:
    """A few pairs before contact, at contact, and through the jamming (the window check)."""
    k0 = truth["contact_frame"] - first
    tj = truth["t_jam"]
    span = int(round(2 * tj * (1 / np.median(np.diff(truth["t"]))))) if np.isfinite(tj) else 10
    wanted = {k0 - 3, k0 - 1, k0, k0 + 1, k0 + max(span // 4, 2), k0 + max(span // 2, 3)}
    return sorted(i for i in wanted if 0 <= i < n_pairs)


def outline_phi0(truth: dict, cfg: dict, shape: tuple[int, int]) -> float:
    """phi0 of a truth by the analysis' own definition, on exact disks.

    Each cluster's disks in the last frame before contact are drawn exactly (pixels whose
    centre lies inside a disk), filled by :func:`granpiv.analysis.geometry.filled_outline`
    with ``[geometry] fill_radius_px`` (0: one radius) and weighed by their white pixels, as
    the geometry stage does.  The truth of ``phi0`` errors: a lattice's nominal phi0 (which a
    twin lacks) differs from it by the outline's definition, not by anything in the images.
    """
    from granpiv.analysis.geometry import filled_outline

    h, w = shape
    r = truth["radius_px"]
    pos = truth["positions_px"][max(truth["contact_frame"] - 1, 0)]
    fill = cfg["geometry"]["fill_radius_px"] or r
    yy, xx = np.mgrid[0:h, 0:w]
    xc, yc = xx + 0.5, h - yy - 0.5
    white = outline = 0.0
    for side in (1.0, -1.0):
        mask = np.zeros(shape, dtype=bool)
        for x, y in pos[truth["directions"] == side]:
            c0, c1 = max(int(x - r) - 1, 0), min(int(x + r) + 2, w)
            r0, r1 = max(int(h - y - r) - 1, 0), min(int(h - y + r) + 2, h)
            sub = (xc[r0:r1, c0:c1] - x) ** 2 + (yc[r0:r1, c0:c1] - y) ** 2 < r * r
            mask[r0:r1, c0:c1] |= sub
        white += mask.sum()
        outline += filled_outline(mask, fill).sum()
    return float(white / outline) if outline else float("nan")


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


#: the experiment's particles are measured this many frames after the first analysed one (the
#: linking of granpiv.synth.twin looks two frames back), at the latest two frames before contact
TWIN_MEASURE_AFTER_FIRST = 2
TRUTHS = ("auto", "twin", "generic")


def experiment_twin(src, exp: dict, cfg: dict) -> tuple:
    """The experiment's twin: an MD run from the particles measured in its video.

    :func:`granpiv.synth.twin.measure_particles` on a pre-contact frame (linked velocities),
    carried back in straight lines to the first analysed frame (free flight: at most
    ``TWIN_MEASURE_AFTER_FIRST`` frames, so that the twin's film has the experiment's
    pre-contact frames), :func:`~granpiv.synth.twin.twin_setup` (walls: the ``[roi]`` or the
    image bounds, the paper's contact model) and :func:`~granpiv.synth.twin.run_twin` to the
    end of the analysed frames, sampled at the video's frame times.  ``exp`` is
    :func:`_experiment`'s.

    Returns
    -------
    trajectory, camera, units, info
        ``info``: start frame (twin frame 0 is this frame of the video), measured frame,
        particles, the largest overlap-removal move (σ) and the setup's notes.
    """
    from granpiv.synth import Camera
    from granpiv.synth import twin as T

    k0, first = exp["t0_frame"], exp["first"]
    ref = min(first + TWIN_MEASURE_AFTER_FIRST, k0 - 2)
    if ref < first:
        raise InputError(f"no pre-contact frame to start the twin from (contact at frame {k0})")
    mask = None
    if any(cfg.get("roi", {}).values()):
        from granpiv.image import roi_from_config, roi_mask

        roi = roi_from_config(cfg["roi"])
        mask = None if roi is None else roi_mask(roi, src.shape)
    times = exp["t0"] + (np.arange(len(src)) - k0) / exp["fps"]
    m = T.measure_particles(src, ref, px_per_cm=exp["px_per_cm"], last_frame=k0 - 1, mask=mask,
                            times=times)  # fmt: skip
    m = _carried_back(m, first, float(times[first]))
    walls = T.walls_from_roi(cfg.get("roi"), src.shape)
    setup = T.twin_setup(m, t0_s=exp["t0"], fps=exp["fps"], walls_px=walls)
    run = T.run_twin(setup, t_end_s=float(times[exp["last"]] - exp["t0"]))
    h, w = src.shape
    cam = Camera(px_per_cm=exp["px_per_cm"], width=int(w), height=int(h), fps=exp["fps"],
                 bit_depth=max(8, min(exp["bit_depth"], 16)), origin_px=walls[:2],
                 sigma_cm=setup.units.sigma_cm)  # fmt: skip
    info = {"start_frame": int(first), "measured_frame": int(ref), "n_particles": int(len(m)),
            "moved_sigma": float(setup.moved_sigma), "notes": list(setup.notes),
            "md_seconds": float(run.seconds)}  # fmt: skip
    return run.trajectory, cam, setup.units, info


def _carried_back(m, frame: int, time_s: float):
    """Measured particles moved in straight lines to an earlier pre-contact ``frame``; those
    without a linked velocity take their nearest linked neighbour's."""
    import dataclasses

    from scipy.spatial import cKDTree

    xy = np.column_stack([m.x_px, m.y_px])
    v = np.column_stack([m.vx_cm_s, m.vy_cm_s])
    ok = np.all(np.isfinite(v), axis=1)
    if not ok.any():
        raise InputError("no particle velocity could be measured in the pre-contact frames")
    if not ok.all():
        v[~ok] = v[ok][cKDTree(xy[ok]).query(xy[~ok])[1]]
    back = (time_s - m.time_s) * v * m.px_per_cm
    x, y = xy[:, 0] + back[:, 0], xy[:, 1] + back[:, 1]
    return dataclasses.replace(m, frame=int(frame), time_s=time_s, x_px=x, y_px=y,
                               vx_cm_s=v[:, 0], vy_cm_s=v[:, 1])  # fmt: skip


def _generic_twin(src, exp: dict, look) -> tuple:
    """:func:`generic_collision`, simulated: trajectory, camera, units, info."""
    from granpiv.md import simulate

    n_frames = exp["last"] - exp["first"] + 1
    summ = {**exp["summary"], "t0": exp["t0"] - exp["first"] / exp["fps"]}
    setup, cam, phi0 = generic_collision(summ, look, src.shape, px_per_cm=exp["px_per_cm"],
                                         fps=exp["fps"], bit_depth=exp["bit_depth"] or 8,
                                         n_frames=n_frames)  # fmt: skip
    times = cam.md_snapshot_times(n_frames, setup.units)
    traj = simulate(setup.state, box=setup.box, model=setup.model, t_end=float(times[-1]),
                    snapshot_times=times)  # fmt: skip
    info = {"start_frame": exp["first"], "n_particles": int(setup.state.n), "phi0": phi0}
    return traj, cam, setup.units, info


def build_truth(video, exp: dict, cfg: dict, look, truth: str = "auto", log=lambda _m: None):
    """The collision whose truth is known, filmed later with the video's look.

    ``truth``: "twin" (the experiment's twin, :func:`experiment_twin`), "generic" (a
    collision of the measured geometry, :func:`generic_collision`) or "auto" (the twin, and
    the generic collision when the twin cannot be built, with the reason).

    Returns ``(trajectory, camera, units, info)``; ``info["truth"]`` says which was built.
    """
    from granpiv.io import open_frames

    if truth not in TRUTHS:
        raise InputError(f"--truth must be one of {', '.join(TRUTHS)}, got {truth!r}")
    src = open_frames(video)
    try:
        if truth != "generic":
            try:
                log("measuring the particles of a pre-contact frame; simulating the twin")
                traj, cam, units, info = experiment_twin(src, exp, cfg)
                return traj, cam, units, {"truth": "twin", **info,
                    "kind": "the experiment's twin (MD from its measured start)"}  # fmt: skip
            except InputError as exc:
                if truth == "twin":
                    raise
                reason = f"no twin: {exc}"
                log(f"{reason}; using a generic collision with the measured geometry")
        else:
            reason = "asked for (--truth generic)"
        traj, cam, units, info = _generic_twin(src, exp, look)
    finally:
        src.close()
    return traj, cam, units, {"truth": "generic", **info, "reason": reason,
                              "kind": "generic collision with the measured geometry"}  # fmt: skip


# --------------------------------------------------------------------------- the command


def _experiment(result) -> dict:
    """What validate needs of the video's analyze result (times on the video's clock, s)."""
    from granpiv.analysis.results import read_result

    r = read_result(result)
    a, b = r.run.frame_range
    return {
        "summary": r.summary,
        "px_per_cm": float(r.px_per_cm),
        "fps": float(r.frames.fps),
        "bit_depth": int(r.frames.bit_depth) or 8,
        "first": a,
        "last": b - 1,
        "t0": float(r.energy.t0),
        "t0_frame": int(r.energy.t0_frame),
        "share": r.jamming.jammed_share,
        "time": r.energy.time,
    }


def _aggregate(per_seed: list[dict]) -> dict:
    """Mean and worst (largest magnitude) over the seeds of every error key."""
    errors = {}
    for key in ERROR_KEYS:
        vals = [e[key] for e in per_seed if e[key] is not None]
        errors[key] = {
            "mean": float(np.mean(vals)) if vals else None,
            "worst": float(max(vals, key=abs)) if vals else None,
        }
    return errors


def _outputs(out: Path, seeds: int, *, result, video, overwrite: bool) -> dict:
    """Every file the run writes, checked before any work (no file replaced silently)."""
    from granpiv.io.safe import check_output

    paths = {"report": out / "validate.json", "page": out / "index.html"}
    if result is None:
        paths["result"] = out / "experiment.result.h5"
    for k in range(seeds):
        for kind, ext in (("video", "cine"), ("truth", "truth.h5"), ("result", "result.h5")):
            paths[f"{kind}_{k}"] = out / f"twin_{k}.{ext}"
    for p in paths.values():
        check_output(p, overwrite=overwrite, inputs=[video, result])
    return paths


def validate_video(
    video,
    *,
    out_dir,
    config: dict,
    config_text: str = "",
    result=None,
    seeds: int = 3,
    truth: str = "auto",
    px_per_cm: float | None = None,
    fps: float | None = None,
    overwrite: bool = False,
    log: Callable[[str], None] = lambda _m: None,
) -> dict:
    """Validate the analysis of ``video`` on synthetic twins; write ``out_dir/validate.json``.

    Returns the report (also written as JSON): ``realism`` (the measured look), ``truth``
    ("twin" or "generic", :func:`build_truth`), ``twin`` (what was simulated), ``errors``
    (per key: ``mean`` and ``worst`` over the seeds), ``per_seed``, ``experiment`` (the
    video's own summary), the settings used and the files written.
    """
    from granpiv.io.safe import atomic_output
    from granpiv.pipeline import analyze_video
    from granpiv.synth.video import make_video

    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= 20:
        raise InputError(f"--seeds must be a whole number from 1 to 20, got {seeds!r}")
    if truth not in TRUTHS:
        raise InputError(f"--truth must be one of {', '.join(TRUTHS)}, got {truth!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    paths = _outputs(out, seeds, result=result, video=video, overwrite=overwrite)
    if result is None:
        result = paths["result"]
        log("analysing the video with your settings")
        analyze_video(video, out=result, config=config, config_text=config_text,
                      px_per_cm=px_per_cm, fps=fps)  # fmt: skip
    exp = _experiment(result)
    look_frame = max(exp["t0_frame"] - LOOK_FRAMES_BEFORE_T0, exp["first"])
    realism, look = _measure_look(video, look_frame)
    log(f"measured look: radius {look.radius_px:.2f} px, noise {look.noise_sd:.4f}, "
        f"blur {look.blur_px:.2f} px")  # fmt: skip
    traj, cam, units, twin = build_truth(video, exp, config, look, truth, log)
    per_seed, files = [], {}
    syn_cfg = json.loads(json.dumps(config))
    syn_cfg["scale"].update(px_per_cm=exp["px_per_cm"], fps=exp["fps"])
    attrs = {"phi0": twin["phi0"]} if "phi0" in twin else None
    fraction = config["jamming"]["jammed_fraction"]
    for k in range(seeds):
        vid, tru, res = paths[f"video_{k}"], paths[f"truth_{k}"], paths[f"result_{k}"]
        log(f"seed {k + 1}/{seeds}: filming the twin and analysing it with your settings")
        make_video(traj, cam, vid, realism=realism, truth_path=tru, units=units, seed=1000 + k,
                   overwrite=overwrite, truth_attrs=attrs)  # fmt: skip
        analyze_video(vid, out=res, config=syn_cfg, config_text=config_text)
        err = collision_errors(res, tru, syn_cfg)
        err["t_jam_frames_twin"] = err["t_jam_frames"]  # the twin's own (its crossing's)
        err["t_jam_frames"] = _nan_to_none(transferred_t_jam_error(
            exp["time"], exp["share"], *share_error(res, tru, syn_cfg), fraction=fraction,
            fps=exp["fps"]))  # fmt: skip
        per_seed.append(err)
        files[f"seed_{k}"] = {"video": vid.name, "truth": tru.name, "result": res.name}
    report = {
        "video": str(video),
        "result": str(result),
        "realism": _look_dict(look),
        "look_frame": look_frame,
        "truth": twin["truth"],
        "twin": {**twin, "seeds": seeds},
        "errors": _aggregate(per_seed),
        "per_seed": per_seed,
        "experiment": exp["summary"],
        "definitions": {"after_floor": AFTER_FLOOR, "mass_share": MASS_SHARE,
                        "outlier_px": OUTLIER_PX},
        "config_effective": config,
        "files": files,
    }  # fmt: skip
    report["warnings"] = validate_warnings(report, exp["share"],
                                           config["jamming"]["jammed_fraction"])  # fmt: skip
    with atomic_output(paths["report"]) as tmp:
        tmp.write_text(json.dumps(report, indent=2, default=_json_default))
    return report


def _measure_look(video, frame: int):
    """(Realism, Look) of ``frame`` of the video (:func:`granpiv.synth.look.estimate_realism`)."""
    from granpiv.io import open_frames
    from granpiv.synth.look import estimate_realism

    src = open_frames(video)
    try:
        return estimate_realism(src, frame=frame)
    finally:
        src.close()


def _look_dict(look) -> dict:
    keys = ("radius_px", "brightness_mean", "brightness_sd", "background",
            "background_unevenness", "noise_sd", "blur_px", "specks_per_mpx")  # fmt: skip
    return {k: getattr(look, k) for k in keys}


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

    With the twin's ``truth`` (:func:`synthetic_truth`), also the same of the truth's window
    displacements, so that peak locking shows as a measured histogram peaked where the true one
    is not.  Returns ``(measured, true)`` (``true`` empty without a truth).
    """
    from granpiv.io.results import open_result, read_frames, read_piv, read_piv_pair, read_run_info

    meas, true = [], []
    with open_result(result_path) as f:
        piv, run, frames = read_piv(f), read_run_info(f), read_frames(f)
        scale, a = float(run.px_per_cm), run.frame_range[0]
        h, w = frames.height, frames.width
        x_px, y_px = piv.x * scale, piv.y * scale
        n = piv.n_pairs
        for i in np.unique(np.linspace(0, n - 1, min(n, PEAK_LOCK_PAIRS)).astype(int)):
            p = read_piv_pair(f, int(i))
            ok = p.valid & (p.mass >= MASS_SHARE * window**2)
            dt = float(piv.dt[i])
            fields = [p.u, p.v]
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
    from granpiv.analysis.results import read_result
    from granpiv.io import open_frames
    from granpiv.io.results import open_result, read_piv_pair

    out = Path(out_dir)
    syn_cfg = json.loads(json.dumps(cfg))
    runs = []
    for k, files in enumerate(report["files"].values()):
        tr = synthetic_truth(out / files["truth"], syn_cfg)
        with open_result(out / files["result"]) as f:
            r = read_result(f)
            e = r.piv.E_T
            e0 = float(r.energy.E0)
            t = tr["t_mid"][: len(e)] - tr["t0"]
            runs.append({"t": t, "piv": e / e0, "truth": tr["energy"][: len(e)] / tr["e0"]})
            if k == 0:
                scale = float(r.px_per_cm)
                x_cm, y_cm = r.piv.x, r.piv.y
                h, w = r.frames.height, r.frames.width
                pairs = _compared_pairs(len(e), tr, 0)
                i = pairs[min(len(pairs) - 1, len(pairs) // 2 + 1)]
                win = cfg["piv"]["window"]
                mass, ut, vt = window_truth(tr, i, x_cm * scale, y_cm * scale, win, (h, w))
                p = read_piv_pair(f, i)
                ok = p.valid & (mass >= MASS_SHARE * win**2)
                du = np.where(ok, p.u - ut, np.nan)
                dv = np.where(ok, p.v - vt, np.nan)
                err_map = {"x_cm": x_cm, "y_cm": y_cm, "du": du, "dv": dv,
                           "t": float(tr["t_mid"][i] - tr["t0"])}  # fmt: skip
    en = read_result(report["result"]).energy
    experiment = {"t": en.time, "e_norm": en.E_T_norm}
    first = report["files"]["seed_0"]
    look_frame = int(report["look_frame"])
    real_src = open_frames(report["video"])
    twin_src = open_frames(out / first["video"])
    try:  # the twin's frame 0 is the video's frame start_frame
        k = int(np.clip(look_frame - report["twin"]["start_frame"], 0, len(twin_src) - 1))
        frames = {
            "real": real_src.read(look_frame),
            "synthetic": twin_src.read(k),
            "real_bin": _binary(real_src, cfg, look_frame),
            "syn_bin": _binary(twin_src, syn_cfg, k),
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
                    out / first["result"], window, synthetic_truth(out / first["truth"], syn_cfg)
                ),
                strict=True,
            ),
            experiment=subpixel_displacements(report["result"], window)[0],
        ),
        "frames": frames,
    }

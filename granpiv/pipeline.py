"""``analyze_video``: frames -> binarize -> PIV -> energy, jamming, decay, P(v) -> HDF5.

The run, for one video:

1. **Contact scan** (sequential, cheap): binarize frames from the first one
   and follow the two clusters (:class:`granpiv.analysis.geometry.ContactTracker`)
   until they touch.  That frame defines t0; the frame before it gives the
   clusters' geometry (phi0, a, b).
2. **PIV** over every consecutive pair (:func:`granpiv.piv.video.iter_piv_video`:
   blocks of ``[pipeline] chunk_pairs`` pairs, one frame of overlap, on ``jobs``
   threads, every frame binarized at one level for the whole range).  Blocks
   are appended to the result's ``.partial`` file in order as they finish; the
   number of blocks in flight is bounded, so memory does not grow with the
   video's length.  ``resume=True`` skips the pairs already stored.
3. **Stages** read the stored fields back block by block: E0 and E_T/E0,
   jammed share, fronts, t_jam, Sigma(tau) with both predictions, the late
   decay, the distributions, and a montage of frames for the plots.
4. The file is moved into place only then (:mod:`granpiv.io.results`).

Everything from the stored fields on is a deterministic function of them, so
a run that was killed and resumed writes the same numbers as one that was not.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import time as _time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import ConfigError, InputError
from granpiv.piv.video import PIV_SCHEMA

#: the analyze configuration: section -> key -> default (configs/default.toml documents each)
SCHEMA: dict[str, dict[str, Any]] = {
    "scale": {"px_per_cm": 0.0, "fps": 0.0},
    # the [binarize], [roi] and [piv] keys are granpiv.piv.video's
    "binarize": copy.deepcopy(PIV_SCHEMA["binarize"]),
    "roi": copy.deepcopy(PIV_SCHEMA["roi"]),
    "piv": copy.deepcopy(PIV_SCHEMA["piv"]),
    "pipeline": {"chunk_pairs": 32, "jobs": 0},
    "contact": {
        "smooth_px": 0,
        "density_threshold": 0.3,
        "min_cluster_fraction": 0.2,
        "touch_px": 0.5,
    },
    "energy": {"plateau_pairs": 10, "onset_sigmas": 3.0},
    "geometry": {"fill_radius_px": 0.0, "v0_pairs": 3},
    "jamming": {
        "velocity_fraction": 0.5,
        "jammed_fraction": 0.95,
        "fit_tau": [0.2, 0.8],
        "phi_j": 0.9068996821171089,
        "density_exponents": [1.0, 1.5],
        "t_jam": "share",
    },
    "decay": {"fit_range": []},
    "distributions": {
        "times": [],
        "bins": 120,
        "v_max": 3.0,
        "tail_min": 0.1,
        "particle_area_px": 0.0,
    },
    "montage": {"panels": 8},
}

ProgressFn = Callable[[int, int], None]

#: bumped when the same input and config would give other stored numbers (a .partial from an
#: older revision is then not resumed): 2 = one binarization level and floor per video
PIPELINE_REVISION = 2


def _positive(cfg: dict, section: str, key: str, *, allow_zero: bool = False) -> None:
    v = cfg[section][key]
    if v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(f"config key '{section}.{key}' must be positive, got {v!r}")


def check_config(cfg: dict) -> dict:
    """Value checks beyond types (ranges, list lengths); raises ConfigError naming the key."""
    j = cfg["jamming"]
    for key in ("velocity_fraction", "jammed_fraction"):
        if not 0 < j[key] < 1 + (key == "jammed_fraction") * 1e-12:
            raise ConfigError(f"config key 'jamming.{key}' must be in (0, 1], got {j[key]!r}")
    ft = j["fit_tau"]
    if len(ft) != 2 or not all(isinstance(v, int | float) for v in ft) or not 0 < ft[0] < ft[1]:
        raise ConfigError(
            f"config key 'jamming.fit_tau' must be [lo, hi] with 0 < lo < hi, got {ft!r}"
        )
    if not all(isinstance(v, int | float) for v in j["density_exponents"]):
        raise ConfigError("config key 'jamming.density_exponents' must be a list of numbers")
    if j["t_jam"] not in ("share", "front"):
        raise ConfigError(
            f"config key 'jamming.t_jam' must be 'share' or 'front', got {j['t_jam']!r}"
        )
    fr = cfg["decay"]["fit_range"]
    if fr and (len(fr) != 2 or not 0 < fr[0] < fr[1]):
        raise ConfigError(
            f"config key 'decay.fit_range' must be [] or [lo, hi] with "
            f"0 < lo < hi (s after t_jam), got {fr!r}"
        )
    if not all(isinstance(v, int | float) for v in cfg["distributions"]["times"]):
        raise ConfigError("config key 'distributions.times' must be a list of numbers (s)")
    for s, k in (
        ("piv", "window"),
        ("piv", "step"),
        ("pipeline", "chunk_pairs"),
        ("distributions", "bins"),
        ("distributions", "v_max"),
        ("contact", "density_threshold"),
        ("montage", "panels"),
    ):
        _positive(cfg, s, k)
    for s, k in (
        ("pipeline", "jobs"),
        ("scale", "px_per_cm"),
        ("scale", "fps"),
        ("contact", "touch_px"),
        ("energy", "plateau_pairs"),
        ("geometry", "fill_radius_px"),
    ):
        _positive(cfg, s, k, allow_zero=True)
    return cfg


#: configs shipped with granpiv, by name (``-c paper``): the one home of the paper's settings
PACKAGED_CONFIGS = ("paper",)


def resolve_config_path(path: str | Path) -> Path:
    """A config file's path; a bare packaged name (``"paper"``) is the file shipped in
    ``granpiv/configs/``."""
    if str(path) in PACKAGED_CONFIGS and not Path(path).exists():
        from importlib.resources import files

        return Path(str(files("granpiv.configs") / f"{path}.toml"))
    return Path(path)


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> tuple[dict, str]:
    """The analyze configuration: defaults, a TOML file laid over them, then ``overrides``.

    Returns ``(config, text)`` where ``text`` is the TOML given (stored in the result).
    """
    from granpiv.config import merge, read_toml

    data, text = ({}, "") if path is None else read_toml(resolve_config_path(path))
    cfg = merge(SCHEMA, data)
    if overrides:
        cfg = merge(cfg, overrides)
    check_config(cfg)
    from granpiv.piv.video import binarize_options

    binarize_options(cfg)  # the threshold and the ROI's shape are checked here, before any work
    return cfg, text


def _binarizer(opts: dict, level: float | None):
    """frame -> binary frame, at the video's level (as the PIV sees the frames)."""
    from granpiv.image import binarize

    if level is not None:
        opts = {**opts, "method": "fixed", "threshold": level}
    return lambda frame: binarize(frame, **opts)


# --------------------------------------------------------------------------- contact scan


def scan_contact(
    src, first: int, last: int, times: np.ndarray, cfg: dict, px_per_cm: float, binarize_fn=None
) -> dict:
    """Follow the clusters from frame ``first`` until they touch (before ``last``).

    Returns a dict: ``frame`` (index of the first touching frame), ``gap_px``
    (per scanned frame), the left/right :class:`ClusterGeometry`, their
    outlines, the contact position ``x_contact_px`` / ``y_contact_px`` and the
    particle area.
    """
    from granpiv.analysis.geometry import ContactTracker, cluster_geometry
    from granpiv.piv.video import binarize_options

    binarize_fn = binarize_fn or _binarizer(binarize_options(cfg), None)
    c = cfg["contact"]
    prev = binarize_fn(src.read(first))
    tracker = ContactTracker(
        prev,
        smooth_px=c["smooth_px"],
        density_threshold=c["density_threshold"],
        min_fraction=c["min_cluster_fraction"],
        touch_px=c["touch_px"],
    )
    step = tracker.first_step
    gaps = [step.gap_px]
    if step.touching:
        raise InputError(
            f"the clusters already touch in the first analysed frame ({first}): start the "
            "analysis earlier (--frames)"
        )
    k = first
    prev_masks = tracker.masks
    prev_where = step.where
    while True:
        k += 1
        if k >= last:
            raise InputError(
                f"the two clusters never touch in frames {first}:{last} (smallest gap "
                f"{min(gaps):.1f} px); analyse a longer range or check [contact] touch_px"
            )
        prev_masks = tracker.masks
        prev_where = step.where or prev_where
        cur = binarize_fn(src.read(k))
        step = tracker.step(cur)
        gaps.append(step.gap_px)
        if step.touching:
            break
        prev = cur
    h, w = prev.shape
    fill = cfg["geometry"]["fill_radius_px"] or tracker.particle_radius
    geoms, outlines = [], []
    for side, m in zip(("left", "right"), prev_masks, strict=True):
        g, ol = cluster_geometry(m, side=side, px_per_cm=px_per_cm, fill_radius_px=fill)
        geoms.append(g)
        outlines.append(ol)
    where = step.where or prev_where
    if where:
        xc, yc = where[1] + 0.5, h - where[0] - 0.5
    else:  # between the facing edges of the two clusters
        cols_l = np.flatnonzero(prev_masks[0].any(axis=0))
        cols_r = np.flatnonzero(prev_masks[1].any(axis=0))
        xc = 0.5 * (cols_l[-1] + 1 + cols_r[0])
        yc = 0.5 * (geoms[0].y_cm + geoms[1].y_cm) * px_per_cm
    return {
        "frame": k,
        "gap_px": np.asarray(gaps, dtype=np.float64),
        "geometry": geoms,
        "outlines": outlines,
        "x_contact_px": float(xc),
        "y_contact_px": float(yc),
        "particle_area_px": tracker.particle_area,
        "particle_radius_px": tracker.particle_radius,
    }


# --------------------------------------------------------------------------- the run


def _parse_frames(frames, n: int) -> tuple[int, int]:
    if frames is None:
        a, b = 0, n
    elif isinstance(frames, str):
        try:
            sa, sb = frames.split(":")
            a = int(sa) if sa.strip() else 0
            b = int(sb) if sb.strip() else n
        except ValueError:
            raise InputError(f"--frames must be A:B (frame indices), got {frames!r}") from None
    else:
        a, b = frames
    if a < 0:
        a += n
    if b < 0:
        b += n
    b = min(b, n)
    if not 0 <= a < b:
        raise InputError(f"frame range {a}:{b} is empty for a video of {n} frames")
    if b - a < 3:
        raise InputError(f"frame range {a}:{b} has fewer than 3 frames")
    return a, b


def _resolve_scale(px_per_cm, cfg, meta) -> float:
    for value, where in (
        (px_per_cm, "--px-per-cm"),
        (cfg["scale"]["px_per_cm"] or None, "config scale.px_per_cm"),
        (meta.get("px_per_cm") if meta else None, "the video's metadata"),
    ):
        if value is not None:
            v = float(value)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"px_per_cm from {where} must be a positive number, got {value}")
            return v
    raise InputError(
        "the image scale is unknown: give --px-per-cm, set [scale] px_per_cm in the config, "
        "or put px_per_cm in a granpiv.toml beside the frames"
    )


def analyze_video(
    video,
    *,
    out: str | Path,
    config: dict | None = None,
    config_text: str = "",
    frames=None,
    px_per_cm: float | None = None,
    fps: float | None = None,
    jobs: int | None = None,
    resume: bool = False,
    progress: ProgressFn | None = None,
    command: str = "",
    open_options: dict | None = None,
) -> dict:
    """Analyse one video end to end and write its result file.

    Parameters
    ----------
    video : path or FrameSource
        What :func:`granpiv.io.open_frames` opens, or an open reader.
    out : path
        Result file (HDF5).  Written to ``out.partial`` and moved into place at
        the end; an existing ``out`` is untouched unless the run completes.
    config : dict, optional
        From :func:`load_config` (defaults when None).
    config_text : str
        The TOML text, stored in the result.
    frames : "A:B" or (a, b), optional
        Frame range (Python slice semantics).
    px_per_cm : float, optional
        Scale; overrides the config and the video's metadata.
    fps : float, optional
        Overrides the frame times: ``t = index / fps``.
    jobs : int, optional
        Threads for PIV, 0 = all cores (default: ``[pipeline] jobs``).
    resume : bool
        Continue ``out.partial`` from an interrupted run with the same settings.
    progress : callable (done, total), optional
        Called after each block of pairs is stored.
    open_options : dict, optional
        Passed to :func:`granpiv.io.open_frames`.

    Returns
    -------
    dict
        The summary (see :func:`granpiv.io.results.summary`).
    """
    from granpiv.io import FrameSource, open_frames
    from granpiv.io.results import ResultWriter, summary

    cfg = check_config(config if config is not None else load_config()[0])
    open_options = dict(open_options or {})
    if isinstance(video, FrameSource):
        src, path = video, None
    else:
        path = str(video)
        src = open_frames(path, **open_options)
    try:
        n = len(src)
        if n == 0:
            raise InputError(f"{video}: no frames")
        a, b = _parse_frames(frames, n)
        fps_eff = fps or cfg["scale"]["fps"] or None
        if fps_eff is not None:
            if not (math.isfinite(fps_eff) and fps_eff > 0):
                raise InputError(f"fps must be a positive number, got {fps_eff}")
            times = np.arange(n, dtype=np.float64) / float(fps_eff)
        else:
            times = np.asarray(src.times, dtype=np.float64)
        times = times[a:b]
        scale = _resolve_scale(px_per_cm, cfg, getattr(src, "meta", {}) or {})
        jobs = int(cfg["pipeline"]["jobs"] if jobs is None else jobs)
        if jobs < 0:
            raise InputError(f"--jobs must be 0 (all cores) or more, got {jobs}")
        full_times = np.array(src.times, dtype=np.float64)
        full_times[a:b] = times

        from granpiv.piv.video import video_binarization

        binarization = video_binarization(src, cfg, a, b)
        binarize_fn = _binarizer(*binarization[:2])
        contact = scan_contact(src, a, b, times - times[0], cfg, scale, binarize_fn)
        k0 = contact["frame"]
        t0 = float(times[k0 - a])

        fingerprint = json.dumps(
            {
                "input": str(Path(path).resolve()) if path else repr(src),
                "frames": [a, b],
                "px_per_cm": scale,
                "fps": fps_eff,
                # what shapes the stored numbers; [pipeline] jobs does not
                "config": {k: v for k, v in cfg.items() if k != "pipeline"},
                "chunk_pairs": cfg["pipeline"]["chunk_pairs"],
                "method": PIPELINE_REVISION,
                "n": n,
                "shape": list(src.shape),
            },
            sort_keys=True,
            default=str,
        )
        writer = ResultWriter(
            out,
            fingerprint=fingerprint,
            resume=resume,
            root_attrs={
                "command": command,
                "input": str(path) if path else repr(src),
                "config": config_text,
                "config_effective": json.dumps(cfg, sort_keys=True),
                "px_per_cm": scale,
                "frame_range": (a, b),
            },
        )
        try:
            h, w = src.shape
            writer.write_frames(
                times,
                {
                    "width": w,
                    "height": h,
                    "count": b - a,
                    "first": a,
                    "fps": float(fps_eff or getattr(src, "fps", float("nan"))),
                    "bit_depth": int(getattr(src, "bit_depth", 0)),
                },
            )
            _run_piv(src, writer, a, b, full_times, scale, cfg, jobs, progress, binarization)
            _run_stages(src, writer, a, times, t0, k0, contact, scale, cfg, binarize_fn)
        except BaseException:
            writer.close()
            raise
        final = writer.finalize()
    finally:
        if path is not None:
            src.close()
    from granpiv.io.results import open_result

    with open_result(final) as f:
        return summary(f)


def _run_piv(src, writer, a, b, times, scale, cfg, jobs, progress, binarization):
    """PIV of the pairs (i, i + 1), a <= i < b - 1, appended to ``writer`` in blocks.

    ``times`` (s) holds every frame of the source (those of ``a:b`` used).  Blocks are
    ``[pipeline] chunk_pairs`` pairs counted from ``a``; a resumed run starts at the first
    block not stored, with the level and chunking of the whole range, so it repeats the
    uninterrupted run's numbers.
    """
    from granpiv.piv import translational_energy
    from granpiv.piv.video import iter_piv_video

    total = b - a - 1
    done = writer.pairs_done
    chunk = int(cfg["pipeline"]["chunk_pairs"])
    if progress:
        progress(done, total)
    if done >= total:
        return
    if done % chunk:
        raise InputError(
            f"{writer.tmp}: {done} pairs stored, not a whole number of {chunk}-pair blocks"
        )

    def store(s: int, fields: list) -> None:
        e = s + len(fields)
        if "piv" not in writer.file:
            writer.init_piv(fields[0].x / scale, fields[0].y / scale)
        t_a, t_b = times[a + s : a + e], times[a + s + 1 : a + e + 1]
        dt = t_b - t_a
        conv = (1.0 / (scale * dt))[:, None, None]
        u = np.stack([f.u for f in fields]) * conv
        v = np.stack([f.v for f in fields]) * conv
        weight = np.stack([f.weight for f in fields])
        writer.append_pairs(
            {
                "u": u,
                "v": v,
                "mass": np.stack([f.mass for f in fields]),
                "weight": weight,
                "valid": np.stack([f.valid for f in fields]),
                "peak_ratio": np.stack([f.peak_ratio for f in fields]),
                "time": 0.5 * (t_a + t_b),
                "dt": dt,
                "E_T": translational_energy(weight, u, v),
            }
        )
        if progress:
            progress(writer.pairs_done, total)

    piv_cfg = {
        "piv": cfg["piv"],
        "binarize": cfg["binarize"],
        "roi": cfg["roi"],
        "run": {"workers": jobs, "chunk": chunk, "start": a, "stop": b, "warm_start": True},
    }
    block: list = []
    first = done
    stream = iter_piv_video(src, piv_cfg, times=times, skip_pairs=done, binarization=binarization)
    with contextlib.closing(stream):  # its threads stop even if storing fails
        for i, _, _, field in stream:
            block.append(field)
            if len(block) == chunk or i == b - 2:
                store(first, block)
                first += len(block)
                block = []


def _read_blocks(g, names, block=64):
    m = g["time"].shape[0]
    for s in range(0, m, block):
        e = min(s + block, m)
        yield s, e, {k: g[k][s:e] for k in names}


def _run_stages(src, writer, a, times, t0, k0, contact, scale, cfg, binarize_fn):
    from granpiv.analysis.decay import late_decay
    from granpiv.analysis.distributions import (
        nearest_indices,
        one_particle_floor,
        tail_fits,
        velocity_histogram,
        weighted_kurtosis,
    )
    from granpiv.analysis.energy import energy_drop_onset, energy_plateau
    from granpiv.analysis.geometry import window_cluster_labels
    from granpiv.analysis.jamming import (
        analyze_sigma,
        front_speed,
        jamming_state,
        jamming_time,
        sigma_prediction,
        t_jam_front,
    )
    from granpiv.errors import GranpivError

    f = writer.file
    g = f["piv"]
    m = g["time"].shape[0]
    t_abs = g["time"][:]
    t = t_abs - t0
    E = g["E_T"][:]
    notes: list[str] = []

    # ---- energy
    ce = cfg["energy"]
    plat = energy_plateau(t, E, n_pairs=ce["plateau_pairs"])
    e_norm = E / plat.E0 if plat.E0 > 0 else np.full_like(E, np.nan)
    onset = energy_drop_onset(t, E, plat, n_sigma=ce["onset_sigmas"])
    dt_med = float(np.median(np.diff(times))) if times.size > 1 else float("nan")
    if np.isfinite(onset) and abs(onset) > 3 * dt_med:
        notes.append(
            f"energy-drop onset at t = {onset:+.3f} s disagrees with the contact "
            f"frame by more than 3 frames"
        )

    # ---- cluster speeds from the last pre-contact pairs
    x_px, y_px = g["x"][:] * scale, g["y"][:] * scale
    window = cfg["piv"]["window"]
    labels = window_cluster_labels(contact["outlines"], x_px, y_px, margin_px=window / 2)
    pre = np.flatnonzero(t < 0)[-cfg["geometry"]["v0_pairs"] :]
    sums = np.zeros((2, 3))  # per cluster: mass, mass*u, mass*|u|
    for k in pre:
        u = g["u"][k].astype(np.float64)
        w = g["weight"][k].astype(np.float64)
        ok = np.isfinite(u) & (w > 0)
        for c in (0, 1):
            sel = ok & (labels == c + 1)
            sums[c] += (w[sel].sum(), (w[sel] * u[sel]).sum(), (w[sel] * np.abs(u[sel])).sum())
    if np.any(sums[:, 0] <= 0):
        raise InputError("no PIV mass inside a cluster before contact: check the binarization")
    mean_u = sums[:, 1] / sums[:, 0]
    v0_each = sums[:, 2] / sums[:, 0]
    v0 = float(sums[:, 2].sum() / sums[:, 0].sum())
    u_cm = float(sums[:, 1].sum() / sums[:, 0].sum())
    directions = (float(np.sign(mean_u[0] - u_cm) or 1.0), float(np.sign(mean_u[1] - u_cm) or -1.0))
    v0_com = float(np.sum(sums[:, 0] * np.abs(mean_u - u_cm)) / sums[:, 0].sum())
    geoms = contact["geometry"]
    masses = np.array([gm.mass_px for gm in geoms])
    phi0 = float(np.average([gm.phi0 for gm in geoms], weights=masses))
    a_cm = float(np.average([gm.a_cm for gm in geoms], weights=masses))
    b_cm = float(np.average([gm.b_cm for gm in geoms], weights=masses))

    # ---- jamming, block by block
    cj = cfg["jamming"]
    x_c0 = contact["x_contact_px"] / scale
    share = np.full(m, np.nan)
    fl = np.full(m, np.nan)
    fr = np.full(m, np.nan)
    xg = g["x"][:]
    for s, e, blk in _read_blocks(g, ("u", "weight", "time")):
        for i in range(e - s):
            st = jamming_state(
                blk["u"][i].astype(np.float64),
                blk["weight"][i],
                xg,
                x_contact=x_c0 + u_cm * (blk["time"][i] - t0),
                directions=directions,
                v0=v0_com,
                velocity_fraction=cj["velocity_fraction"],
                u_cm=u_cm,
            )
            share[s + i], fl[s + i], fr[s + i] = st.share, st.front_left, st.front_right
    t_jam = t_jam_share = jamming_time(t, share, cj["jammed_fraction"])
    gl, gr = (geoms[0], geoms[1]) if geoms[0].side == "left" else (geoms[1], geoms[0])
    t_jam_fr = t_jam_front(
        t, fl, fr, rear_left=gl.x_cm - gl.a_cm, rear_right=gr.x_cm + gr.a_cm,
        u_left=float(mean_u[geoms.index(gl)]), u_right=float(mean_u[geoms.index(gr)]),
        tolerance=0.5 * window / scale,
    ).t_jam  # fmt: skip
    if cj["t_jam"] == "front":
        t_jam = t_jam_fr
    sigma = 1.0 - e_norm
    tau = t / t_jam if np.isfinite(t_jam) and t_jam > 0 else np.full(m, np.nan)
    exps = tuple(float(p) for p in cj["density_exponents"])
    try:
        sa = analyze_sigma(
            t,
            sigma,
            t_jam=t_jam,
            fit_tau=tuple(cj["fit_tau"]),
            v0=v0_com,
            a=a_cm,
            phi0=phi0,
            phi_j=cj["phi_j"],
            exponents=exps,
        )
        s_exp, s_ci, s_n = sa.fit.exponent, sa.fit.exponent_ci, sa.fit.n
        s_pref, s_rms = sa.preferred, sa.rms_log
        s_amp = sa.fit.prefactor
    except GranpivError as exc:
        notes.append(f"Sigma fit: {exc}")
        s_exp, s_ci, s_n, s_pref, s_rms, s_amp = (
            float("nan"),
            (float("nan"),) * 2,
            0,
            float("nan"),
            {},
            float("nan"),
        )
    preds = {}
    for p in exps:
        try:
            preds[p] = sigma_prediction(
                t, v0=v0_com, a=a_cm, phi0=phi0, density_exponent=p, phi_j=cj["phi_j"]
            )
        except GranpivError as exc:
            notes.append(f"prediction: {exc}")
            preds[p] = np.full(m, np.nan)
    fs_l = front_speed(t, fl, x_c0, t_jam=t_jam) if np.isfinite(t_jam) else (np.nan, (np.nan,) * 2)
    fs_r = front_speed(t, fr, x_c0, t_jam=t_jam) if np.isfinite(t_jam) else (np.nan, (np.nan,) * 2)

    # ---- late decay
    fit_range = tuple(cfg["decay"]["fit_range"]) or None
    try:
        dec = late_decay(t, e_norm, t_jam=t_jam, dt=dt_med, fit_range=fit_range)
        gamma, gamma_ci, d_range, d_auto = dec.gamma, dec.gamma_ci, dec.fit_range, dec.automatic
        d_amp, d_n = dec.fit.prefactor, dec.fit.n
    except GranpivError as exc:
        notes.append(f"late decay: {exc}")
        gamma, gamma_ci, d_range = float("nan"), (float("nan"),) * 2, (float("nan"),) * 2
        d_auto, d_amp, d_n = fit_range is None, float("nan"), 0

    # ---- distributions
    cd = cfg["distributions"]
    wanted = [float(v) for v in cd["times"]] or [-np.inf, 0.5, 9.0]
    idx = nearest_indices(t, wanted)
    edges = np.linspace(-cd["v_max"], cd["v_max"], int(cd["bins"]) + 1)
    centers = 0.5 * (edges[1:] + edges[:-1])
    bw = float(edges[1] - edges[0])
    part = cd["particle_area_px"] or contact["particle_area_px"]
    P = {"vx": [], "vy": []}
    stats = {
        k: []
        for k in (
            "floor",
            "kurt_vx",
            "kurt_vy",
            "exp_vx",
            "exp_vy",
            "exp_vx_ci",
            "exp_vy_ci",
            "gw_vx",
            "gw_vy",
            "exprms_vx",
            "exprms_vy",
            "grms_vx",
            "grms_vy",
        )
    }
    for k in idx:
        w = g["weight"][k].astype(np.float64)
        for comp, name in (("u", "vx"), ("v", "vy")):
            vals = g[comp][k].astype(np.float64) / v0
            hist, _ = velocity_histogram(vals, w, edges)
            P[name].append(hist)
            stats[f"kurt_{name}"].append(weighted_kurtosis(vals, w))
        floor = one_particle_floor(part, float(w[w > 0].sum()), bw)
        stats["floor"].append(floor)
        for name in ("vx", "vy"):
            tf = tail_fits(centers, P[name][-1], tail_min=cd["tail_min"], floor=floor)
            stats[f"exp_{name}"].append(tf.exp_slope)
            stats[f"exp_{name}_ci"].append(tf.exp_slope_ci)
            stats[f"gw_{name}"].append(tf.gauss_width)
            stats[f"exprms_{name}"].append(tf.exp_rms)
            stats[f"grms_{name}"].append(tf.gauss_rms)

    # ---- montage frames (binary, bit-packed) for the Fig. 5-like plot
    panels = int(cfg["montage"]["panels"])
    mon_idx = _montage_pairs(t, t_jam, panels)
    packed = np.stack([np.packbits(binarize_fn(src.read(a + k)), axis=1) for k in mon_idx])

    # ---- write
    nan2 = (float("nan"), float("nan"))
    writer.write_group(
        "energy",
        {
            "time": (t, "s"),
            "E_T": (E, "white px cm^2/s^2"),
            "E_T_norm": (e_norm, "1"),
        },
        {
            "E0": plat.E0,
            "E0_std": plat.E0_std,
            "E0_pairs": plat.n,
            "E0_units": "white px cm^2/s^2",
            "t0": t0,
            "t0_frame": k0,
            "t0_energy": onset,
            "time_origin": "t0 (first contact)",
        },
    )
    gp = {"side": (np.array([gm.side for gm in geoms], dtype="S5"), "1")}
    for key, units in (
        ("phi0", "1"),
        ("a_cm", "cm"),
        ("b_cm", "cm"),
        ("x_cm", "cm"),
        ("y_cm", "cm"),
        ("mass_px", "white px"),
        ("outline_px", "px"),
    ):
        gp[key] = (np.array([getattr(gm, key) for gm in geoms]), units)
    gp["v0"] = (v0_each, "cm/s")
    gp["mean_u"] = (mean_u, "cm/s")
    gp["gap_px"] = (contact["gap_px"], "px")
    writer.write_group(
        "geometry",
        gp,
        {
            "contact_frame": k0,
            "particle_area_px": contact["particle_area_px"],
            "x_contact": x_c0,
            "y_contact": contact["y_contact_px"] / scale,
            "x_contact_units": "cm",
        },
    )
    jd = {
        "time": (t, "s"),
        "tau": (tau, "1"),
        "sigma": (sigma, "1"),
        "jammed_share": (share, "1"),
        "front_left": (fl, "cm"),
        "front_right": (fr, "cm"),
    }
    for p, arr in preds.items():
        jd[f"prediction_p{p:g}"] = (arr, "1")
    writer.write_group(
        "jamming",
        jd,
        {
            "t_jam": t_jam,
            "t_jam_units": "s",
            "t_jam_definition": cj["t_jam"],
            "t_jam_share": t_jam_share,
            "t_jam_front": t_jam_fr,
            "exponent": s_exp,
            "exponent_ci": s_ci,
            "exponent_n": s_n,
            "prefactor": s_amp,
            "fit_tau": tuple(cj["fit_tau"]),
            "phi0": phi0,
            "a": a_cm,
            "b": b_cm,
            "v0": v0,
            "v0_com": v0_com,
            "u_cm": u_cm,
            "a_units": "cm",
            "v0_units": "cm/s",
            "phi_j": cj["phi_j"],
            "velocity_fraction": cj["velocity_fraction"],
            "jammed_fraction": cj["jammed_fraction"],
            "density_exponents": exps,
            "prediction_rms_log": tuple(s_rms.get(p, float("nan")) for p in exps),
            "preferred_density_exponent": s_pref,
            "front_speed_left": fs_l[0],
            "front_speed_left_ci": fs_l[1],
            "front_speed_right": fs_r[0],
            "front_speed_right_ci": fs_r[1],
            "front_speed_units": "cm/s",
            "directions": directions,
        },
    )
    writer.write_group(
        "decay",
        {},
        {
            "gamma": gamma,
            "gamma_ci": gamma_ci,
            "fit_range": d_range,
            "automatic": d_auto,
            "prefactor": d_amp,
            "n": d_n,
            "fit_range_units": "s after t_jam",
        },
    )
    k = len(idx)
    writer.write_group(
        "distributions",
        {
            "edges_vx": (edges, "1 (v/v0)"),
            "edges_vy": (edges, "1 (v/v0)"),
            "times": (t[idx], "s"),
            "pair_index": (np.asarray(idx), "1"),
            "P_vx": (np.asarray(P["vx"]).reshape(k, -1), "1 (per unit v/v0)"),
            "P_vy": (np.asarray(P["vy"]).reshape(k, -1), "1 (per unit v/v0)"),
            "floor": (np.asarray(stats["floor"]), "1 (per unit v/v0)"),
            "kurtosis_vx": (np.asarray(stats["kurt_vx"]), "1"),
            "kurtosis_vy": (np.asarray(stats["kurt_vy"]), "1"),
            "exp_slope_vx": (np.asarray(stats["exp_vx"]), "1/(v/v0)"),
            "exp_slope_vy": (np.asarray(stats["exp_vy"]), "1/(v/v0)"),
            "exp_slope_vx_ci": (np.asarray(stats["exp_vx_ci"]).reshape(k, 2), "1/(v/v0)"),
            "exp_slope_vy_ci": (np.asarray(stats["exp_vy_ci"]).reshape(k, 2), "1/(v/v0)"),
            "gauss_width_vx": (np.asarray(stats["gw_vx"]), "1 (v/v0)"),
            "gauss_width_vy": (np.asarray(stats["gw_vy"]), "1 (v/v0)"),
            "exp_rms_vx": (np.asarray(stats["exprms_vx"]), "1"),
            "exp_rms_vy": (np.asarray(stats["exprms_vy"]), "1"),
            "gauss_rms_vx": (np.asarray(stats["grms_vx"]), "1"),
            "gauss_rms_vy": (np.asarray(stats["grms_vy"]), "1"),
        },
        {"v0": v0, "v0_units": "cm/s", "tail_min": cd["tail_min"], "particle_area_px": part},
    )
    writer.write_group(
        "montage",
        {
            "binary_packed": (packed, "1 (np.packbits along rows)"),
            "pair_index": (np.asarray(mon_idx), "1"),
            "time": (t[mon_idx], "s"),
        },
        {"width": int(src.shape[1]), "height": int(src.shape[0])},
    )
    writer.set_root_attrs(
        {"notes": json.dumps(notes), "n_pairs": m, "finished": _time.strftime("%Y-%m-%dT%H:%M:%S")}
    )
    _ = nan2


def _montage_pairs(t: np.ndarray, t_jam: float, panels: int) -> list[int]:
    """Pairs for the montage: half from just before contact to t_jam, half after."""
    m = t.size
    pre = np.flatnonzero(t < 0)
    first = int(pre[-1]) if pre.size else 0
    tj = t_jam if np.isfinite(t_jam) and t_jam > 0 else max(float(t[-1]) / 4, 0.0)
    n1 = max(1, panels // 2)
    want = list(np.linspace(t[first], tj, n1))
    late = t[-1]
    if panels - n1 > 0 and late > 2 * tj > 0:
        want += list(np.geomspace(2 * tj, late, panels - n1))
    out: list[int] = []
    for w in want:
        k = int(np.argmin(np.abs(t - w)))
        if k not in out:
            out.append(k)
    return sorted(out)[: max(panels, 1)] if m else []

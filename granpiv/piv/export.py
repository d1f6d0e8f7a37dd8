"""``export_fields``: the velocity fields of any video to a file (``granpiv piv``).

The same binarization (one level per video from the same sampled frames) and mass-weighted
PIV as ``analyze``, on any granular video (no collision needed), streamed pair by pair into an
.h5, .nc or .mat file (:mod:`granpiv.io.fields`).  Velocities in cm/s when the scale is known
(``px_per_cm``, the config's ``[scale]``, the video's metadata), else px/s, said in the file.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np

from granpiv.errors import InputError


def parse_frames(frames, n: int) -> tuple[int, int]:
    """``"A:B"`` (or (a, b), or None for all) -> checked ``(a, b)``, Python slice rules."""
    if frames is None:
        return 0, n
    if isinstance(frames, str):
        try:
            sa, sb = frames.split(":")
            a = int(sa) if sa.strip() else 0
            b = int(sb) if sb.strip() else n
        except ValueError:
            raise InputError(f"--frames must be A:B (frame indices), got {frames!r}") from None
    else:
        a, b = frames
    a, b = (a + n if a < 0 else a), (b + n if b < 0 else b)
    b = min(b, n)
    if not 0 <= a < b or b - a < 2:
        raise InputError(f"frame range {a}:{b} holds fewer than 2 of the video's {n} frames")
    return a, b


def export_fields(
    video,
    out: str | Path,
    *,
    config: dict,
    frames=None,
    px_per_cm: float | None = None,
    fps: float | None = None,
    jobs: int | None = None,
    invert: bool = False,
    overwrite: bool = False,
    progress=None,
    command: str = "",
    open_options: dict | None = None,
) -> dict:
    """PIV of every pair of ``video`` (frames ``A:B``) written to ``out``.

    Parameters
    ----------
    video : path, FrameSource, (T, H, W) array or pims reader
    out : path
        ``.h5``, ``.nc`` or ``.mat`` (the suffix picks the format).  An existing file is
        replaced only with ``overwrite``; it is written under a temporary name and renamed
        when complete.
    config : dict
        An analyze configuration (:func:`granpiv.pipeline.load_config`); its ``[binarize]``,
        ``[roi]``, ``[piv]``, ``[scale]`` and ``[pipeline]`` keys are used.
    frames : "A:B", optional
    px_per_cm, fps : float, optional
        Override the config's ``[scale]`` and the video's own scale and frame times.
    jobs : int, optional
        PIV threads (0 = all cores; default ``[pipeline] jobs``).
    invert : bool
        Dark particles on a bright plate (as ``[binarize] invert = true``).
    progress : callable (done, total), optional

    Returns
    -------
    dict
        ``path``, ``format``, ``pairs``, ``units`` (velocity), ``px_per_cm`` (None if unknown),
        ``level`` (the binarization level), ``grid`` (ny, nx) and the median speed of the
        windows with mass, ``median_speed``.
    """
    from granpiv.io.arrays import as_frame_source, inverted, source_scale
    from granpiv.io.fields import fields_format, fields_writer
    from granpiv.io.provenance import input_sha256, run_provenance
    from granpiv.io.safe import atomic_output, check_output
    from granpiv.piv.energy import translational_energy
    from granpiv.piv.video import iter_piv_video, video_binarization

    fmt = fields_format(out)
    is_path = isinstance(video, str | Path)
    out = check_output(out, overwrite=overwrite, inputs=[video] if is_path else [])
    src, opened = as_frame_source(video, **(open_options or {}))
    try:
        if invert or config["binarize"]["invert"]:
            src = inverted(src)
        n = len(src)
        a, b = parse_frames(frames, n)
        sc = config["scale"]
        scale, times = source_scale(
            src, px_per_cm=px_per_cm or sc["px_per_cm"], fps=fps or sc["fps"]
        )
        jobs = int(config["pipeline"]["jobs"] if jobs is None else jobs)
        if jobs < 0:
            raise InputError(f"--jobs must be 0 (all cores) or more, got {jobs}")
        cfg = {k: config[k] for k in ("piv", "binarize", "roi")}
        cfg["binarize"] = {**cfg["binarize"], "invert": False}  # inverted above already
        chunk = int(config["pipeline"]["chunk_pairs"])
        cfg["pipeline"] = {"jobs": jobs, "chunk_pairs": chunk}
        cfg["run"] = {"start": a, "stop": b}
        binarization = video_binarization(src, cfg, a, b)
        total = b - a - 1
        lu, vu = ("cm", "cm/s") if scale else ("px", "px/s")
        k_len = 1.0 / scale if scale else 1.0
        attrs = {
            **run_provenance(),
            "command": command,
            "input": str(video) if is_path else repr(src),
            "input_sha256": input_sha256(video) if is_path else "none",
            "frame_range": (a, b),
            "px_per_cm": scale if scale else float("nan"),
            "scale_known": bool(scale),
            "velocity_units": vu,
            "length_units": lu,
            "inverted": bool(getattr(src, "inverted", False)),
            "binarization_level": (
                float("nan") if binarization.level is None else binarization.level
            ),
            "config_piv": repr(cfg),
        }
        speeds: list[np.ndarray] = []
        done = 0
        if progress:
            progress(0, total)
        with atomic_output(out, overwrite=overwrite) as tmp:
            writer = None
            block: dict[str, list] = {}
            stream = iter_piv_video(src, cfg, times=times, binarization=binarization)
            with contextlib.closing(stream):
                for i, t, dt, f in stream:
                    if writer is None:
                        writer = fields_writer(
                            tmp, fmt, x=f.x * k_len, y=f.y * k_len, length_units=lu,
                            velocity_units=vu, attrs=attrs,
                        )  # fmt: skip
                    conv = k_len / dt
                    row = {
                        "u": (f.u * conv).astype(np.float32),
                        "v": (f.v * conv).astype(np.float32),
                        "mass": f.mass.astype(np.float32),
                        "weight": f.weight.astype(np.float32),
                        "valid": np.asarray(f.valid, bool),
                        "peak_ratio": f.peak_ratio.astype(np.float32),
                        "time": t,
                        "dt": dt,
                    }
                    for k, v in row.items():
                        block.setdefault(k, []).append(v)
                    ok = (f.mass > 0) & np.isfinite(row["u"])
                    speeds.append(np.hypot(row["u"], row["v"])[ok][::7])
                    done += 1
                    if len(block["time"]) == chunk or i == b - 2:
                        arrs = {k: np.asarray(v) for k, v in block.items()}
                        arrs["E_T"] = translational_energy(arrs["weight"], arrs["u"], arrs["v"])
                        writer.append(arrs)
                        block = {}
                        if progress:
                            progress(done, total)
            writer.close()
        grid = (int(f.y.size), int(f.x.size))
    finally:
        if opened:
            src.close()
    sp = np.concatenate(speeds) if speeds else np.zeros(0)
    return {
        "path": str(out),
        "format": fmt,
        "pairs": done,
        "units": vu,
        "px_per_cm": scale,
        "level": binarization.level,
        "grid": grid,
        "median_speed": float(np.median(sp)) if sp.size else math.nan,
    }

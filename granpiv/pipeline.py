"""``analyze_video``: open -> PIV stream -> feed the analysis stages -> write the results.

The run, for one video:

1. **Open and check**: the config against its settings dataclasses
   (:func:`check_config`: types and ranges, before any work), the frame range, the
   times and the scale.
2. **Contact scan** (sequential, cheap; :func:`granpiv.analysis.stages.scan_contact`):
   binarize frames from the first one and follow the two clusters until they touch.
   That frame defines t0; the frame before it gives the clusters' geometry.
3. **PIV stream** over every consecutive pair (:func:`granpiv.piv.video.start_piv_video`:
   blocks of ``[pipeline] chunk_pairs`` pairs on ``jobs`` threads, every frame binarized at
   one level for the whole range). A new run starts it before the contact scan, and hashes
   the input in a thread beside it (issue 17: start-up). Each block is appended to the
   result's ``.partial`` file, then **fed to the stages**
   (:data:`granpiv.analysis.stages.STAGES`: energy, geometry/v0, jamming, decay,
   distributions, montage), which keep what they need as the PIV goes on. The number of
   blocks in flight is bounded, so memory does not grow with the video's length.
   ``resume=True`` replays the stored pairs to the stages and continues the PIV after them.
4. **Conclude**: each stage returns a typed result that writes its own group; the file is
   moved into place only then (:mod:`granpiv.io.results`).

Everything from the stored fields on is a deterministic function of them, so
a run that was killed and resumed writes the same numbers as one that was not.
"""

from __future__ import annotations

import contextlib
import json
import math
import time as _time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.analysis.settings import SECTIONS, AnalysisSettings
from granpiv.analysis.stages import scan_contact
from granpiv.config import schema_of
from granpiv.errors import ConfigError, InputError, check_interrupted, clear_interrupt

#: the analyze configuration: section -> key -> default, derived from the settings dataclasses
#: (:data:`granpiv.analysis.settings.SECTIONS`; configs/default.toml documents each)
SCHEMA: dict[str, dict[str, Any]] = schema_of(SECTIONS)

ProgressFn = Callable[[int, int], None]

#: bumped when the same input and config would give other stored numbers (a .partial from an
#: older revision is then not resumed): 2 = one binarization level and floor per video
PIPELINE_REVISION = 2


def check_config(cfg: dict) -> dict:
    """The config checked against its settings dataclasses (types, ranges and the relations
    between keys, before any work); returns it normalised (every key present, ints given
    for floats as floats).  Raises ConfigError naming the key and its valid range."""
    out = AnalysisSettings.from_config(cfg).as_config()
    from granpiv.analysis.warnings import settings_errors  # issue 10: refuse what cannot work

    for msg in settings_errors(window=out["piv"]["window"], step=out["piv"]["step"]):
        raise ConfigError(msg)
    return out


#: configs shipped with granpiv, by name (``-c paper``): the one home of the paper's settings
PACKAGED_CONFIGS = ("paper",)


def resolve_config_path(path: str | Path) -> Path:
    """A config file's path; a bare packaged name (``"paper"``) is the file shipped in
    ``granpiv/configs/``."""
    if str(path) in PACKAGED_CONFIGS and not Path(path).is_file():
        from importlib.resources import files

        return Path(str(files("granpiv.configs") / f"{path}.toml"))
    return Path(path)


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> tuple[dict, str]:
    """The analyze configuration: defaults, a TOML file laid over them, then ``overrides``.

    Returns ``(config, text)`` where ``text`` is the TOML given (stored in the result).
    """
    from granpiv.config import deep_update, read_toml

    data, text = ({}, "") if path is None else read_toml(resolve_config_path(path))
    cfg = check_config(deep_update(data, overrides))
    from granpiv.piv.video import binarize_options

    binarize_options(cfg)  # the threshold and the ROI's shape are checked here, before any work
    return cfg, text


def _binarizer(opts: dict, level: float | None):
    """frame -> binary frame, at the video's level (as the PIV sees the frames): the PIV's
    kernels where the options allow (:func:`granpiv.piv.prepare.binary_frame`, the same
    pixels), else :func:`granpiv.image.binarize`."""
    from granpiv.image import binarize

    if level is None:
        return lambda frame: binarize(frame, **opts)
    from granpiv.piv.prepare import binary_frame

    opts = {**opts, "method": "fixed", "threshold": level}

    def fn(frame):
        fast = binary_frame(frame, level, opts)
        return fast if fast is not None else binarize(frame, **opts)

    return fn


# --------------------------------------------------------------------------- the run


def _checked_fps(video, src, fps, cfg) -> float | None:
    """The frame rate that sets the frame times (``--fps``, then ``[scale] fps``), or None for
    the frames' own timestamps; refuses an unknown or non-positive rate."""
    from granpiv.io.base import NO_RATE

    fps_eff = fps if fps is not None else (cfg["scale"]["fps"] or None)
    if fps_eff is None and (getattr(src, "meta", None) or {}).get("time_source") == NO_RATE:
        raise InputError(
            f"{video}: the frame rate is unknown: give --fps, set [scale] fps in the config, "
            "or put fps = ... in a granpiv.toml beside the frames"
        )
    if fps_eff is not None and not (math.isfinite(fps_eff) and fps_eff > 0):
        raise InputError(f"fps must be a positive number, got {fps_eff}")
    return fps_eff


def _fingerprint(src, path, frames, scale, fps_eff, cfg) -> str:
    """What a ``--resume`` must match: input, range, scale, rate, the settings that shape the
    stored numbers ([pipeline] jobs does not), the pipeline revision, the frames' shape."""
    return json.dumps(
        {
            "input": str(Path(path).resolve()) if path else repr(src),
            "frames": list(frames),
            "px_per_cm": scale,
            "fps": fps_eff,
            "config": {k: v for k, v in cfg.items() if k != "pipeline"},
            "chunk_pairs": cfg["pipeline"]["chunk_pairs"],
            "method": PIPELINE_REVISION,
            "n": len(src),
            "shape": list(src.shape),
        },
        sort_keys=True,
        default=str,
    )


def _content_hash(src, path, provenance) -> str | None:
    """SHA-256 of the input file or image folder (None for frames in memory); a campaign's
    own hash (``provenance["input_sha256"]``) is taken as is."""
    from granpiv.io.provenance import input_sha256

    if (provenance or {}).get("input_sha256"):
        return str(provenance["input_sha256"])
    src_file = getattr(src, "path", None) if path is None else path
    files = getattr(getattr(src, "parent", src), "files", None)  # through --invert
    if isinstance(src_file, str | Path) and (Path(src_file).is_file() or files):
        return input_sha256(src_file, files=files if not Path(src_file).is_file() else None)
    return None


def _provenance(src, writer, extra, content, binarization) -> dict:
    """Provenance root attributes (issue 13): software, host, input hash, resumed pairs,
    binarization level and floor, camera, UTC start."""
    from granpiv.io.provenance import run_provenance

    prov = {**run_provenance(), **(extra or {})}
    if content is not None:
        prov["input_sha256"] = content
    meta = getattr(src, "meta", {}) or {}
    prov.update(
        pipeline_revision=PIPELINE_REVISION,
        resumed_from_pairs=writer.resumed_from,
        binarize_level=binarization.level,
        binarize_floor=binarization.floor,
        camera_model=meta.get("camera"),
        camera_serial=meta.get("serial"),
        exposure_s=meta.get("exposure_s"),
        trigger_time=meta.get("trigger_time"),
    )
    return prov


def _frames_attrs(src, a: int, b: int, fps) -> dict:
    """The attributes of ``/frames``: the video's size, the range analysed, fps, bit depth."""
    h, w = src.shape
    return {
        "width": w,
        "height": h,
        "count": b - a,
        "first": a,
        "fps": float(fps or getattr(src, "fps", float("nan"))),
        "bit_depth": int(getattr(src, "bit_depth", 0)),
    }


def _frame_times(src, a: int, b: int, fps) -> tuple[np.ndarray, np.ndarray]:
    """``(times of frames a:b, times of every frame)`` in s: the frames' own timestamps, or
    ``index / fps`` when a frame rate is given."""
    n = len(src)
    if fps is not None:  # checked by _checked_fps
        times = np.arange(n, dtype=np.float64) / float(fps)
    else:
        times = np.asarray(src.times, dtype=np.float64)
    times = times[a:b]
    full_times = np.array(src.times, dtype=np.float64)
    full_times[a:b] = times
    return times, full_times


def _capped_jobs(jobs, notes: list[str]) -> int:
    """PIV threads: 0 = all cores; more than the machine's cores is capped, with a note."""
    import os

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0:
        raise InputError(f"--jobs must be 0 (all cores) or a whole number >= 1, got {jobs!r}")
    cores = os.cpu_count() or 1
    if jobs > cores:
        notes.append(f"--jobs {jobs} capped to {cores}, the cores of this machine")
        jobs = cores
    return jobs


#: bytes per window and pair held while a block is in flight (u, v, mass, weight, peak_ratio
#: float32, valid, and the float64 velocities of the block being stored)
_FIELD_BYTES = 40
#: bytes per frame pixel held by one PIV thread (two prepared frames: binary, soft, smooth,
#: integral image, coarse copy and scratch buffers)
_FRAME_BYTES = 64
#: refuse a run whose estimate exceeds this share of the memory available now
MEMORY_SHARE = 0.8


def _available_memory() -> int:
    """Bytes of memory available to a new allocation now (psutil, else the free pages)."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except ImportError:  # psutil is not a dependency: a plain `pip install .` lacks it
        import os

        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def _check_memory(shape: tuple[int, int], cfg: dict, jobs: int) -> None:
    """Refuse, before any work, a run whose blocks in flight would not fit in memory."""
    import os

    from granpiv.piv.grid import make_grid

    grid = make_grid(shape, cfg["piv"]["window"], cfg["piv"]["step"])
    windows = grid.r0.size * grid.c0.size
    threads = jobs or min(os.cpu_count() or 1, 8)
    chunk = cfg["pipeline"]["chunk_pairs"]
    frames = threads * _FRAME_BYTES * shape[0] * shape[1]
    need = (threads + 2) * chunk * windows * _FIELD_BYTES + frames
    have = _available_memory()
    if need > MEMORY_SHARE * have:
        raise InputError(
            f"the PIV would need about {need / 1e9:.1f} GB of memory ({threads} threads x "
            f"{chunk} pairs x {windows} windows of {cfg['piv']['window']} px every "
            f"{cfg['piv']['step']} px, frames {shape[1]} x {shape[0]} px) but "
            f"{have / 1e9:.1f} GB are available: lower [pipeline] chunk_pairs or --jobs, "
            "or enlarge [piv] step"
        )


def _check_contrast(video, src, a: int, b: int, cfg: dict) -> None:
    """Refuse frames ``a:b`` when every sampled frame is one uniform grey (a blank, saturated
    or capped-lens video): nothing can be binarized, and "no white pixels" would misname an
    all-white video.  Samples the ``[binarize] level_frames`` frames the level is taken from."""
    from granpiv.image.background import sample_indices

    for i in sample_indices(b - a, cfg["binarize"]["level_frames"]) + a:
        frame = np.asarray(src.read(int(i)))
        if frame.size and frame.max() != frame.min():
            return
    raise InputError(
        f"{video}: every sampled frame of {a}:{b} is uniform (all pixels {frame.flat[0]}): "
        "a blank or saturated video has no particles to measure"
    )


def _feeder(stages: list):
    """block -> every stage's ``add_pairs``, in order."""

    def feed(block) -> None:
        for stage in stages:
            stage.add_pairs(block)

    return feed


def _parse_frames(frames, n: int) -> tuple[int, int]:
    """``--frames A:B`` as ``granpiv piv`` reads it (:func:`granpiv.piv.export.parse_frames`),
    and at least 3 frames."""
    from granpiv.piv.export import parse_frames

    a, b = parse_frames(frames, n)
    if b - a < 3:
        raise InputError(f"frame range {a}:{b} has fewer than 3 frames")
    return a, b


#: image scales a camera can have, px/cm: a 1 m field on 1000 px is 10, a microscope 1e4;
#: values beyond are typos (a scale in px/m, or cm/px) and overflow the velocity units
SCALE_RANGE = (1e-3, 1e5)


def given_scale(px_per_cm, cfg, meta) -> float | None:
    """The image scale, px/cm: ``--px-per-cm``, else ``[scale] px_per_cm``, else the video's
    metadata, checked (positive, within :data:`SCALE_RANGE`); None when none is given."""
    for value, where in (
        (px_per_cm, "--px-per-cm"),
        (cfg["scale"]["px_per_cm"] or None, "config scale.px_per_cm"),
        (meta.get("px_per_cm") if meta else None, "the video's metadata"),
    ):
        if value is not None:
            v = float(value)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"px_per_cm from {where} must be a positive number, got {value}")
            if not SCALE_RANGE[0] <= v <= SCALE_RANGE[1]:
                raise InputError(
                    f"px_per_cm from {where} is {value}: outside [{SCALE_RANGE[0]:g}, "
                    f"{SCALE_RANGE[1]:g}] px/cm, not a camera's scale (the paper: 12.5)"
                )
            return v
    return None


def _resolve_scale(px_per_cm, cfg, meta) -> float:
    v = given_scale(px_per_cm, cfg, meta)
    if v is not None:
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
    overwrite: bool = True,
    provenance: dict | None = None,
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
    overwrite : bool
        May an existing ``out`` be replaced (the CLI's ``--overwrite``; the output may never
        be the input or inside an input folder).  A second run writing the same ``out`` is
        refused at once; ``resume`` refuses a ``.partial`` made from an input whose content
        (SHA-256) has changed.
    provenance : dict, optional
        Extra root attributes (a campaign's label and key; ``input_sha256`` when the caller
        has hashed the input already).  The provenance below is always stored.

    Returns
    -------
    dict
        The summary (see :func:`granpiv.analysis.results.summary`).
    """
    import os

    from granpiv.analysis.results import summary
    from granpiv.config import merge
    from granpiv.io.arrays import InvertedFrames, as_frame_source
    from granpiv.io.provenance import in_background, utc_now
    from granpiv.io.results import PENDING, ResultWriter, partial_path
    from granpiv.io.safe import check_output, output_lock

    # a partial config (any subset of the sections and keys) takes the defaults for the rest
    cfg = check_config(merge(SCHEMA, config or {}))
    from granpiv.piv.video import binarize_options

    binarize_options(cfg)
    open_options = dict(open_options or {})
    in_path = video if isinstance(video, str | os.PathLike) else None
    check_output(out, overwrite=overwrite, inputs=[in_path], what="result")
    with output_lock(out):  # a second run on the same output is refused before any work
        pass
    src, opened = as_frame_source(video, **open_options)
    path = str(video) if opened else None
    if cfg["binarize"]["invert"]:  # dark particles on a bright plate
        src = InvertedFrames(src, owns_parent=opened)
    stack = contextlib.ExitStack()  # the PIV threads started early stop before the source closes
    try:
        n = len(src)
        if n == 0:
            raise InputError(f"{video}: no frames")
        a, b = _parse_frames(frames, n)
        fps_eff = _checked_fps(video, src, fps, cfg)
        times, full_times = _frame_times(src, a, b, fps_eff)
        scale = _resolve_scale(px_per_cm, cfg, getattr(src, "meta", {}) or {})
        notes: list[str] = []
        jobs = _capped_jobs(cfg["pipeline"]["jobs"] if jobs is None else jobs, notes)
        _check_memory(tuple(src.shape[:2]), cfg, jobs)
        _check_contrast(video, src, a, b, cfg)
        # issue 17: the input's hash runs beside all that follows (GIL-free per 64 MB)
        content_hash = in_background(_content_hash, src, path, provenance)

        from granpiv.piv.video import video_binarization
        from granpiv.progress import stage  # issue 10: progress of every stage

        stage(progress, "binarization level")
        binarization = video_binarization(src, cfg, a, b)
        # issue 17: a new run's PIV starts now (a resumed one needs its stored pairs first)
        fresh = not (resume and partial_path(out).exists())
        run = (src, cfg, a, b, full_times, jobs, binarization)
        early = stack.enter_context(_started(*run)) if fresh else None
        stage(progress, "contact scan")
        binarize_fn = _binarizer(binarization.options, binarization.level)
        settings = AnalysisSettings.from_config(cfg)
        frames = src if early is None else early  # reads beside the PIV threads
        contact = _checked_contact(frames, a, b, cfg, settings, scale, binarize_fn)
        # a resumed run checks its input first; a new one stores the hash once it is done
        content = None if fresh else content_hash.result()
        writer = ResultWriter(
            out,
            fingerprint=_fingerprint(src, path, (a, b), scale, fps_eff, cfg),
            resume=resume,
            input_sha256=PENDING if fresh else content,
            overwrite=overwrite,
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
            writer.set_root_attrs(_provenance(src, writer, provenance, content, binarization))
            writer.write_frames(times, _frames_attrs(src, a, b, fps_eff))
            ctx, stages = _stages(
                src, writer, first=a, times=times, contact=contact, px_per_cm=scale,
                settings=settings, binarize=binarize_fn, notes=notes,
            )  # fmt: skip
            feed = _feeder(stages)
            if fresh:  # stored with the first block appended after it is done
                writer.hash_later(content_hash)
            stage(progress, "PIV", total=b - a - 1, unit="pairs")
            piv = (cfg, jobs, binarization, early)
            _run_piv(src, writer, a, b, full_times, scale, piv, progress, feed)
            if fresh:
                writer.set_input_sha256(content_hash.result())
            stage(progress, "energy, jamming, decay, distributions")
            _conclude_stages(ctx, stages, writer)
            writer.set_root_attrs({"finished_utc": utc_now()})  # provenance
            check_interrupted()  # a Ctrl-C that Python lost is still one: nothing published
        except KeyboardInterrupt:
            raise _interrupted(writer, b - a - 1) from None
        except BaseException:
            writer.close()
            raise
        final = writer.finalize()
    finally:
        stack.close()
        if path is not None:
            src.close()
    from granpiv.io.results import open_result

    with open_result(final) as f:
        return summary(f)


def _interrupted(writer, total: int):
    """The :class:`~granpiv.errors.Interrupted` of a run stopped by Ctrl-C, its writer closed
    (the input's hash stored first if it is done: else a --resume starts over)."""
    from granpiv.errors import Interrupted
    from granpiv.io.results import partial_path

    clear_interrupt()  # delivered: the clean-up's writes must not raise it again
    done = writer.pairs_done if writer.file is not None else 0
    if done:
        writer.take_hash()
    writer.close()
    return Interrupted(
        f"{done} of {total} pairs kept in {partial_path(writer.out)}; "
        "rerun with --resume to continue"
    )


def _checked_contact(frames, a, b, cfg, settings, scale, binarize_fn):
    """:func:`~granpiv.analysis.stages.scan_contact` of frames ``a:b``; refuses windows too
    small for the grains it measured (issue 10)."""
    from granpiv.analysis.warnings import settings_errors

    contact = scan_contact(frames, a, b, settings=settings, px_per_cm=scale, binarize=binarize_fn)
    diameter = 2.0 * float(contact.particle_radius_px)
    window, step = cfg["piv"]["window"], cfg["piv"]["step"]
    for msg in settings_errors(window=window, step=step, particle_diameter_px=diameter):
        raise ConfigError(msg)
    return contact


def _run_piv(src, writer, a, b, times, scale, piv, progress, feed):
    """PIV of the pairs (i, i + 1), a <= i < b - 1, appended to ``writer`` in blocks, each
    block then fed to the stages (``feed``).

    ``times`` (s) holds every frame of the source (those of ``a:b`` used).  Blocks are
    ``[pipeline] chunk_pairs`` pairs counted from ``a``; a resumed run first replays the
    stored pairs to the stages, then starts at the first block not stored, with the level
    and chunking of the whole range, so it repeats the uninterrupted run's numbers.
    ``piv`` is ``(config, jobs, binarization, stream)``: the stream started before the contact
    scan (from the first pair), or None.
    """
    from granpiv.io.results import PIV_DATASETS
    from granpiv.piv import translational_energy

    total = b - a - 1
    done = writer.pairs_done
    cfg, jobs, binarization, early = piv
    chunk = int(cfg["pipeline"]["chunk_pairs"])
    if done % chunk and done < total:
        raise InputError(
            f"{writer.tmp}: {done} pairs stored, not a whole number of {chunk}-pair blocks"
        )
    _replay_stored(writer, done, chunk, feed)
    if progress:
        progress(done, total)
    if done >= total:
        return

    grid: dict = {}

    def store(s: int, fields: list) -> None:
        check_interrupted()
        e = s + len(fields)
        if "piv" not in writer.file:
            writer.init_piv(fields[0].x / scale, fields[0].y / scale)
        t_a, t_b = times[a + s : a + e], times[a + s + 1 : a + e + 1]
        dt = t_b - t_a
        conv = (1.0 / (scale * dt))[:, None, None]
        arrays = {
            "u": np.stack([f.u for f in fields]) * conv,
            "v": np.stack([f.v for f in fields]) * conv,
            "mass": np.stack([f.mass for f in fields]),
            "weight": np.stack([f.weight for f in fields]),
            "valid": np.stack([f.valid for f in fields]),
            "peak_ratio": np.stack([f.peak_ratio for f in fields]),
            "time": 0.5 * (t_a + t_b),
            "dt": dt,
        }
        arrays["E_T"] = translational_energy(arrays["weight"], arrays["u"], arrays["v"])
        for k in ("u", "v"):  # as stored, once for the writer and the stages (float32)
            arrays[k] = arrays[k].astype(PIV_DATASETS[k][0])
        writer.append_pairs(arrays)
        if not grid:  # the window centres, cm, as stored (read once)
            grid.update(x=writer.file["piv"]["x"][:], y=writer.file["piv"]["y"][:])
        feed(_block(s, arrays, **grid))
        if progress:
            progress(writer.pairs_done, total)

    if early is not None and done:  # a .partial appeared since: resume it (the check above)
        early.close()
        early = None
    stream = early or _start_stream(src, cfg, a, b, times, jobs, done, binarization)
    block: list = []
    first = done
    with contextlib.closing(stream):  # its threads stop even if storing fails
        for i, _, _, field in stream:
            block.append(field)
            if len(block) == chunk or i == b - 2:
                store(first, block)
                first += len(block)
                block = []


def _start_stream(src, cfg, a, b, times, jobs, skip, binarization):
    """The PIV of frames ``a:b`` after the first ``skip`` pairs, started on ``jobs`` threads
    (:func:`granpiv.piv.video.start_piv_video`; warm start, the video's one level)."""
    from granpiv.piv.video import start_piv_video

    piv_cfg = {
        "piv": cfg["piv"],
        "binarize": cfg["binarize"],
        "roi": cfg["roi"],
        "pipeline": {"jobs": jobs, "chunk_pairs": cfg["pipeline"]["chunk_pairs"]},
        "run": {"start": a, "stop": b, "warm_start": True},
    }
    return start_piv_video(src, piv_cfg, times=times, skip_pairs=skip, binarization=binarization)


@contextlib.contextmanager
def _started(src, cfg, a, b, times, jobs, binarization):
    """The PIV stream of frames ``a:b`` from the first pair (:func:`_start_stream`), stopped
    on leaving.  The contact scan runs while the threads load numba's kernels (~1 s): it
    used to wait for their first pair, but then the result file was made only after it, and
    the threads, their blocks in flight done, stood idle (issue 17: the film)."""
    stream = _start_stream(src, cfg, a, b, times, jobs, 0, binarization)
    with contextlib.closing(stream):
        yield stream


def _block(start: int, arrays: dict, *, x: np.ndarray, y: np.ndarray):
    """The stages' view of pairs just stored: the fields as stored (float32)."""
    from granpiv.analysis.stages import PairBlock
    from granpiv.io.results import PIV_DATASETS

    stored = {k: np.asarray(arrays[k], dtype=PIV_DATASETS[k][0]) for k in ("u", "v", "weight")}
    return PairBlock(start, arrays["time"], arrays["E_T"], x=x, y=y, **stored)


def _replay_stored(writer, done: int, chunk: int, feed) -> None:
    """Feed the pairs stored by an interrupted run to the stages, block by block."""
    from granpiv.analysis.stages import PairBlock

    if done == 0:
        return
    g = writer.file["piv"]
    x, y = g["x"][:], g["y"][:]
    for s in range(0, done, chunk):
        e = min(s + chunk, done)
        arrays = {k: g[k][s:e] for k in ("time", "E_T", "u", "v", "weight")}
        feed(PairBlock(s, x=x, y=y, **arrays))


def _stages(src, writer, *, first, times, contact, px_per_cm, settings, binarize, notes):
    """``(context, stages)``: the run's :class:`~granpiv.analysis.stages.RunContext` and the
    registered stages (:data:`granpiv.analysis.stages.STAGES`), each a new instance, prepared."""
    from granpiv.analysis import stages as registry
    from granpiv.analysis.stages import RunContext

    def read_pairs(lo: int, hi: int, names) -> dict:
        g = writer.file["piv"]
        return {k: g[k][lo:hi] for k in names}

    ctx = RunContext(
        source=src,
        first=first,
        times=times,
        t0=float(times[contact.frame - first]),
        t0_frame=contact.frame,
        contact=contact,
        px_per_cm=px_per_cm,
        settings=settings,
        binarize=binarize,
        read_pairs=read_pairs,
        notes=notes,
    )
    stages = [cls() for cls in registry.STAGES]
    for stage in stages:
        stage.prepare(ctx)
    return ctx, stages


def _conclude_stages(ctx, stages: list, writer) -> None:
    """Conclude every stage in order and write its group; then the root attributes."""
    for stage in stages:
        result = stage.conclude()
        ctx.results[stage.name] = result
        if result is not None:
            result.write(writer)
    writer.set_root_attrs(
        {
            "notes": json.dumps(ctx.notes),
            "n_pairs": ctx.n_pairs,
            "finished": _time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
    )
    # warnings (issue 10): what these numbers cannot support, stored as a JSON list
    writer.set_root_attrs({"warnings": json.dumps(_warnings(ctx))})


def _warnings(ctx) -> list[str]:
    """:func:`granpiv.analysis.warnings.analysis_warnings` of a concluded run."""
    from granpiv.analysis.stages.distributions import DEFAULT_TIMES
    from granpiv.analysis.warnings import analysis_warnings

    r = ctx.results
    jm, dc, di = r.get("jamming"), r.get("decay"), r.get("distributions")
    t = ctx.t
    dt = float(np.median(np.diff(ctx.times))) if ctx.times.size > 1 else float("nan")
    kw: dict = {"pair_times": t, "dt": dt}
    if jm is not None:
        kw.update(
            sigma_exponent=jm.exponent,
            sigma_exponent_ci=jm.exponent_ci,
            front_speeds={
                "front speed left": (jm.front_speed_left, jm.front_speed_left_ci),
                "front speed right": (jm.front_speed_right, jm.front_speed_right_ci),
            },
        )
    if dc is not None:
        kw.update(gamma=dc.gamma, gamma_ci=dc.gamma_ci, decay_fit_range=dc.fit_range, decay_n=dc.n)
    if di is not None:
        wanted = [float(v) for v in ctx.settings.distributions.times] or list(DEFAULT_TIMES)
        kw.update(
            requested_times=wanted,
            tail_times=di.times,
            tail_slopes={"vx": di.exp_slope_vx, "vy": di.exp_slope_vy},
            tail_kurtosis={"vx": di.kurtosis_vx, "vy": di.kurtosis_vy},
            kurtosis_support={"vx": di.kurtosis_vx_windows, "vy": di.kurtosis_vy_windows},
        )
    return analysis_warnings(**kw)

"""Render an MD trajectory into a video file plus its ground truth, streaming in chunks.

Formats: ``cine`` (Phantom .cine with per-frame timestamps, through granpiv.io's cine writer),
``png`` / ``tiff`` (a folder of ``frame_000000.png`` … with a ``granpiv.toml`` holding ``fps``
and ``px_per_cm``, which the image-sequence reader picks up) and ``hdf5`` (a frame stack, see
granpiv.io.truth).  Memory stays bounded: ``chunk`` frames are rendered, written and dropped at a
time, and trajectory arrays are only sliced (an h5py dataset or a memmap is never loaded whole).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time as _time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from granpiv.errors import InputError
from granpiv.io.truth import TRUTH_FIELDS
from granpiv.synth.camera import Camera, md_scale
from granpiv.synth.realism import get_realism
from granpiv.synth.render import Renderer
from granpiv.synth.truth import frame_truth, integrate_angles

FORMATS = ("cine", "png", "tiff", "hdf5")
METADATA_FILE = "granpiv.toml"
#: Relative tolerance on the spacing of snapshot times against 1 / fps.
FRAME_SPACING_RTOL = 1e-6


@dataclasses.dataclass
class VideoResult:
    """What :func:`make_video` wrote."""

    path: Path
    fmt: str
    n_frames: int
    shape: tuple[int, int]
    truth_path: Path | None
    seconds: float


def infer_format(out_path) -> str:
    """Format from the name: ``.cine``, ``.h5``/``.hdf5``, else a folder of PNG images."""
    s = Path(out_path).suffix.lower()
    if s == ".cine":
        return "cine"
    if s in (".h5", ".hdf5"):
        return "hdf5"
    if s in (".tif", ".tiff"):
        return "tiff"
    return "png"


def _slice(traj, a: int, b: int):
    omega = getattr(traj, "omega", None)
    return SimpleNamespace(
        time=np.asarray(traj.time[a:b]),
        positions=np.asarray(traj.positions[a:b]),
        velocities=np.asarray(traj.velocities[a:b]),
        omega=None if omega is None else np.asarray(omega[a:b]),
    )


def _check_spacing(t_s: np.ndarray, fps: float) -> None:
    if t_s.size < 2:
        return
    steps = np.diff(t_s) * fps
    if np.max(np.abs(steps - 1.0)) > FRAME_SPACING_RTOL:
        raise InputError(
            f"trajectory snapshots are {np.median(np.diff(t_s)):.6g} s apart but the camera "
            f"takes a frame every {1 / fps:.6g} s; simulate with "
            "snapshot_times=camera.md_snapshot_times(n_frames, units)"
        )


def _relative(path: Path, start: Path) -> str:
    try:
        return os.path.relpath(path, start)
    except ValueError:  # another drive (Windows)
        return str(path)


def _toml_text(camera: Camera, n_frames: int) -> str:
    # the keys granpiv.io.sequence reads: fps, px_per_cm, bit_depth, description
    desc = f"synthetic video from granpiv.synth: {n_frames} frames rendered from an MD run"
    return (
        "# frame rate and scale of these images (read by granpiv's image-sequence reader)\n"
        f"fps = {float(camera.fps)!r}\n"
        f"px_per_cm = {float(camera.px_per_cm)!r}\n"
        f"bit_depth = {int(camera.bit_depth)}\n"
        f"description = {json.dumps(desc)}\n"
    )


class _ImageSink:
    def __init__(self, folder: Path, fmt: str, camera: Camera, n_frames: int, overwrite: bool):
        self.folder = folder
        self.ext = ".png" if fmt == "png" else ".tif"
        self.width = max(6, len(str(n_frames - 1)))
        if folder.exists() and not folder.is_dir():
            raise InputError(f"{folder} exists and is not a folder")
        folder.mkdir(parents=True, exist_ok=True)
        old = sorted(folder.glob("frame_*" + self.ext))
        if old and not overwrite:
            raise InputError(f"{folder} already holds {len(old)} frames (use overwrite=True)")
        for p in old:
            p.unlink()
        self.camera = camera
        self.k = 0

    def append(self, frames: np.ndarray, times: np.ndarray) -> None:
        import cv2

        for fr in frames:
            p = self.folder / f"frame_{self.k:0{self.width}d}{self.ext}"
            if not cv2.imwrite(str(p), fr):
                raise InputError(f"cannot write {p}")
            self.k += 1

    def close(self, ok: bool = True) -> None:
        if ok:
            (self.folder / METADATA_FILE).write_text(_toml_text(self.camera, self.k))
        else:  # a failed run leaves no partial sequence behind
            for p in self.folder.glob("frame_*" + self.ext):
                p.unlink()


class _StackSink:
    def __init__(self, path: Path, camera: Camera):
        from granpiv.io.truth import FrameStackWriter

        self.w = FrameStackWriter(
            path, camera.shape, camera.dtype, camera.fps, camera.bit_depth, camera.px_per_cm
        )

    def append(self, frames, times) -> None:
        self.w.append(frames, times)

    def close(self, ok: bool = True) -> None:
        self.w.close(ok)


class _CineSink:
    def __init__(self, path: Path, camera: Camera, n_frames: int):
        from granpiv.io.cine_writer import CineWriter

        bits = int(camera.bit_depth)
        if path.is_dir():
            raise InputError(f"{path} is a folder, expected a .cine file name")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.w = CineWriter(
            path,
            camera.width,
            camera.height,
            bit_depth=8 if bits == 8 else 16,
            real_bpp=bits,
            fps=float(camera.fps),
            frame_count=None if n_frames is None else int(n_frames),
            exposure_s=min(float(camera.exposure_s), 1.0 / camera.fps),
            camera_model="granpiv synthetic (granpiv.synth)",
            description="synthetic video rendered from an MD trajectory by granpiv.synth",
        )

    def append(self, frames, times) -> None:
        for fr, t in zip(frames, times, strict=True):
            self.w.append(fr, time=float(t))

    def close(self, ok: bool = True) -> None:
        if ok:
            self.w.close()
        else:
            self.w.__exit__(InputError, None, None)


class SyntheticVideo:
    """Streaming writer of a synthetic video and its truth: append snapshots, then close.

    Use it directly to stream a long MD run (``simulate(..., on_snapshot=video.add_snapshot,
    keep_snapshots=False)``), or through :func:`make_video` for a trajectory in memory.
    Parameters are those of :func:`make_video`, plus ``n_particles`` and ``n_frames`` (the
    frame count if known: .cine files then get exact block sizes).
    """

    def __init__(
        self,
        camera: Camera,
        out_path,
        n_particles: int,
        *,
        n_frames: int | None = None,
        fmt: str | None = None,
        realism=None,
        truth_path=None,
        units=None,
        seed: int = 0,
        chunk: int = 32,
        overwrite: bool = False,
        progress: Callable[[int, int | None], None] | None = None,
        truth_attrs: dict | None = None,
    ):
        self._t0 = _time.perf_counter()
        fmt = infer_format(out_path) if fmt is None else str(fmt).lower()
        fmt = "tiff" if fmt == "tif" else fmt
        if fmt not in FORMATS:
            raise InputError(f"unknown video format '{fmt}' (choose from {', '.join(FORMATS)})")
        if not isinstance(camera, Camera):
            raise InputError(f"camera must be a granpiv.synth.Camera, got {type(camera).__name__}")
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise InputError(f"chunk must be a positive whole number, got {chunk!r}")
        if n_frames is not None and (not isinstance(n_frames, int) or n_frames < 1):
            raise InputError(f"n_frames must be a positive whole number, got {n_frames!r}")
        self.camera = camera
        self.fmt = fmt
        self.path = Path(out_path)
        self.truth_path = None if truth_path is None else Path(truth_path)
        self.n_particles = int(n_particles)
        self.n_frames = n_frames
        self.chunk = chunk
        self.progress = progress
        self.realism = get_realism(realism)
        self.units = md_scale(units)
        self.renderer = Renderer(
            camera.shape, camera.radius_px, self.n_particles, realism=self.realism, seed=seed
        )
        self.count = 0
        self._last_t = None  # (time_md, omega, angle) of the last frame written
        self._buffer: list = []
        meta = {
            "camera": dataclasses.asdict(camera),
            "realism": dataclasses.asdict(self.realism),
            "seed": int(seed),
            "sigma_cm": self.units.sigma_cm,
            "c_cm_per_s": self.units.c_cm_per_s,
        }
        if fmt == "cine":
            self._sink = _CineSink(self.path, camera, n_frames)
        elif fmt == "hdf5":
            self._sink = _StackSink(self.path, camera)
        else:
            self._sink = _ImageSink(self.path, fmt, camera, n_frames or 1, overwrite)
        self._truth = None
        try:
            if self.truth_path is not None:
                from granpiv.io.truth import TruthWriter

                self._truth = TruthWriter(
                    self.truth_path,
                    self.n_particles,
                    {
                        "radius_px": camera.radius_px,
                        "mass_px": math.pi * camera.radius_px**2,
                        "px_per_cm": camera.px_per_cm,
                        "fps": camera.fps,
                        "sigma_cm": self.units.sigma_cm,
                        "c_cm_per_s": self.units.c_cm_per_s,
                        "video": _relative(self.path, self.truth_path.parent),
                        "video_format": fmt,
                        "synth": json.dumps(meta),
                        **(truth_attrs or {}),
                    },
                )
        except BaseException:
            self._sink.close(False)
            raise
        self._closed = False

    def append(self, time_md, positions, velocities, omega=None) -> None:
        """Render and write k snapshots.

        ``time_md`` (k,) in σ/c, ``positions`` (k, N, 2) in σ, ``velocities`` (k, N, 2) in c,
        ``omega`` (k, N) in c/σ (None: no rotation).
        """
        if self._closed:
            raise InputError("the synthetic video is closed")
        t = np.atleast_1d(np.asarray(time_md, dtype=np.float64))
        k = t.shape[0]
        n = self.n_particles
        om = np.zeros((k, n)) if omega is None else np.asarray(omega, dtype=np.float64)
        if om.shape != (k, n):
            raise InputError(f"omega has shape {om.shape}, expected {(k, n)}")
        prev = [] if self._last_t is None else [self._last_t[0]]
        _check_spacing(np.concatenate([prev, t]) * self.units.time_s, self.camera.fps)
        if self.n_frames is not None and self.count + k > self.n_frames:
            raise InputError(f"more than the announced {self.n_frames} frames appended")
        chunk = SimpleNamespace(time=t, positions=positions, velocities=velocities, omega=om)
        tr = frame_truth(chunk, self.camera, units=self.units, frame_offset=self.count)
        if self._last_t is None:
            tr.angle = integrate_angles(t, om)
        else:
            t_prev, om_prev, a_prev = self._last_t
            ang = integrate_angles(np.concatenate([[t_prev], t]), np.vstack([om_prev[None], om]))
            tr.angle = ang[1:] + a_prev
        frames = np.empty((k, *self.camera.shape), dtype=self.camera.dtype)
        for j in range(k):
            img = self.renderer.render(
                tr.positions_px[j], angles=tr.angle[j], frame_index=self.count + j
            )
            frames[j] = self.camera.to_counts(img)
        self._sink.append(frames, tr.time)
        if self._truth is not None:
            self._truth.append(**{name: getattr(tr, name) for name in TRUTH_FIELDS})
        self.count += k
        self._last_t = (float(t[-1]), om[-1].copy(), tr.angle[-1].copy())
        if self.progress is not None:
            self.progress(self.count, self.n_frames)

    def add_snapshot(self, snap) -> None:
        """Buffer one ``granpiv.md.Snapshot`` (an ``on_snapshot`` callback); writes by chunks."""
        self._buffer.append(snap)
        if len(self._buffer) >= self.chunk:
            self._flush()

    def _flush(self) -> None:
        if not self._buffer:
            return
        b, self._buffer = self._buffer, []
        self.append(
            np.array([s.time for s in b]),
            np.stack([s.positions for s in b]),
            np.stack([s.velocities for s in b]),
            np.stack([s.omega for s in b]),
        )

    def close(self, ok: bool = True) -> VideoResult:
        """Finish the files (on ``ok=False``, remove them); return what was written."""
        if not self._closed:
            try:
                if ok:
                    self._flush()
                    if self.count == 0:
                        raise InputError("no frames were appended to the synthetic video")
                    if self.n_frames is not None and self.count != self.n_frames:
                        raise InputError(
                            f"{self.count} frames appended but {self.n_frames} announced"
                        )
            except BaseException:
                ok = False
                raise
            finally:
                self._closed = True
                self._sink.close(ok)
                if self._truth is not None:
                    self._truth.close(ok)
        return VideoResult(
            path=self.path,
            fmt=self.fmt,
            n_frames=self.count,
            shape=self.camera.shape,
            truth_path=self.truth_path,
            seconds=_time.perf_counter() - self._t0,
        )

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(ok=exc_type is None)


def make_video(
    traj,
    camera: Camera,
    out_path,
    fmt: str | None = None,
    realism=None,
    truth_path=None,
    *,
    units=None,
    seed: int = 0,
    chunk: int = 32,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    truth_attrs: dict | None = None,
) -> VideoResult:
    """Render a trajectory into a video (and its ground truth), streaming in chunks.

    Parameters
    ----------
    traj : Trajectory-like
        ``time`` (T,) in σ/c, ``positions`` (T, N, 2) in σ, ``velocities`` (T, N, 2) in c,
        ``omega`` (T, N) in rad per σ/c (or None).  Snapshot k becomes frame k: the snapshots
        must be the camera's frame times, 1/fps apart (``camera.md_snapshot_times``).
    camera : Camera
        Image size, scale, placement of the box, fps and bit depth.
    out_path : path-like
        ``.cine`` file, ``.h5`` file, or a folder for an image sequence.
    fmt : {"cine", "png", "tiff", "hdf5"}, optional
        Default: from ``out_path`` (:func:`infer_format`).
    realism : Realism, preset name or mapping, optional
        Default ideal (exact coverage).
    truth_path : path-like, optional
        Where to write the HDF5 ground truth (granpiv.io.truth layout).
    units : granpiv.md.Units or MDScale, optional
        Physical size of σ and c (default: the paper's 0.8 cm, 300 000 cm/s).
    seed : int
        Seed of every random choice of the realism (same seed, same video).
    chunk : int
        Frames rendered per chunk (memory ≈ chunk frames).
    overwrite : bool
        Replace the frames of an existing image-sequence folder.
    progress : callable(done, total), optional
        Called after each chunk.
    truth_attrs : dict, optional
        Extra root attributes of the truth file (e.g. the MD run's parameters).

    Returns
    -------
    VideoResult
    """
    t_md = np.asarray(traj.time, dtype=np.float64)
    pos_shape = tuple(np.shape(traj.positions))
    if t_md.ndim != 1 or t_md.size == 0 or len(pos_shape) != 3 or pos_shape[0] != t_md.size:
        raise InputError(
            f"trajectory needs time (T,) and positions (T, N, 2), T >= 1; got {t_md.shape} "
            f"and {pos_shape}"
        )
    n_frames = int(pos_shape[0])
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InputError(f"chunk must be a positive whole number, got {chunk!r}")
    _check_spacing(t_md * md_scale(units).time_s, camera.fps if isinstance(camera, Camera) else 1)
    video = SyntheticVideo(
        camera,
        out_path,
        int(pos_shape[1]),
        n_frames=n_frames,
        fmt=fmt,
        realism=realism,
        truth_path=truth_path,
        units=units,
        seed=seed,
        chunk=chunk,
        overwrite=overwrite,
        progress=progress,
        truth_attrs=truth_attrs,
    )
    with video:
        for a in range(0, n_frames, chunk):
            s = _slice(traj, a, min(a + chunk, n_frames))
            video.append(s.time, s.positions, s.velocities, s.omega)
    return video.close()


def simulate_video(
    state,
    camera: Camera,
    out_path,
    n_frames: int,
    *,
    box=None,
    model=None,
    units=None,
    fmt: str | None = None,
    realism=None,
    truth_path=None,
    seed: int = 0,
    chunk: int = 32,
    overwrite: bool = False,
    dt: float | None = None,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    truth_attrs: dict | None = None,
):
    """Run granpiv.md from ``state`` and film it, streaming: memory stays O(N + chunk frames).

    The engine is sampled at the camera's frame times (``camera.md_snapshot_times``), each
    snapshot goes straight to the renderer (``on_snapshot``, ``keep_snapshots=False``).

    Parameters
    ----------
    state : granpiv.md.State
        Initial state at t = 0 (frame 0).
    camera : Camera
    out_path, fmt, realism, truth_path, units, seed, chunk, overwrite, truth_attrs
        As in :func:`make_video`.
    n_frames : int
        Number of frames (the run lasts (n_frames − 1) / fps).
    box, model, dt, threads
        Passed to :func:`granpiv.md.simulate`.
    progress : callable(frames_done, n_frames), optional

    Returns
    -------
    (VideoResult, granpiv.md.Trajectory)
        The trajectory holds times and energies only (positions are not kept).
    """
    from granpiv.md import simulate

    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 1:
        raise InputError(f"n_frames must be a positive whole number, got {n_frames!r}")
    times = camera.md_snapshot_times(int(n_frames), units)
    video = SyntheticVideo(
        camera,
        out_path,
        int(state.n),
        n_frames=int(n_frames),
        fmt=fmt,
        realism=realism,
        truth_path=truth_path,
        units=units,
        seed=seed,
        chunk=chunk,
        overwrite=overwrite,
        progress=progress,
        truth_attrs=truth_attrs,
    )
    with video:
        traj = simulate(
            state,
            box=box,
            model=model,
            t_end=float(times[-1]),
            dt=dt,
            snapshot_times=times,
            threads=threads,
            on_snapshot=video.add_snapshot,
            keep_snapshots=False,
        )
    return video.close(), traj

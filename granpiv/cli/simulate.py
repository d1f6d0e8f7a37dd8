"""``granpiv simulate CONFIG.toml --out traj.h5``: run the MD engine from a config.

The run streams its snapshots into the HDF5 file (memory stays O(N)); a progress line on
stderr shows the simulated time, particle-steps per second and the ETA.

Nothing is lost: every output (``--out``, ``--video``, ``--truth``) is checked before the run
(an existing one is replaced only with ``--overwrite``; no output may be the config or another
output), written under a temporary name beside it and renamed when complete.  A time step
above the stability limit (:data:`STABLE_STEPS_PER_CONTACT` steps per contact) is refused
unless ``--unsafe-dt``; a run whose disk, memory or compute needs are absurd is refused with
the estimate.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import click

from granpiv.cli.options import overwrite_option, quiet_option

#: fewest time steps per (fastest) Hertz contact accepted without --unsafe-dt.  Measured on an
#: elastic head-on pair (A = mu = beta = 0, g = 0.02 c): E_T after/before the contact is
#: 1.0001 at t_c/50 (the automatic step), 0.996 at t_c/10, 0.970 at t_c/5, 1.07 at t_c/3,
#: 0.50 at t_c/2 and 131 at t_c: beyond t_c/10 the error is percents, then the run explodes.
STABLE_STEPS_PER_CONTACT = 10
#: bytes per particle of the engine's arrays (state, forces, cell lists, contact springs):
#: an upper bound for the memory check
BYTES_PER_PARTICLE = 4096
#: bytes per particle per snapshot in the trajectory file (positions, velocities, spin, ...)
SNAPSHOT_BYTES_PER_PARTICLE = 7 * 8
#: particle-steps per second assumed for the time estimate (2-core laptop: 5-20 M/s measured)
NOMINAL_RATE = 1e7
#: runs estimated to take longer than this are refused (30 days)
MAX_SECONDS = 30 * 86400.0


def _bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"


def check_run_size(
    *, n: int, steps: float, snapshots: int, frames: int, frame_bytes: int, folder: Path
) -> None:
    """Refuse a run that cannot fit: memory for ``n`` particles, disk for the snapshots and
    frames in ``folder``, or more than :data:`MAX_SECONDS` of compute at
    :data:`NOMINAL_RATE`.  Raises :class:`~granpiv.errors.InputError` with the estimate."""
    import shutil

    from granpiv.errors import InputError
    from granpiv.pipeline import _available_memory  # psutil when installed (not a dependency)

    mem = n * BYTES_PER_PARTICLE
    avail = _available_memory()
    if mem > avail:
        raise InputError(
            f"{n} particles need about {_bytes(mem)} of memory, {_bytes(avail)} is available"
        )
    disk = snapshots * n * SNAPSHOT_BYTES_PER_PARTICLE + frames * frame_bytes
    free = shutil.disk_usage(folder).free
    if disk > free:
        raise InputError(
            f"{snapshots} snapshots of {n} particles and {frames} frames need about "
            f"{_bytes(disk)} on disk, {_bytes(free)} is free in {folder}"
        )
    seconds = n * steps / NOMINAL_RATE
    if seconds > MAX_SECONDS:
        raise InputError(
            f"{steps:.3g} steps of {n} particles would take about {seconds / 86400:.3g} days "
            f"at {NOMINAL_RATE / 1e6:g} M particle-steps/s; shorten run.t_end or raise run.dt"
        )


def _fmt_s(s: float) -> str:
    s = max(0, int(round(s)))
    h, r = divmod(s, 3600)
    m, s = divmod(r, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class ProgressLine:
    """``progress(t, t_end, steps)`` callback of the MD engine, shown by granpiv's one
    progress display (:class:`granpiv.progress.Progress`): simulated time, ETA and
    particle-steps per second; ``-q`` silences it."""

    def __init__(self, n: int, enabled: bool = True):
        from granpiv.progress import Progress

        self.n = n
        self.t0 = time.perf_counter()
        self.p = Progress(quiet=not enabled)
        self.p.stage("MD", unit="σ/c")

    def __call__(self, t: float, t_end: float, steps: int) -> None:
        rate = self.n * steps / max(time.perf_counter() - self.t0, 1e-9)
        self.p(float(t), float(t_end), info=f"{rate / 1e6:.2f} M particle-steps/s")

    def done(self) -> None:
        self.p.close()


@click.command(name="simulate")
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("--out", "out", default=None, type=click.Path(dir_okay=False),
              help="Trajectory file to write (HDF5, MD reduced units).")  # fmt: skip
@click.option(
    "--video",
    default=None,
    type=click.Path(),
    help="Also film the run: .cine, a folder (PNG; or DIR.tif/ for TIFF) or .h5 "
    "stack, one frame per camera frame ([camera] table: px_per_cm, fps, size).",
)
@click.option(
    "--realism",
    type=click.Choice(["ideal", "paper"]),
    default=None,
    help="Rendering preset (default: the config's [realism] table, else ideal).",
)
@click.option("--truth", default=None, type=click.Path(dir_okay=False),
              help="Ground-truth HDF5 for --video (default: VIDEO stem + .truth.h5).")  # fmt: skip
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Numba threads (default: the config's run.threads, else all).")  # fmt: skip
@overwrite_option("Replace existing output files (kept until the new ones are complete).")
@click.option("--unsafe-dt", is_flag=True,
              help="Accept a run.dt above the stability limit (fewer than 10 steps per "
              "contact: energy errors of percents, then blow-ups).")  # fmt: skip
@quiet_option("No progress line.")
def command(
    config: str,
    out: str | None,
    video: str | None,
    realism: str | None,
    truth: str | None,
    threads: int | None,
    overwrite: bool,
    unsafe_dt: bool,
    quiet: bool,
) -> None:
    """Run the MD engine on the cluster collision described by CONFIG (TOML).

    Snapshots (positions, velocities, spins, E_T, E_R, contacts) are written to OUT in the
    engine's reduced units (lengths in σ, speeds in c, times in σ/c), with the model, units,
    seed and granpiv version as attributes.

    With --video the run is filmed at the camera's frame times (the config's run.snapshots is
    then replaced by one snapshot per frame): synthetic video with a ground-truth file whose
    masses are disk areas in white pixels, so PIV results compare with it directly.
    """
    from granpiv.io.safe import MAX_CONFIG_BYTES, check_input_file

    if out is None and video is None:
        raise click.UsageError("give --out (trajectory) and/or --video (synthetic video)")
    check_input_file(config, what="config", max_bytes=MAX_CONFIG_BYTES)
    if video is not None and truth is None:
        vp = Path(video.rstrip("/"))
        truth = str(vp.parent / (vp.stem + ".truth.h5"))
    locks = _check_outputs(config, out, video, truth, overwrite)
    with contextlib.ExitStack() as held:  # released (lock files removed) however the run ends
        for lock in locks:
            held.enter_context(lock)
        _simulate(config, out, video, realism, truth, threads, overwrite, unsafe_dt, quiet)


def _simulate(config, out, video, realism, truth, threads, overwrite, unsafe_dt, quiet) -> None:
    """:func:`command` once its outputs are checked and locked."""
    from granpiv.errors import InputError, check_interrupted
    from granpiv.io.trajectory import TrajectoryWriter
    from granpiv.md import auto_dt, simulate
    from granpiv.md.model import STEPS_PER_CONTACT
    from granpiv.simconfig import load_simulation

    _precheck(config, out or video)
    setup = load_simulation(config)
    safe_dt = auto_dt(setup.state, setup.model, setup.box)
    dt = setup.dt if setup.dt is not None else safe_dt
    limit = safe_dt * STEPS_PER_CONTACT / STABLE_STEPS_PER_CONTACT
    if dt > limit and not unsafe_dt:
        raise InputError(
            f"run.dt = {setup.units.time_to_s(dt):.4g} s ({dt:.4g} σ/c) is above the stability "
            f"limit {setup.units.time_to_s(limit):.4g} s ({limit:.4g} σ/c: "
            f"{STABLE_STEPS_PER_CONTACT} steps per contact at the fastest impact); lower it, "
            "set run.dt = 0 for the automatic step, or pass --unsafe-dt"
        )
    n = setup.state.n
    snapshot_times = setup.snapshot_times
    film = None
    n_frames = 0
    frame_bytes = 0
    if video is not None:
        from granpiv.synth import camera_from_config
        from granpiv.synth.realism import get_realism
        from granpiv.synth.video import SyntheticVideo

        box_size = None if setup.box is None else (setup.box.width, setup.box.height)
        cam = camera_from_config(setup.camera, box_size=box_size, units=setup.units)
        spec = dict(setup.realism or {})
        if realism is not None:
            spec["preset"] = realism
        n_frames = int(round(setup.units.time_to_s(setup.t_end) * cam.fps)) + 1
        frame_bytes = cam.width * cam.height * cam.dtype.itemsize
        check_run_size(n=n, steps=setup.t_end / dt, snapshots=n_frames if out else 0,
                       frames=n_frames, frame_bytes=frame_bytes,
                       folder=Path(video).resolve().parent)  # fmt: skip
        snapshot_times = cam.md_snapshot_times(n_frames, setup.units)
        film = (cam, spec, get_realism, SyntheticVideo)
    else:
        check_run_size(n=n, steps=setup.t_end / dt, snapshots=len(snapshot_times), frames=0,
                       frame_bytes=0, folder=Path(out).resolve().parent)  # fmt: skip
    t_end = float(snapshot_times[-1])
    click.echo(
        f"{n} disks, t_end = {t_end:.4g} σ/c ({setup.units.time_to_s(t_end):.4g} s),"
        f" dt = {dt:.4g}, {int(t_end / dt)} steps, {len(snapshot_times)} snapshots",
        err=True,
    )
    progress = ProgressLine(n, enabled=not quiet)
    with contextlib.ExitStack() as stack:
        sinks = []
        film_done: list = []
        if film is not None:
            film, film_done = _open_film(stack, film, video, truth, n, n_frames, setup, overwrite)
        if out is not None:
            writer = TrajectoryWriter(out, n, model=setup.model, box=setup.box, dt=dt,
                                      units=setup.units, seed=setup.seed,
                                      config=setup.config_text,
                                      command=" ".join(["granpiv", *sys.argv[1:]]),
                                      overwrite=overwrite)  # fmt: skip
            sinks.append(stack.enter_context(writer).append)
        if film is not None:
            sinks.append(film.add_snapshot)

        def on_snapshot(snap) -> None:
            check_interrupted()  # a Ctrl-C that Python lost still stops the run
            for sink in sinks:
                sink(snap)

        traj = simulate(setup.state, box=setup.box, model=setup.model, t_end=t_end, dt=dt,
                        snapshot_times=snapshot_times,
                        threads=threads or setup.threads, progress=progress,
                        on_snapshot=on_snapshot, keep_snapshots=False)  # fmt: skip
        film_done.append(True)
    progress.done()
    el = time.perf_counter() - progress.t0
    wrote = ", ".join(str(p) for p in (out, video, truth if video else None) if p)
    click.echo(
        f"wrote {wrote}: {len(traj.time)} snapshots; E_T {traj.E_T[0]:.4g} -> {traj.E_T[-1]:.4g};"
        f" {traj.steps} steps in {_fmt_s(el)} ({n * traj.steps / max(el, 1e-9) / 1e6:.1f} M"
        " particle-steps/s)",
        err=True,
    )


def _check_outputs(config, out, video, truth, overwrite: bool) -> list:
    """Check every output before the run: not the config, not one another, not an existing
    file without ``overwrite``; take each one's lock (a second run is refused at once) and
    return the locks."""
    from granpiv.errors import InputError
    from granpiv.io.safe import check_output, output_lock
    from granpiv.synth.video import infer_format

    named = [(w, p) for w, p in (("--out", out), ("--video", video), ("--truth", truth)) if p]
    for i, (wa, pa) in enumerate(named):
        for wb, pb in named[i + 1 :]:
            if Path(pa.rstrip("/")).resolve() == Path(pb.rstrip("/")).resolve():
                raise InputError(f"{wa} and {wb} are the same file ({pa}): give two names")
    for what, p in named:
        if what == "--video" and infer_format(p) in ("png", "tiff"):
            _check_frame_folder(p, overwrite, config)
            continue
        check_output(p, overwrite=overwrite, inputs=[config], what=f"{what} file")
    locks: list = []
    try:
        for _, p in named:
            locks.append(output_lock(Path(p.rstrip("/"))))
    except BaseException:
        for lock in locks:
            lock.release()
        raise
    return locks


def _check_frame_folder(video: str, overwrite: bool, config) -> None:
    from granpiv.errors import InputError
    from granpiv.io.safe import FRAME_FOLDER_EXTRAS

    folder = Path(video.rstrip("/"))
    if Path(config).resolve().parent == folder.resolve():
        raise InputError(f"--video {folder} is the folder of the config {config}")
    if not folder.exists():
        if not folder.resolve().parent.is_dir():
            raise InputError(f"the folder of --video does not exist: {folder.resolve().parent}")
        return
    if not folder.is_dir():
        raise InputError(f"--video {folder} exists and is not a folder")
    names = [q.name for q in folder.iterdir()]
    if names and not overwrite:
        raise InputError(f"{folder} exists (use --overwrite to replace it)")
    other = [m for m in names if not (m.startswith("frame_") or m in FRAME_FOLDER_EXTRAS)]
    if other:
        raise InputError(
            f"{folder} holds files other than frame_* and granpiv.toml ({other[0]}, ...): "
            "not replaced even with --overwrite; choose another --video"
        )


def _open_film(stack, film, video, truth, n, n_frames, setup, overwrite):
    """The synthetic video, written under temporary names beside --video and --truth and
    moved into place when the run completes (the truth file's ``video`` attribute then names
    the final video)."""
    from granpiv.io.safe import atomic_folder, atomic_output
    from granpiv.synth.video import _relative, infer_format

    cam, spec, get_realism, synthetic_video = film
    fmt = infer_format(video)
    final_video = Path(video.rstrip("/"))
    tmp_truth = stack.enter_context(atomic_output(truth, overwrite=overwrite))
    if fmt in ("png", "tiff"):
        tmp_video = stack.enter_context(atomic_folder(final_video, overwrite=overwrite))
    else:
        tmp_video = stack.enter_context(atomic_output(final_video, overwrite=overwrite))
    done: list = []  # the caller appends True when the run has finished

    def name_the_final_video() -> None:
        if not done:  # the run failed: the temporary files are removed, nothing to name
            return
        import h5py

        with h5py.File(tmp_truth, "r+") as h:
            h.attrs["video"] = _relative(final_video, Path(truth).resolve().parent)

    stack.callback(name_the_final_video)
    writer = synthetic_video(cam, tmp_video, n, n_frames=n_frames, fmt=fmt,
                             realism=get_realism(spec), truth_path=tmp_truth, units=setup.units,
                             seed=setup.seed, overwrite=True)  # fmt: skip
    stack.enter_context(writer)
    return writer, done


def _precheck(config, out) -> None:
    """The sizes a config asks for, checked before anything is built from it: particle count
    against memory, snapshots against memory and disk, and the seed's range."""
    from granpiv.config import read_toml
    from granpiv.errors import ConfigError

    data, _ = read_toml(config)
    seed = data.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError(f"seed must be a whole number in [0, 2^63), got {seed!r}")
    clusters = data.get("clusters", {}) if isinstance(data.get("clusters"), dict) else {}
    run = data.get("run", {}) if isinstance(data.get("run"), dict) else {}
    n = clusters.get("n", 0)
    snaps = run.get("snapshots", 0)
    if not isinstance(n, int) or not isinstance(snaps, int):
        return  # load_simulation names the wrong type
    if n > 0 and snaps > 0:
        check_run_size(n=2 * n, steps=0, snapshots=snaps, frames=0, frame_bytes=0,
                       folder=Path(str(out).rstrip("/")).resolve().parent)  # fmt: skip

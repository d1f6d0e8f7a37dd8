"""``granpiv simulate CONFIG.toml --out traj.h5``: run the MD engine from a config.

The run streams its snapshots into the HDF5 file (memory stays O(N)); a progress line on
stderr shows the simulated time, particle-steps per second and the ETA.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import click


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
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@click.option("-q", "--quiet", is_flag=True, help="No progress line.")
def command(
    config: str,
    out: str | None,
    video: str | None,
    realism: str | None,
    truth: str | None,
    threads: int | None,
    overwrite: bool,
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
    from granpiv.errors import InputError
    from granpiv.io.trajectory import TrajectoryWriter
    from granpiv.md import auto_dt, simulate
    from granpiv.simconfig import load_simulation

    if out is None and video is None:
        raise click.UsageError("give --out (trajectory) and/or --video (synthetic video)")
    setup = load_simulation(config)
    dt = setup.dt if setup.dt is not None else auto_dt(setup.state, setup.model, setup.box)
    n = setup.state.n
    snapshot_times = setup.snapshot_times
    film = None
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
        snapshot_times = cam.md_snapshot_times(n_frames, setup.units)
        if truth is None:
            vp = Path(video.rstrip("/"))
            truth = str(vp.parent / (vp.stem + ".truth.h5"))
        if Path(video).exists() and not overwrite:
            raise InputError(f"{video} exists (use --overwrite to replace it)")
        film = SyntheticVideo(cam, video, n, n_frames=n_frames, realism=get_realism(spec),
                              truth_path=truth, units=setup.units, seed=setup.seed,
                              overwrite=overwrite)  # fmt: skip
    t_end = float(snapshot_times[-1])
    click.echo(
        f"{n} disks, t_end = {t_end:.4g} σ/c ({setup.units.time_to_s(t_end):.4g} s),"
        f" dt = {dt:.4g}, {int(t_end / dt)} steps, {len(snapshot_times)} snapshots",
        err=True,
    )
    progress = ProgressLine(n, enabled=not quiet)
    with contextlib.ExitStack() as stack:
        sinks = []
        if out is not None:
            writer = TrajectoryWriter(out, n, model=setup.model, box=setup.box, dt=dt,
                                      units=setup.units, seed=setup.seed,
                                      config=setup.config_text,
                                      command=" ".join(["granpiv", *sys.argv[1:]]),
                                      overwrite=overwrite)  # fmt: skip
            sinks.append(stack.enter_context(writer).append)
        if film is not None:
            sinks.append(stack.enter_context(film).add_snapshot)

        def on_snapshot(snap) -> None:
            for sink in sinks:
                sink(snap)

        traj = simulate(setup.state, box=setup.box, model=setup.model, t_end=t_end, dt=dt,
                        snapshot_times=snapshot_times,
                        threads=threads or setup.threads, progress=progress,
                        on_snapshot=on_snapshot, keep_snapshots=False)  # fmt: skip
    progress.done()
    el = time.perf_counter() - progress.t0
    wrote = ", ".join(str(p) for p in (out, video, truth if video else None) if p)
    click.echo(
        f"wrote {wrote}: {len(traj.time)} snapshots; E_T {traj.E_T[0]:.4g} -> {traj.E_T[-1]:.4g};"
        f" {traj.steps} steps in {_fmt_s(el)} ({n * traj.steps / max(el, 1e-9) / 1e6:.1f} M"
        " particle-steps/s)",
        err=True,
    )

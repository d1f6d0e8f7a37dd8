"""``granpiv simulate CONFIG.toml --out traj.h5``: run the MD engine from a config.

The run streams its snapshots into the HDF5 file (memory stays O(N)); a progress line on
stderr shows the simulated time, particle-steps per second and the ETA.
"""

from __future__ import annotations

import sys
import time

import click


def _fmt_s(s: float) -> str:
    s = max(0, int(round(s)))
    h, r = divmod(s, 3600)
    m, s = divmod(r, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class ProgressLine:
    """``progress(t, t_end, steps)`` callback that redraws one stderr line (at most 4 Hz)."""

    def __init__(self, n: int, enabled: bool = True):
        self.n = n
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.last = 0.0

    def __call__(self, t: float, t_end: float, steps: int) -> None:
        now = time.perf_counter()
        if not self.enabled or (now - self.last < 0.25 and t < t_end):
            return
        self.last = now
        el = now - self.t0
        rate = self.n * steps / max(el, 1e-9)
        frac = t / t_end if t_end > 0 else 1.0
        eta = el * (1 - frac) / frac if frac > 0 else float("nan")
        click.echo(
            f"\rt = {t:.4g} / {t_end:.4g} σ/c ({100 * frac:5.1f}%)  "
            f"{rate / 1e6:6.2f} M particle-steps/s  ETA {_fmt_s(eta) if frac > 0 else '?'}   ",
            err=True,
            nl=False,
        )

    def done(self) -> None:
        if self.enabled:
            click.echo("", err=True)


@click.command(name="simulate")
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Trajectory file to write (HDF5).")  # fmt: skip
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Numba threads (default: the config's run.threads, else all).")  # fmt: skip
@click.option("--overwrite", is_flag=True, help="Replace an existing --out file.")
@click.option("-q", "--quiet", is_flag=True, help="No progress line.")
def command(config: str, out: str, threads: int | None, overwrite: bool, quiet: bool) -> None:
    """Run the MD engine on the cluster collision described by CONFIG (TOML).

    Snapshots (positions, velocities, spins, E_T, E_R, contacts) are written to OUT in the
    engine's reduced units, with the model, units, seed and granpiv version as attributes.
    """
    from granpiv.io.trajectory import TrajectoryWriter
    from granpiv.md import auto_dt, simulate
    from granpiv.simconfig import load_simulation

    setup = load_simulation(config)
    dt = setup.dt if setup.dt is not None else auto_dt(setup.state, setup.model, setup.box)
    n = setup.state.n
    click.echo(
        f"{n} disks, t_end = {setup.t_end:.4g} σ/c ({setup.units.time_to_s(setup.t_end):.4g} s),"
        f" dt = {dt:.4g}, {int(setup.t_end / dt)} steps, {len(setup.snapshot_times)} snapshots",
        err=True,
    )
    progress = ProgressLine(n, enabled=not quiet)
    with TrajectoryWriter(out, n, model=setup.model, box=setup.box, dt=dt, units=setup.units,
                          seed=setup.seed, config=setup.config_text,
                          command=" ".join(["granpiv", *sys.argv[1:]]),
                          overwrite=overwrite) as writer:  # fmt: skip
        traj = simulate(setup.state, box=setup.box, model=setup.model, t_end=setup.t_end, dt=dt,
                        snapshot_times=setup.snapshot_times,
                        threads=threads or setup.threads, progress=progress,
                        on_snapshot=writer.append, keep_snapshots=False)  # fmt: skip
    progress.done()
    el = time.perf_counter() - progress.t0
    click.echo(
        f"wrote {out}: {len(traj.time)} snapshots; E_T {traj.E_T[0]:.4g} -> {traj.E_T[-1]:.4g};"
        f" {traj.steps} steps in {_fmt_s(el)} ({n * traj.steps / max(el, 1e-9) / 1e6:.1f} M"
        " particle-steps/s)",
        err=True,
    )

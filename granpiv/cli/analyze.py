"""``granpiv analyze VIDEO``: frames -> PIV -> energy, jamming front, P(v); one HDF5 result."""

from __future__ import annotations

import sys
import time

import click


class _Progress:
    """One status line on stderr: pairs done, pairs/s, ETA (redrawn on a terminal)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t_start = None
        self.start_done = 0
        self.last_print = 0.0

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if self.t_start is None:
            self.t_start, self.start_done = now, done
            return
        rate = (done - self.start_done) / max(now - self.t_start, 1e-9)
        eta = (total - done) / rate if rate > 0 else float("inf")
        line = f"PIV {done}/{total} pairs  {rate:.1f} pairs/s  ETA {eta:.0f} s"
        final = done >= total
        if self.tty:
            self.stream.write("\r" + line.ljust(60) + ("\n" if final else ""))
            self.stream.flush()
        elif final or now - self.last_print > 5.0:
            self.stream.write(line + "\n")
            self.last_print = now


@click.command(name="analyze")
@click.argument("video", type=click.Path())
@click.option(
    "-c",
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML configuration (see configs/default.toml).",
)
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Result file [default: VIDEO name + .result.h5].",
)
@click.option(
    "--plots",
    "plots",
    type=click.Path(file_okay=False),
    default=None,
    help="Write the PNG plots into this folder.",
)
@click.option(
    "--frames",
    "frames",
    default=None,
    metavar="A:B",
    help="Analyse frames A to B-1 only (Python slice).",
)
@click.option(
    "--px-per-cm",
    "px_per_cm",
    type=float,
    default=None,
    help="Image scale (overrides the config and the video's metadata).",
)
@click.option(
    "--fps",
    "fps",
    type=float,
    default=None,
    help="Frame rate; overrides the frame timestamps (t = index / fps).",
)
@click.option(
    "--jobs",
    "jobs",
    type=int,
    default=None,
    help="PIV threads (0 = all cores, up to 8; default [pipeline] jobs).",
)
@click.option("--resume", is_flag=True, help="Continue an interrupted run (RESULT.partial).")
@click.option(
    "--overwrite", is_flag=True, help="Replace an existing result file and plots (kept until "
    "the new ones are complete)."
)  # fmt: skip
@click.option(
    "--allow-gaps",
    is_flag=True,
    help="Image sequences: accept missing frame numbers (pairs across a gap use its true "
    "time step) instead of refusing the sequence.",
)
def command(
    video, config_path, out, plots, frames, px_per_cm, fps, jobs, resume, overwrite, allow_gaps
) -> None:
    """Analyse VIDEO (a .cine, a video file, or a folder of images).

    Prints t0, E0, t_jam, the Sigma exponent, gamma, tail slopes, phi0, a and
    v0.  Units: cm, s, cm/s; x right, y up from the image's bottom-left.
    """
    from pathlib import Path

    from granpiv.io.safe import MAX_CONFIG_BYTES, check_input_file, check_output
    from granpiv.pipeline import analyze_video, load_config, resolve_config_path

    from .report import check_plots, format_summary, write_plots

    if config_path is not None:  # a FIFO or /dev/zero would be read forever
        check_input_file(
            resolve_config_path(config_path), what="config", max_bytes=MAX_CONFIG_BYTES
        )
    cfg, text = load_config(config_path)
    if out is None:
        p = Path(video.rstrip("/"))
        out = str(p.with_name(p.stem + ".result.h5"))
    inputs = [video, config_path if config_path and Path(config_path).exists() else None]
    check_output(out, overwrite=overwrite, inputs=inputs, what="result")
    if plots:
        check_plots(plots, overwrite=overwrite, inputs=[*inputs, out])
    s = analyze_video(
        video,
        out=out,
        config=cfg,
        config_text=text,
        frames=frames,
        px_per_cm=px_per_cm,
        fps=fps,
        jobs=jobs,
        resume=resume,
        progress=_Progress(),
        command=" ".join(["granpiv", "analyze", *sys.argv[2:]]),
        overwrite=overwrite,
        open_options={"allow_gaps": True} if allow_gaps else None,
    )
    click.echo(format_summary(s))
    click.echo(f"result: {out}")
    if plots:
        paths = write_plots(out, plots, overwrite=overwrite)
        click.echo(f"plots: {len(paths)} PNG files in {plots}")

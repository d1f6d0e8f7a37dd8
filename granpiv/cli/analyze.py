"""``granpiv analyze VIDEO``: frames -> PIV -> energy, jamming front, P(v); one HDF5 result."""

from __future__ import annotations

import sys

import click

from granpiv.cli.options import (
    allow_gaps_option,
    config_option,
    fps_option,
    frames_option,
    jobs_option,
    overwrite_option,
    plot_format_option,
    px_per_cm_option,
    quiet_option,
)


@click.command(name="analyze")
@click.argument("video", type=click.Path())
@config_option("TOML configuration (see configs/default.toml).")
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
    help="Write the plots into this folder (in --plot-format).",
)
@frames_option("Analyse frames A to B-1 only (Python slice).")
@px_per_cm_option("Image scale (overrides the config and the video's metadata).")
@fps_option("Frame rate; overrides the frame timestamps (t = index / fps).")
@jobs_option("PIV threads (0 = all cores, up to 8; default [pipeline] jobs).")
@click.option("--resume", is_flag=True, help="Continue an interrupted run (RESULT.partial).")
@quiet_option("No progress display.")
@plot_format_option()
@overwrite_option(
    "Replace an existing result file and plots (kept until the new ones are complete)."
)
@allow_gaps_option()
def command(
    video,
    config_path,
    out,
    plots,
    frames,
    px_per_cm,
    fps,
    jobs,
    resume,
    quiet,
    plot_format,
    overwrite,
    allow_gaps,
) -> None:
    """Analyse VIDEO (a .cine, a video file, or a folder of images).

    Prints t0, E0, t_jam, the Sigma exponent, gamma, tail slopes, phi0, a and
    v0.  Units: cm, s, cm/s; x right, y up from the image's bottom-left.
    """
    from pathlib import Path

    from granpiv.io.provenance import start_sha256

    start_sha256(video)  # the input's hash runs beside everything that follows
    from granpiv.io.open import gap_options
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
        check_plots(plots, overwrite=overwrite, inputs=[*inputs, out], fmt=plot_format)
    from granpiv.progress import Progress

    with Progress(quiet=quiet) as progress:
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
            progress=progress,
            command=" ".join(["granpiv", "analyze", *sys.argv[2:]]),
            overwrite=overwrite,
            open_options=gap_options(video, allow_gaps),
        )
    click.echo(format_summary(s))
    click.echo(f"result: {out}")
    if plots:
        paths = write_plots(out, plots, fmt=plot_format, overwrite=overwrite)
        click.echo(f"plots: {len(paths)} {plot_format.upper()} files in {plots}")

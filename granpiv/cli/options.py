"""Options several commands share, declared once (each command may word its own help)."""

from __future__ import annotations

import click

PLOT_FORMATS = ("png", "pdf", "svg")


def config_option(help: str = "TOML configuration (see configs/default.toml; 'paper' for "
                  "the paper's settings).") -> click.Option:  # fmt: skip
    return click.option(
        "-c", "--config", "config_path", type=click.Path(dir_okay=False), default=None, help=help
    )


def frames_option(help: str = "Frames A to B-1 only (Python slice).") -> click.Option:
    return click.option("--frames", "frames", default=None, metavar="A:B", help=help)


def px_per_cm_option(
    help: str = "Image scale, px/cm (overrides the config and the video's metadata).",
) -> click.Option:
    return click.option("--px-per-cm", "px_per_cm", type=float, default=None, help=help)


def fps_option(
    help: str = "Frame rate, frames/s; overrides the frame timestamps (t = index / fps).",
) -> click.Option:
    return click.option("--fps", "fps", type=float, default=None, help=help)


def jobs_option(
    help: str = "PIV threads (0 = all cores, up to 8; default [pipeline] jobs).",
) -> click.Option:
    return click.option("--jobs", "jobs", type=int, default=None, help=help)


def quiet_option(help: str = "No progress display.") -> click.Option:
    return click.option("-q", "--quiet", is_flag=True, help=help)


def overwrite_option(help: str) -> click.Option:
    return click.option("--overwrite", is_flag=True, help=help)


def plot_format_option() -> click.Option:
    return click.option(
        "--plot-format",
        type=click.Choice(PLOT_FORMATS),
        default="png",
        show_default=True,
        help="File format of the --plots.",
    )


def allow_gaps_option() -> click.Option:
    return click.option(
        "--allow-gaps",
        is_flag=True,
        help="Image sequences: accept missing frame numbers (pairs across a gap use its true "
        "time step) instead of refusing the sequence.",
    )

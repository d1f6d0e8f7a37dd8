"""``granpiv piv VIDEO --out FIELDS``: velocity fields of any granular video, to .h5/.nc/.mat."""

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
    px_per_cm_option,
    quiet_option,
)


@click.command(name="piv")
@click.argument("video", type=click.Path())
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    required=True,
    help="Fields file; its suffix picks the format: .h5 (granpiv), .nc (netCDF4, xarray), "
    ".mat (MATLAB / PIVlab).",
)
@config_option(
    "TOML configuration: its [binarize], [roi], [piv], [scale] keys (as analyze's; "
    "'paper' for the paper's settings)."
)
@frames_option("Frames A to B-1 only.")
@px_per_cm_option("Image scale, px/cm: fields in cm and cm/s (without any scale: px and px/s).")
@fps_option("Frame rate; overrides the frame timestamps.")
@jobs_option("PIV threads (0 = all cores, up to 8).")
@click.option(
    "--invert", is_flag=True, help="Dark particles on a bright background: invert grey levels."
)
@overwrite_option("Replace FIELDS if it exists.")
@allow_gaps_option()
@quiet_option("No progress display.")
def command(
    video, out, config_path, frames, px_per_cm, fps, jobs, invert, overwrite, allow_gaps, quiet
) -> None:
    """Mass-weighted PIV of every frame pair of VIDEO, written to FIELDS.

    Any granular video: no collision needed (one cluster and a wall, a shaken layer...).
    The binarization (one level for the whole video) and the PIV are analyze's, with the
    same config keys.  Velocities u (right), v (up) in cm/s when the scale is known
    (--px-per-cm, [scale] px_per_cm or the video's metadata), else px/s; x, y are window
    centres in cm (px) from the image's bottom-left corner; time in s (pair midpoints).
    """
    from granpiv.io.open import gap_options
    from granpiv.io.safe import output_lock
    from granpiv.pipeline import load_config
    from granpiv.piv.export import export_fields
    from granpiv.progress import Progress

    cfg, _ = load_config(config_path)
    open_options = gap_options(video, allow_gaps)
    notes: list[str] = []
    scale, fps, jobs = _checked_run(video, out, cfg, config_path, frames, px_per_cm, fps, jobs,
                                    overwrite, open_options, notes)  # fmt: skip
    with output_lock(out), Progress(quiet=quiet) as prog:
        r = export_fields(
            video,
            out,
            config=cfg,
            frames=frames,
            px_per_cm=scale,
            fps=fps,
            jobs=jobs,
            invert=invert,
            overwrite=overwrite,
            progress=_piv_stage(prog),
            command=" ".join(["granpiv", "piv", *sys.argv[2:]]),
            open_options=open_options,
        )
    ny, nx = r["grid"]
    scale = "no scale known" if r["px_per_cm"] is None else f"{r['px_per_cm']:g} px/cm"
    click.echo(
        f"{r['pairs']} pairs x {ny} x {nx} windows, u and v in {r['units']} ({scale}); "
        f"median speed of windows with mass {r['median_speed']:.3g} {r['units']}"
    )
    for note in notes:
        click.echo(f"note: {note}")
    click.echo(f"fields: {r['path']} ({r['format']})")


def _checked_run(video, out, cfg, config_path, frames, px_per_cm, fps, jobs, overwrite,
                 open_options, notes):  # fmt: skip
    """Every check analyze makes of the output, the scale, the frame rate and --jobs, before
    any work: ``(px_per_cm or None, fps or None, jobs)``."""
    from granpiv.io import open_frames
    from granpiv.io.fields import fields_format
    from granpiv.io.safe import check_output
    from granpiv.pipeline import (
        _capped_jobs,
        _check_contrast,
        _checked_fps,
        given_scale,
        resolve_config_path,
    )
    from granpiv.piv.export import parse_frames

    config = None if config_path is None else resolve_config_path(config_path)
    check_output(out, overwrite=overwrite, inputs=[video, config], what="fields file")
    fields_format(out)
    with open_frames(video, **(open_options or {})) as src:
        scale = given_scale(px_per_cm, cfg, src.meta)
        fps = _checked_fps(video, src, fps, cfg)
        _check_contrast(video, src, *parse_frames(frames, len(src)), cfg)
    jobs = _capped_jobs(cfg["pipeline"]["jobs"] if jobs is None else jobs, notes)
    return scale, fps, jobs


def _piv_stage(prog):
    """``prog`` as export_fields' progress callable, its "PIV" stage started at the first
    call (after the checks: a refused run shows no progress)."""
    started = []

    def report(done, total=None, **kw):
        if not started:
            started.append(True)
            prog.stage("PIV", unit="pairs")
        prog(done, total, **kw)

    return report

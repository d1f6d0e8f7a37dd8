"""``granpiv detect VIDEO --frame N --out PARTICLES.csv``: every disk of one frame."""

from __future__ import annotations

import json
import math

import click

from granpiv.cli.options import config_option, overwrite_option, px_per_cm_option


def resolve_scale(px_per_cm, cfg_value, meta) -> float:
    """px/cm from --px-per-cm, else the config's [scale] px_per_cm, else the video's metadata."""
    from granpiv.errors import InputError

    for value, where in (
        (px_per_cm, "--px-per-cm"),
        (cfg_value or None, "config scale.px_per_cm"),
        ((meta or {}).get("px_per_cm"), "the video's metadata"),
    ):
        if value is not None:
            v = float(value)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"px_per_cm from {where} must be a positive number, got {value}")
            return v
    raise InputError(
        "the image scale is unknown: give --px-per-cm, set [scale] px_per_cm in the config, "
        "or put px_per_cm in a granpiv.toml beside the frames"
    )


def particle_columns(x_px, y_px, r_px, score, px_per_cm, vx=None, vy=None) -> dict:
    """The columns of a particle table (granpiv.io.particles) from px measurements."""
    cols = {
        "x_cm": x_px / px_per_cm,
        "y_cm": y_px / px_per_cm,
        "r_cm": r_px / px_per_cm,
        "x_px": x_px,
        "y_px": y_px,
        "score": score,
    }
    if vx is not None:
        cols["vx_cm_s"], cols["vy_cm_s"] = vx, vy
    return cols


@click.command(name="detect")
@click.argument("video", type=click.Path())
@click.option("--frame", "frame", type=int, required=True, help="Frame index (0 = first).")
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    required=True,
    help="Particle table: .csv (one header line) or .h5 (/particles).",
)
@config_option("analyze's TOML config: its [scale] px_per_cm and [roi] are used.")
@px_per_cm_option("Image scale, px/cm.")
@click.option(
    "--radius-px",
    "radius_px",
    type=float,
    default=None,
    help="Disk radius, px [default: estimated from the frame].",
)
@click.option(
    "--velocities",
    is_flag=True,
    help="Also measure velocities (cm/s) by linking the disks across frames N-2 .. N+1 "
    "(nearest neighbour, straight-line fit); those frames must show free flight.",
)
@click.option(
    "--min-score",
    type=click.FloatRange(0, 1),
    default=None,
    help="Lowest detection score kept (0-1) [default 0.6].",
)
@overwrite_option("Replace an existing OUT.")
def command(video, frame, out, config_path, px_per_cm, radius_px, velocities, min_score, overwrite):
    """Find every disk in frame N of VIDEO: centre, radius and a quality score.

    Dense, touching clusters are resolved (each disk's centre is the centroid of its own
    share of the light, with the particle's brightness pattern divided out).  Columns:
    x_cm, y_cm (x right, y up from the image's bottom-left), r_cm, x_px, y_px, score (0-1),
    and vx_cm_s, vy_cm_s with --velocities.  On the project's synthetic videos (paper
    realism, touching clusters at area fraction 0.7) the median centre error is 0.05-0.09 px
    and every radius is within 3 % (docs/twin.md).
    """
    from granpiv.errors import InputError
    from granpiv.io import open_frames
    from granpiv.io.particles import particle_format, write_particles
    from granpiv.io.safe import atomic_output, check_output

    fmt = particle_format(out)
    check_output(out, overwrite=overwrite, inputs=[video, config_path])
    cfg_scale, roi_cfg = 0.0, None
    if config_path is not None:
        from granpiv.pipeline import load_config

        cfg, _ = load_config(config_path)
        cfg_scale, roi_cfg = cfg["scale"]["px_per_cm"], cfg["roi"]
    src = open_frames(video)
    try:
        n = len(src)
        if not 0 <= frame < n:
            raise InputError(f"--frame {frame} is outside the video (0 to {n - 1})")
        scale = resolve_scale(px_per_cm, cfg_scale, getattr(src, "meta", {}))
        mask = None
        if roi_cfg:
            from granpiv.image import roi_from_config, roi_mask

            roi = roi_from_config(roi_cfg)
            mask = None if roi is None else roi_mask(roi, src.shape)
        from granpiv.synth.twin import measure_particles

        m = measure_particles(
            src,
            frame,
            px_per_cm=scale,
            last_frame=n - 1,
            radius_px=radius_px,
            velocities="link" if velocities else "none",
            mask=mask,
            min_score=min_score,
        )
    finally:
        src.close()
    cols = particle_columns(
        m.x_px, m.y_px, m.r_px, m.score, scale,
        m.vx_cm_s if velocities else None, m.vy_cm_s if velocities else None,
    )  # fmt: skip
    attrs = {
        "video": str(video),
        "frame": int(frame),
        "time_s": m.time_s,
        "px_per_cm": scale,
        "radius_px_used": float(radius_px) if radius_px else float("nan"),
        "velocities": m.method,
        "n_linked": json.dumps(m.n_linked.tolist()),
    }
    with atomic_output(out) as tmp:
        write_particles(tmp, cols, fmt=fmt, attrs=attrs)
    import numpy as np

    msg = f"{len(m)} disks in frame {frame}"
    if len(m):
        r_med = float(np.median(m.r_px))
        msg += (
            f": radius median {r_med:.2f} px ({r_med / scale:.3f} cm), "
            f"score min {float(m.score.min()):.2f}"
        )
    if velocities:
        linked = int((m.n_linked >= 2).sum())
        msg += f"; velocities linked for {linked} of {len(m)}"
    click.echo(msg)
    click.echo(f"wrote {out}")

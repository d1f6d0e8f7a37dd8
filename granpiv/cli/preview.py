"""``granpiv preview VIDEO --frame N --out preview.png``: choose binarization settings."""

from __future__ import annotations

import click

from granpiv.cli.options import allow_gaps_option, config_option, frames_option, overwrite_option


@click.command(name="preview")
@click.argument("video", type=str)
@click.option("--frame", "index", type=int, default=0, show_default=True, help="Frame index.")
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default="preview.png",
    show_default=True,
    help="Output PNG.",
)
@config_option(
    "TOML configuration, as analyze's (its [binarize] and [roi] keys; unknown keys are "
    "refused; 'paper' for the paper's settings).  The options below override it."
)
@frames_option("The range analyze will use (--frames there): the level is sampled from it.")
@click.option(
    "--method",
    type=click.Choice(["otsu", "fixed", "triangle", "adaptive"]),
    help="Threshold method ([binarize] method).",
)
@click.option("--threshold", type=float, help="Grey level for --method fixed.")
@click.option("--block-size", type=int, help="Adaptive local-mean kernel, px (odd).")
@click.option("--offset", type=float, help="Adaptive offset, grey units.")
@click.option("--fill-holes/--no-fill-holes", default=None, help="Fill holes in particles.")
@click.option("--max-hole-area", type=int, help="Fill only holes up to this area, px.")
@click.option("--min-area", type=int, help="Smallest particle kept, px.")
@click.option("--opening", "opening_radius", type=int, help="Opening radius, px.")
@click.option(
    "--background",
    type=click.Choice(["none", "median", "mean", "min"]),
    default=None,
    help="Subtract a background frame first ([binarize] background).",
)
@click.option(
    "--invert/--no-invert", default=None, help="Dark particles on a bright plate (or not)."
)
@click.option("--roi-mask", type=click.Path(dir_okay=False), help="Mask image (non-zero in).")
@click.option("--scale", type=float, default=None, help="Output scale (default: fit 2400 px).")
@overwrite_option("Replace an existing --out file.")
@allow_gaps_option()
def command(
    video,
    index,
    out,
    config_path,
    frames,
    method,
    threshold,
    block_size,
    offset,
    fill_holes,
    max_hole_area,
    min_area,
    opening_radius,
    background,
    invert,
    roi_mask,
    scale,
    overwrite,
    allow_gaps,
) -> None:
    """Raw | binary | overlay of frame N of VIDEO, binarized exactly as analyze and piv will.

    The same config keys, and the same level: one for the whole video, the median of the
    levels of [binarize] level_frames frames sampled from the range (--frames), not this
    frame's own.
    """
    import numpy as np

    from granpiv import __version__
    from granpiv.errors import ConfigError, InputError
    from granpiv.figures.preview import preview_panel, save_png
    from granpiv.image import white_mass
    from granpiv.io import open_frames
    from granpiv.io.arrays import inverted
    from granpiv.io.mask import read_mask
    from granpiv.io.open import gap_options
    from granpiv.io.safe import MAX_CONFIG_BYTES, atomic_output, check_input_file, check_output
    from granpiv.pipeline import _binarizer, load_config, resolve_config_path
    from granpiv.piv.export import parse_frames
    from granpiv.piv.video import video_binarization

    if config_path is not None:  # a FIFO or /dev/zero would be read forever
        config_path = str(resolve_config_path(config_path))
        check_input_file(config_path, what="config", max_bytes=MAX_CONFIG_BYTES)
    check_output(
        out, overwrite=overwrite, inputs=[video, config_path, roi_mask], what="preview image"
    )
    if scale is not None and not (np.isfinite(scale) and 0 < scale <= 16):
        raise InputError(f"--scale must be in (0, 16], got {scale}")
    flags = {
        "method": method,
        "threshold": threshold,
        "block_size": block_size,
        "offset": offset,
        "fill_holes": fill_holes,
        "max_hole_area": max_hole_area,
        "min_area": min_area,
        "opening_radius": opening_radius,
        "background": background,
        "invert": invert,
    }
    overrides = {"binarize": {k: v for k, v in flags.items() if v is not None}}
    cfg, _ = load_config(config_path, overrides)  # analyze's keys, checks and defaults
    b = cfg["binarize"]
    with open_frames(video, **(gap_options(video, allow_gaps) or {})) as raw_src:
        if not -len(raw_src) <= index < len(raw_src):
            raise InputError(
                f"--frame {index} is out of range: {video} has {len(raw_src)} frames "
                f"(0 to {len(raw_src) - 1})"
            )
        src = inverted(raw_src) if b["invert"] else raw_src
        frame = src.read(index)
        if frame.ndim != 2:
            raise ConfigError("preview needs grey frames (this video is in colour)")
        a, stop = parse_frames(frames, len(src))
        mask = read_mask(roi_mask, frame.shape) if roi_mask else None
        bz = video_binarization(src, cfg, a, stop, mask)
        opts, level = bz.options, bz.level
        binary = _binarizer(opts, level)(frame)  # what analyze applies to every frame
        mass = white_mass(binary)
        h, w = frame.shape
        lvl = (
            f"{level:.4g} (one level for frames {a}:{stop}, median of {b['level_frames']} sampled)"
            if level is not None
            else "adaptive: local mean + offset"
        )
        lines = [
            f"{video}  frame {index}/{len(src)}  {w} x {h} px   granpiv {__version__}",
            f"method {b['method']}  threshold {lvl}  background {b['background']}  "
            f"invert {b['invert']}  fill_holes {b['fill_holes']}  min_area {b['min_area']}",
            f"white mass {mass} px ({100.0 * mass / (h * w):.2f} % of the frame)",
        ]
    if frame.size and frame.max() == frame.min():
        lines.append(f"the frame is uniform (all pixels {frame.flat[0]}): nothing to binarize")
    elif not np.any(binary):
        lines.append("no white pixels: check the method, the threshold or --invert")
    sc = scale if scale is not None else min(1.0, 2400.0 / (3 * w))
    panel = preview_panel(frame, binary, lines=lines, scale=sc)
    with atomic_output(out, overwrite=overwrite) as tmp:
        save_png(tmp, panel)
    click.echo(f"frame {index}: threshold {lvl}, white mass {mass} px -> {out}")

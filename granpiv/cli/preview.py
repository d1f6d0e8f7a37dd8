"""``granpiv preview VIDEO --frame N --out preview.png``: choose binarization settings."""

from __future__ import annotations

import click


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
@click.option(
    "-c",
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    help="Analyze config (TOML, or 'paper') whose [binarize] and [roi] set the defaults below.",
)
@click.option(
    "--method",
    type=click.Choice(["otsu", "fixed", "triangle", "adaptive"]),  # BinarizeSettings' choices
    help="Threshold method (default otsu).",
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
    help="Subtract a background of [binarize] background_frames sampled frames first "
    "(default: the config's [binarize] background, none).",
)
@click.option("--roi-mask", type=click.Path(dir_okay=False), help="Mask image (non-zero in).")
@click.option("--scale", type=float, default=None, help="Output scale (default: fit 2400 px).")
def command(
    video,
    index,
    out,
    config_path,
    method,
    threshold,
    block_size,
    offset,
    fill_holes,
    max_hole_area,
    min_area,
    opening_radius,
    background,
    roi_mask,
    scale,
) -> None:
    """Raw | binary | overlay of frame N of VIDEO, with the threshold and white mass."""
    import numpy as np

    from granpiv.errors import ConfigError
    from granpiv.figures.preview import preview_panel, save_png
    from granpiv.image import binarize, estimate_background, threshold_level, white_mass
    from granpiv.image.background import sample_indices
    from granpiv.io import open_frames
    from granpiv.io.mask import read_mask
    from granpiv.pipeline import load_config
    from granpiv.piv.video import binarize_options

    cli = {
        "method": method,
        "threshold": threshold,
        "block_size": block_size,
        "offset": offset,
        "fill_holes": fill_holes,
        "max_hole_area": max_hole_area,
        "min_area": min_area,
        "opening_radius": opening_radius,
        "background": background,
    }
    # the analyze settings (BinarizeSettings, RoiSettings): the same keys, checks and defaults
    cfg, _ = load_config(config_path, {"binarize": {k: v for k, v in cli.items() if v is not None}})
    background = cfg["binarize"]["background"]

    with open_frames(video) as src:
        frame = src.read(index)
        if frame.ndim != 2:
            raise ConfigError("preview needs grey frames (this video is in colour)")
        bg = None
        if background != "none":
            idx = sample_indices(len(src), cfg["binarize"]["background_frames"])
            bg = estimate_background(np.stack([src.read(int(i)) for i in idx]), background)
        mask = read_mask(roi_mask, frame.shape) if roi_mask else None
        opts = binarize_options(cfg, mask, bg)
        level = threshold_level(
            frame,
            opts["method"],
            threshold=opts.get("threshold"),
            background=bg,
            block_size=opts.get("block_size", 51),
            offset=opts.get("offset"),
        )
        binary = binarize(frame, **opts)
        mass = white_mass(binary)
        h, w = frame.shape
        lvl = (
            f"{float(level):.4g}"
            if np.ndim(level) == 0
            else f"local mean + offset (median {float(np.median(level)):.4g})"
        )
        lines = [
            f"{video}  frame {index}/{len(src)}  {w} x {h} px",
            f"method {opts['method']}  threshold {lvl}  background {background}  "
            f"fill_holes {opts.get('fill_holes', False)}  min_area {opts.get('min_area', 0)}",
            f"white mass {mass} px ({100.0 * mass / (h * w):.2f} % of the frame)",
        ]
    sc = scale if scale is not None else min(1.0, 2400.0 / (3 * w))
    save_png(out, preview_panel(frame, binary, lines=lines, scale=sc))
    click.echo(f"frame {index}: threshold {lvl}, white mass {mass} px -> {out}")

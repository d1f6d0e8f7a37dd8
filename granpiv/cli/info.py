"""``granpiv info PATH [--json]``: describe a video from its header, and check that its first
and last frames can be read (a truncated or damaged file is an error here, not half-way through
an analysis).  Missing frames of an image sequence are reported, not refused."""

from __future__ import annotations

import json

import click


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.6g} ms"


def format_info(d: dict) -> str:
    """Human-readable lines for the dict of :func:`granpiv.io.describe`."""
    packing = f", packing {d['packing']}" if d["packing"] else ""
    lines = [
        ("format", str(d["format"])),
        ("size", f"{d['width']} x {d['height']} px"),
        ("frames", f"{d['frame_count']} (first image number {d['first_image_number']})"),
        ("bit depth", f"{d['bit_depth']} real / {d['stored_bit_depth']} stored{packing}"),
        ("frame rate", f"{d['fps']:.6g} fps (nominal)"),
    ]
    if d["dt_mean"] is not None:
        dropped = d["dropped_after"]
        flag = (
            f"DROPPED FRAMES after {len(dropped)} frame(s): {dropped[:10]}"
            + (" ..." if len(dropped) > 10 else "")
            if dropped
            else "no dropped frames"
        )
        lines += [
            (
                "dt",
                f"mean {_ms(d['dt_mean'])}, min {_ms(d['dt_min'])}, max {_ms(d['dt_max'])} "
                f"({d['time_source']})",
            ),
            ("gaps", f"{flag} (gap > 1.5 x median dt)"),
            ("duration", f"{d['duration']:.6g} s"),
        ]
    if d.get("missing_frames"):
        lines.append(("missing", f"{d['missing_frames']} frame number(s) absent from the names"))
    if d.get("truncated"):
        tr = d["truncated"]
        lines.append(
            (
                "TRUNCATED",
                f"the container announces {tr['announced']} frames, {tr['decoded']} decode; "
                f"the first {tr['used']} are used",
            )
        )
    if d.get("colour") and d["colour"] != "mono":
        lines.append(("colour", d["colour"]))
    exposure = d["exposure_s"]
    lines += [
        ("trigger", d["trigger_time"] or "-"),
        ("camera", d["camera"] or "-"),
        ("exposure", "-" if exposure is None else f"{exposure * 1e6:.4g} us"),
    ]
    if d.get("px_per_cm"):
        lines.append(("scale", f"{d['px_per_cm']:g} px/cm"))
    width = max(len(k) for k, _ in lines)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in lines)


@click.command(name="info")
@click.argument("path", type=str)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
@click.option(
    "--fps",
    type=float,
    default=None,
    help="Frame rate (frames/s) for image sequences or videos that lack one.",
)
def command(path: str, as_json: bool, fps: float | None) -> None:
    """Describe a video: format, size, frames, bit depth, timing, camera.

    PATH is a .cine file, a video file, an image, a folder of images or a glob
    (quote it).  Times are in seconds; dt statistics come from the camera's own
    timestamps where the file has them.
    """
    from granpiv.io import describe, open_frames
    from granpiv.io.open import reader_options

    options = {} if fps is None else {"fps": fps}
    if "allow_gaps" in reader_options(path):  # info reports gaps instead of refusing them
        options["allow_gaps"] = True
    with open_frames(path, **options) as src:
        d = describe(src)
        if len(src):  # the pixels of the first and last frame (annotation, size) are there
            src.read(0)
            src.read(len(src) - 1)
        meta = src.meta or {}
        d["missing_frames"] = int(meta.get("missing_frames") or 0)
        d["truncated"] = meta.get("truncated")
    if as_json:
        click.echo(json.dumps(d))
    else:
        click.echo(format_info(d))

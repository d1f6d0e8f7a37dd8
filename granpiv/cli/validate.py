"""``granpiv validate VIDEO``: how accurate are the numbers of this video, with these settings?"""

from __future__ import annotations

from pathlib import Path

import click

from granpiv.cli.options import (
    config_option,
    fps_option,
    overwrite_option,
    px_per_cm_option,
    quiet_option,
)


@click.command("validate")
@click.argument("video", type=click.Path(exists=True, dir_okay=True))
@config_option("Analysis config, as for analyze (a TOML file, or 'paper').")
@click.option(
    "--result",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="The video's analyze result (default: analysed here, into DIR).",
)
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Folder for validate.json, index.html and the twins' videos and results.",
)
@click.option(
    "--seeds",
    default=3,
    show_default=True,
    type=int,
    help="Render seeds of the synthetic twin (1-20).",
)
@click.option(
    "--truth",
    type=click.Choice(["auto", "twin", "generic"]),
    default="auto",
    show_default=True,
    help="What the synthetic truth is: the experiment's twin (MD from the particles measured "
    "in a pre-contact frame), a generic collision of the measured geometry, or auto (the "
    "twin, else the generic collision, with the reason in validate.json).",
)
@px_per_cm_option("Image scale, px/cm.")
@fps_option("Frame rate, frames/s.")
@overwrite_option("Replace files of an earlier run in DIR.")
@quiet_option("No progress lines.")
def command(video, config_path, result, out_dir, seeds, truth, px_per_cm, fps, overwrite, quiet):
    """Measure VIDEO's look, film a synthetic twin that looks the same, analyse it with your
    settings and report the errors (E_T before/after contact, t0 and t_jam in frames, Sigma
    exponent, gamma, v0, phi0, PIV bias/rms in px, outliers) in DIR/validate.json and a
    self-contained DIR/index.html.

    Units: px for the look and PIV errors, frames for times, the rest relative or as the
    quantity (exponents, area fractions).
    """
    from granpiv.figures.validate import make_page
    from granpiv.pipeline import load_config
    from granpiv.validate import page_data, validate_video

    cfg, text = load_config(config_path)
    log = (lambda _m: None) if quiet else (lambda m: click.echo(m, err=True))
    report = validate_video(video, out_dir=out_dir, config=cfg, config_text=text, result=result,
                            seeds=seeds, truth=truth, px_per_cm=px_per_cm, fps=fps,
                            overwrite=overwrite, log=log)  # fmt: skip
    page = Path(out_dir) / "index.html"
    make_page(report, page_data(report, out_dir, cfg), page)
    click.echo(f"truth: {report['twin']['kind']}, {seeds} render seed(s)")
    click.echo(f"{'error (PIV - truth)':22s} {'mean':>10s} {'worst':>10s}")
    for key, e in report["errors"].items():
        click.echo(f"{key:22s} {_fmt(e['mean']):>10s} {_fmt(e['worst']):>10s}")
    for w in report.get("warnings", []):
        click.echo(f"WARNING: {w}")
    click.echo(f"report: {Path(out_dir) / 'validate.json'}, {page}")


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    return "0" if abs(v) < 1e-9 else f"{v:+.3g}"

"""``granpiv figures``: regenerate every data figure of the paper (MD, synthetic video, PIV)."""

from __future__ import annotations

import click


@click.command(name="figures")
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False),
    default="figures",
    show_default=True,
    help="Folder for the PNGs, summary.json and the data cache (data/).",
)
@click.option(
    "--only",
    "only",
    default=None,
    metavar="NAMES",
    help="Comma-separated figures: binary, frames, energy, montage, sigma, decay, distributions.",
)
@click.option(
    "--quick",
    is_flag=True,
    help="Scaled-down systems (a few hundred disks, short runs): about a minute in all.",
)
@click.option(
    "--jobs",
    "jobs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Processes for the experiments, threads for the large MD runs.",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress lines.")
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace figures and summary.json already in OUT (the data cache is always reused).",
)
def command(out, only, quick, jobs, quiet, overwrite) -> None:
    """Regenerate the paper's data figures into OUT.

    Binary collisions and the ellipse collisions are simulated by the MD engine; the four
    "experiments" are MD runs of the experiment geometry rendered to .cine in `paper`
    realism and analysed by PIV as `granpiv analyze` would.  Expensive data are cached in
    OUT/data, so a rerun (e.g. with --only) only re-plots.  Without --quick the paper's sizes
    are used: expect tens of minutes.
    """
    from granpiv.figures.paper import FIGURES, make_figures, parse_only
    from granpiv.io.safe import check_folder_output

    names = [FIGURES[n][0] for n in parse_only(only)] + ["summary.json"]
    check_folder_output(out, names=names, overwrite=overwrite, what="figures folder")

    def log(msg: str) -> None:
        if not quiet:
            click.echo(f"granpiv figures: {msg}", err=True)

    res = make_figures(out, only=only, quick=quick, jobs=jobs, log=log)
    click.echo(f"{len(res['paths'])} figures in {out} ({res['seconds']:.0f} s)")
    for p in res["paths"]:
        click.echo(f"  {p}")
    click.echo(f"  {out}/summary.json")

"""``granpiv figures``: regenerate every data figure of the paper (MD, synthetic video, PIV)."""

from __future__ import annotations

import click

from granpiv.figures.registry import help_text


def _log(msg: str) -> None:
    """Progress to stderr (module level: picklable for the experiment processes)."""
    click.echo(f"granpiv figures: {msg}", err=True)


def _silent(msg: str) -> None:
    """``-q``: no progress lines (module level: picklable)."""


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
    help=help_text(),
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
@click.option(
    "--experiments",
    "from_results",
    is_flag=True,
    help="Draw Figs. 4-8 from the analysed videos RESULTS (granpiv analyze outputs, .h5) "
    "instead of synthetic experiments; they are labelled 'experiments' and have no direct "
    "simulations.",
)
@click.option(
    "--study",
    "study",
    type=click.Choice(["sigma"]),
    default=None,
    help="Instead of the figures, run an ensemble study into OUT (study_NAME.json and .png): "
    "sigma = which density-factor power (1 printed, 3/2 derived) the ellipse runs' Sigma(t) "
    "follow, over --seeds seeds per geometry (paper sizes: hours; with --quick: minutes). "
    "Each run is cached: an interrupted study resumes.",
)
@click.option(
    "--seeds",
    "seeds",
    type=click.IntRange(min=2),
    default=8,
    show_default=True,
    help="Seeds per geometry for --study.",
)
@click.argument("results", nargs=-1, type=click.Path(exists=True, dir_okay=False))
def command(out, only, quick, jobs, quiet, overwrite, from_results, study, seeds, results) -> None:
    """Regenerate the paper's data figures into OUT (or from your RESULTS, --experiments).

    Binary collisions and the ellipse collisions are simulated by the MD engine; the four
    "synthetic experiments" are MD runs of the experiment geometry rendered to .cine in
    `paper` realism and analysed as `granpiv analyze -c paper` would (the effective
    settings are recorded in OUT/summary.json).  Expensive data are cached in
    OUT/data, so a rerun (e.g. with --only) only re-plots.  Without --quick the paper's sizes
    are used: expect tens of minutes.
    """
    from granpiv.figures.paper import FIGURES, make_figures, parse_only
    from granpiv.io.safe import check_folder_output

    log = _silent if quiet else _log
    if study is not None:
        from granpiv.figures.study import run_study

        names = [f"study_{study}.json", f"study_{study}.png"]
        check_folder_output(out, names=names, overwrite=overwrite, what="figures folder")
        res = run_study(study, out, seeds=seeds, quick=quick, jobs=jobs, log=log)
        click.echo(res["verdict"])
        click.echo(f"  {out}/study_{study}.json\n  {out}/study_{study}.png")
        return
    if bool(results) != bool(from_results):
        raise click.UsageError("give result files with --experiments (and only then)")
    names = [FIGURES[n].filename for n in parse_only(only)] + ["summary.json"]
    check_folder_output(
        out, names=names, overwrite=overwrite, inputs=list(results), what="figures folder"
    )
    res = make_figures(out, only=only, quick=quick, jobs=jobs, log=log,
                       experiments=list(results) or None)  # fmt: skip
    click.echo(f"{len(res['paths'])} figures in {out} ({res['seconds']:.0f} s)")
    for p in res["paths"]:
        click.echo(f"  {p}")
    click.echo(f"  {out}/summary.json")

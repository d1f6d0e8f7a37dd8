"""``granpiv figures``: regenerate every data figure of the paper (MD, synthetic video, PIV)."""

from __future__ import annotations

import click

from granpiv.cli.options import overwrite_option, quiet_option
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
@click.option(
    "--ellipse-disks",
    "ellipse_disks",
    type=click.IntRange(min=20),
    default=None,
    metavar="N",
    help="Disks per cluster of the ellipse runs (Fig. 6b, --study sigma|residual) [paper: "
    "5000; --quick: 200]; fewer run much faster (stated on the figure and in the JSON).",
)
@quiet_option("No progress lines.")
@overwrite_option(
    "Replace figures and summary.json already in OUT (the data cache is always reused)."
)
@click.option(
    "--experiments",
    "from_results",
    is_flag=True,
    help="Draw Figs. 4-8 from the analysed videos RESULTS (granpiv analyze outputs, .h5) "
    "instead of synthetic experiments; they are labelled 'experiments' and have no direct "
    "simulations unless --twins.",
)
@click.option(
    "--campaign",
    "campaign",
    type=click.Path(exists=True, file_okay=False),
    default=None,
    help="Draw Figs. 4-8 from a `granpiv batch` output folder: its finished results, with "
    "the campaign's ensemble (mean +- sd in Fig. 4a, its statistics in summary.json).",
)
@click.option(
    "--twins",
    is_flag=True,
    help="With --experiments/--campaign: each result's twin (`granpiv twin`, from its "
    "measured start) is its direct simulation; twins are computed once into OUT/data/twins "
    "and reused.",
)
@click.option(
    "--twin-config",
    "twin_config",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="TOML with an [md] table for the twins (`granpiv twin -c`).",
)
@click.option(
    "--study",
    "study",
    type=click.Choice(["sigma", "residual", "gamma"]),
    default=None,
    help="Instead of the figures, run an ensemble study into OUT (study_NAME.json and .png): "
    "sigma = which density-factor power (1 printed, 3/2 derived) the ellipse runs' Sigma(t) "
    "follow; residual = E_T/E0 left at t_jam (both definitions) for the 160-disk "
    "experiments and the ellipse runs; gamma = the late-decay exponent of --seeds synthetic "
    "experiments with its band. Paper sizes: hours; --quick: minutes. Each run is cached: "
    "an interrupted study resumes.",
)
@click.option(
    "--seeds",
    "seeds",
    type=click.IntRange(min=2),
    default=8,
    show_default=True,
    help="Seeds per geometry (sigma, residual) and synthetic experiments (residual, gamma) "
    "for --study.",
)
@click.option(
    "--scheduler",
    "scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run --study's runs on Dask: tcp://HOST:PORT (workers sharing OUT's file system) "
    "or 'local' (a LocalCluster of --jobs workers), as `granpiv batch --scheduler`.",
)
@click.argument("results", nargs=-1, type=click.Path(exists=True, dir_okay=False))
def command(out, only, quick, ellipse_disks, jobs, quiet, overwrite, from_results, campaign,
            twins, twin_config, study, seeds, scheduler, results) -> None:  # fmt: skip
    """Regenerate the paper's data figures into OUT (or from your RESULTS, --experiments).

    Binary collisions and the ellipse collisions are simulated by the MD engine; the four
    "synthetic experiments" are MD runs of the experiment geometry rendered to .cine in
    `paper` realism and analysed as `granpiv analyze -c paper` would (the effective
    settings are recorded in OUT/summary.json).  Expensive data are cached in
    OUT/data, so a rerun (e.g. with --only) only re-plots.  Without --quick the paper's sizes
    are used: expect tens of minutes.
    """
    from granpiv.figures.paper import FIGURES, figure_names, make_figures
    from granpiv.io.safe import check_folder_output

    log = _silent if quiet else _log
    if study is not None:
        from granpiv.figures.study import run_study

        names = [f"study_{study}.json", f"study_{study}.png"]
        check_folder_output(out, names=names, overwrite=overwrite, what="figures folder")
        spec = None
        if ellipse_disks is not None:
            import dataclasses

            from granpiv.figures import paper_data as D

            base = (D.QUICK_SPECS if quick else D.PAPER_SPECS).ellipse
            spec = dataclasses.replace(base, n_per_cluster=ellipse_disks)
        res = run_study(study, out, seeds=seeds, quick=quick, jobs=jobs, scheduler=scheduler,
                        log=log, spec=spec)  # fmt: skip
        click.echo(res["verdict"])
        click.echo(f"  {out}/study_{study}.json\n  {out}/study_{study}.png")
        return
    if scheduler is not None:
        raise click.UsageError("--scheduler is for --study (the figures' runs are local)")
    if bool(results) != bool(from_results):
        raise click.UsageError("give result files with --experiments (and only then)")
    if campaign is not None and results:
        raise click.UsageError("give either --campaign DIR or --experiments RESULTS, not both")
    ensemble = None
    if campaign is not None:
        results, ensemble = _campaign(campaign)
    if (twins or twin_config) and not results:
        raise click.UsageError("--twins needs --experiments RESULTS or --campaign DIR")
    names = figure_names(only, from_results=bool(results))
    files = [FIGURES[n].filename for n in names] + ["summary.json"]
    check_folder_output(out, names=files, overwrite=overwrite, inputs=list(results),
                        what="figures folder")  # fmt: skip
    twin_files = _twins(results, out, twin_config, log) if twins else None
    from granpiv.progress import Progress

    with Progress(quiet=quiet) as progress:
        res = make_figures(out, only=only, quick=quick, jobs=jobs, log=log,
                           experiments=list(results) or None, twins=twin_files,
                           ensemble=ensemble, ellipse_disks=ellipse_disks,
                           progress=progress)  # fmt: skip
    click.echo(f"{len(res['paths'])} figures in {out} ({res['seconds']:.0f} s)")
    for p in res["paths"]:
        click.echo(f"  {p}")
    click.echo(f"  {out}/summary.json")


def _campaign(folder: str) -> tuple[list[str], dict]:
    """A campaign folder's finished results and their ensemble (granpiv.campaign.ensemble)."""
    from granpiv.campaign.ensemble import campaign_members, compute_ensemble, read_member

    paths = [str(p) for p in campaign_members(folder)]
    return paths, compute_ensemble([read_member(p) for p in paths])


def twin_path(out: str, result: str, config: str | None = None):
    """Where ``--twins`` keeps the twin of ``result``: OUT/data/twins/<stem>-<id>.twin.h5,
    the id from the result's absolute path, size and modification time and the twin
    config's text (a re-analysed result or another [md] gets a new twin)."""
    import hashlib
    from pathlib import Path

    p = Path(result).resolve()
    st = p.stat()
    cfg = Path(config).read_text() if config else ""
    tag = hashlib.sha1(f"{p}|{st.st_size}|{st.st_mtime_ns}|{cfg}".encode()).hexdigest()[:10]
    stem = p.name.removesuffix(".h5").removesuffix(".result")
    return Path(out) / "data" / "twins" / f"{stem}-{tag}.twin.h5"


def _twins(results, out: str, config: str | None, log) -> list[str]:
    """Each result's twin: reused when OUT/data/twins holds it, else `granpiv twin`."""
    from granpiv.cli.twin import command as twin_command

    paths = []
    for r in results:
        tp = twin_path(out, r, config)
        if tp.exists():
            log(f"twin of {r}: cached in {tp}")
        else:
            tp.parent.mkdir(parents=True, exist_ok=True)
            log(f"twin of {r}: granpiv twin -> {tp}")
            args = [str(r), "--out", str(tp)] + (["-c", str(config)] if config else [])
            twin_command.main(args, standalone_mode=False)
        paths.append(str(tp))
    return paths

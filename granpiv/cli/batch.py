"""``granpiv batch``: a campaign of videos -> one result each, summary.csv/json, index.html."""

from __future__ import annotations

import click

from granpiv.cli.options import (
    config_option,
    fps_option,
    frames_option,
    overwrite_option,
    px_per_cm_option,
    quiet_option,
)


@click.command(name="batch")
@click.argument("inputs", nargs=-1, required=True, type=click.Path())
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(file_okay=False),
    help="Campaign folder: DIR/<label>.result.h5, summary.csv/json, index.html.",
)
@config_option("Short form: the analyze config of every video (a file or 'paper').")
@frames_option("Short form: frames A to B-1.")
@px_per_cm_option("Short form: image scale, px/cm (overrides config and metadata).")
@fps_option("Short form: frame rate, frames/s.")
@click.option(
    "--jobs",
    "n_jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Videos at once on this machine (PIV threads each: cores / N); with "
    "--scheduler local, the LocalCluster's worker processes [2].",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="tcp://HOST:PORT|local",
    help="Run every video as a task on a dask.distributed cluster (workers must see "
    "the same paths and write into DIR); 'local' starts a LocalCluster. Needs "
    "pip install 'granpiv[dask]'.",
)
@overwrite_option("Redo videos whose existing result was made from other input or settings.")
@click.option("--no-plots", "no_plots", is_flag=True, help="Skip each video's PNG plots.")
@quiet_option("No progress display (the summary line stays).")
@click.option(
    "--dry-run",
    "dry_run",
    is_flag=True,
    help="List the videos (label, path, frames, scale) and exit; nothing is run.",
)
def command(inputs, out, config_path, frames, px_per_cm, fps, n_jobs, scheduler, overwrite,
            no_plots, quiet, dry_run) -> None:  # fmt: skip
    """Analyse a campaign: INPUTS is one MANIFEST.toml, or videos, image folders and
    folders of them (short form, with -c CONFIG).

    Each video gives DIR/<label>.result.h5 (what `granpiv analyze` writes).  A rerun reuses
    results whose input content, effective config and pipeline revision match, resumes
    interrupted ones and redoes the rest; failures are recorded (status, error) and the
    others go on.  Exit status 1 when any video failed.  Units: s, cm, cm/s.
    """
    from pathlib import Path

    from granpiv.campaign import jobs_from_paths, read_manifest, run_campaign
    from granpiv.errors import InputError

    manifest = len(inputs) == 1 and inputs[0].lower().endswith(".toml")
    if manifest:
        if any(v is not None for v in (config_path, frames, px_per_cm, fps)):
            raise InputError(
                "with a manifest, -c/--frames/--px-per-cm/--fps go into its [defaults]"
            )
        jobs = read_manifest(inputs[0])
    else:
        jobs = jobs_from_paths(
            inputs, config=config_path, frames=frames, px_per_cm=px_per_cm, fps=fps
        )
    if dry_run:
        for j in jobs:
            result = Path(out) / f"{j.label}.result.h5"
            state = "result exists" if result.exists() else "to run"
            click.echo(f"{j.label}\t{j.path}\tframes {j.frames or 'all'}\t"
                       f"px_per_cm {j.px_per_cm or 'config/metadata'}\t{state}")  # fmt: skip
        click.echo(f"{_videos(len(jobs))} (dry run: nothing analysed)")
        return
    where = f" on {scheduler}" if scheduler else (f", {n_jobs} at once" if n_jobs else "")
    from granpiv.progress import Progress

    with Progress(quiet=quiet) as progress:
        progress.note(f"granpiv batch: {_videos(len(jobs))} into {out}{where}")
        progress.stage("videos", total=len(jobs), unit="videos")
        rows = run_campaign(jobs, out, n_jobs=n_jobs, scheduler=scheduler, overwrite=overwrite,
                            plots=not no_plots, log=progress.note, progress=progress)  # fmt: skip
    n_bad = sum(r["status"] == "failed" for r in rows)
    counts = {a: sum(r.get("action") == a for r in rows) for a in ("ran", "resumed", "skipped")}
    click.echo(
        f"{_videos(len(rows))}: {len(rows) - n_bad} ok ({counts['ran']} ran, {counts['resumed']} "
        f"resumed, {counts['skipped']} reused), {n_bad} failed; summary: {out}/summary.csv, "
        f"page: {out}/index.html"
    )
    if n_bad:
        from granpiv.errors import GranpivError

        names = ", ".join(r["label"] for r in rows if r["status"] == "failed")
        raise GranpivError(
            f"{n_bad} of {_videos(len(rows))} failed ({names}); see {out}/summary.csv"
        )


def _videos(n: int) -> str:
    return f"{n} video" if n == 1 else f"{n} videos"

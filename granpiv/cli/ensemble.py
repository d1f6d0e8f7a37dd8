"""``granpiv ensemble RESULT.h5... --out ENSEMBLE.h5``: averages over repeated experiments."""

from __future__ import annotations

import click

from granpiv.cli.options import overwrite_option


@click.command(name="ensemble")
@click.argument("results", nargs=-1, type=click.Path(dir_okay=False))
@click.option(
    "--out",
    "out",
    default=None,
    type=click.Path(dir_okay=False),
    help="Ensemble file [with --campaign: DIR/ensemble.h5].",
)
@click.option(
    "--campaign",
    "campaign",
    default=None,
    type=click.Path(file_okay=False),
    help="Take the finished results of this `granpiv batch` folder as members.",
)
@click.option(
    "--plots",
    "plots",
    default=None,
    type=click.Path(file_okay=False),
    help="Write the ensemble's PNG plots into this folder.",
)
@overwrite_option("Replace an existing ensemble file and its --plots.")
@click.option(
    "--allow-mixed",
    "allow_mixed",
    is_flag=True,
    help="Average members analysed with different definitions (v0, jamming "
    "thresholds, fit ranges, bins); they are flagged in the file.",
)
def command(results, out, campaign, plots, overwrite, allow_mixed) -> None:  # fmt: skip
    """Average RESULT.h5 files (or a --campaign folder) as the paper's Figs. 4, 6a, 7, 8.

    E_T/E0 is averaged against t - t0 on the time range every member covers, Sigma against
    tau = t / t_jam (each member's own t_jam), E_T/E0 against t - t_jam; P(v_x), P(v_y) are
    pooled at the configured times.  The ensemble's Sigma exponent and gamma are fitted to
    the mean curves (95 % intervals).  Units: s, cm, cm/s.
    """
    from pathlib import Path

    from granpiv.campaign.ensemble import (
        build_ensemble,
        campaign_members,
        check_ensemble_plots,
        ensemble_summary,
        format_ensemble,
        write_ensemble_plots,
    )
    from granpiv.errors import InputError

    paths = list(results)
    if campaign:
        paths += [str(p) for p in campaign_members(campaign)]
        out = out or str(Path(campaign) / "ensemble.h5")
    if out is None:
        raise InputError("give --out ENSEMBLE.h5 (or --campaign DIR)")
    from granpiv.io.safe import check_input_file

    for p in paths:  # a FIFO or a device would be read forever
        check_input_file(p, what="result")
    if plots:  # before any work: no plot is replaced without --overwrite
        check_ensemble_plots(plots, overwrite=overwrite, inputs=[*paths, out])
    path = build_ensemble(paths, out, overwrite=overwrite, allow_mixed=allow_mixed)
    click.echo(format_ensemble(ensemble_summary(path)))
    click.echo(f"ensemble: {path}")
    if plots:
        written = write_ensemble_plots(path, plots, overwrite=overwrite)
        click.echo(f"plots: {len(written)} PNG files in {plots}")

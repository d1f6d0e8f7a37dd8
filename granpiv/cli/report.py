"""``granpiv report RESULT.h5``: summary and plots of a finished result, no recomputation."""

from __future__ import annotations

import json

import click

from granpiv.cli.options import overwrite_option, plot_format_option


def _num(v, fmt="{:.3g}") -> str:
    return "n/a" if v is None else fmt.format(v)


def _ci(ci) -> str:
    if not ci or ci[0] is None or ci[1] is None:
        return "(interval n/a)"
    return f"[{ci[0]:.3g}, {ci[1]:.3g}]"


def format_summary(s: dict) -> str:
    """The human-readable summary printed by ``analyze`` and ``report``."""
    lines = [
        f"pairs analysed      {s['n_pairs']}",
        f"t0 (first contact)  {_num(s['t0'], '{:.4f}')} s on the video clock"
        f"  (energy-drop onset at {_num(s['t0_energy'], '{:+.4f}')} s from t0)",
        f"E0                  {_num(s['E0'])} +- {_num(s['E0_std'])} white px cm^2/s^2",
        f"t_jam               {_num(s['t_jam'], '{:.4f}')} s after t0",
        f"Sigma exponent      {_num(s['sigma_exponent'])} {_ci(s['sigma_exponent_ci'])} (95 %)",
        "  prediction RMS    "
        + ", ".join(
            f"density factor^{p}: {_num(r)} dex" for p, r in s["prediction_rms_log"].items()
        )
        + f"; data follow ^{_num(s['preferred_density_exponent'], '{:g}')}",
        f"late decay gamma    {_num(s['gamma'])} {_ci(s['gamma_ci'])} (95 %) over "
        f"t - t_jam in {_ci(s['gamma_fit_range'])} s",
        f"phi0                {_num(s['phi0'])}",
        f"a, b                {_num(s['a_cm'])} cm, {_num(s['b_cm'])} cm",
        f"v0                  {_num(s['v0_cm_s'])} cm/s",
        f"front speed         left {_num(s['front_speed_cm_s'][0])}, right "
        f"{_num(s['front_speed_cm_s'][1])} cm/s",
    ]
    for tl in s["tails"]:
        lines.append(
            f"tails at t = {_num(tl['time'], '{:+.3f}')} s   exp. slope d lnP/d|v/v0|: "
            f"x {_num(tl['exp_slope_vx'])}, y {_num(tl['exp_slope_vy'])}; kurtosis "
            f"x {_num(tl['kurtosis_vx'])}, y {_num(tl['kurtosis_vy'])}"
        )
    for note in s.get("notes", []):
        lines.append(f"note: {note}")
    for w in s.get("warnings", []):
        lines.append(f"WARNING: {w}")
    prov = {k: v for k, v in (s.get("provenance") or {}).items() if v is not None}
    if prov:  # where the result came from (issue 13)
        lines.append("provenance")
        lines.extend(f"  {k:<18}{v}" for k, v in prov.items())
    return "\n".join(lines)


JSON_KEYS = (
    "t0",
    "E0",
    "t_jam",
    "sigma_exponent",
    "sigma_exponent_ci",
    "gamma",
    "gamma_ci",
    "phi0",
    "a_cm",
    "v0_cm_s",
    "n_pairs",
)


#: the plots :func:`granpiv.figures.analysis.write_plots` writes, without suffix (checked by a test)
ANALYSIS_PLOTS = (
    "energy_linear",
    "energy_log",
    "sigma_tau",
    "late_decay",
    "P_vx",
    "P_vy",
    "montage",
)


def check_plots(plots_dir, *, overwrite: bool, inputs=(), fmt: str = "png") -> None:
    """Refuse a plot folder that is (inside) an input or holds plots, unless ``overwrite``."""
    from granpiv.io.safe import check_folder_output

    names = [f"{n}.{fmt}" for n in ANALYSIS_PLOTS]
    check_folder_output(plots_dir, names=names, overwrite=overwrite, inputs=inputs)


def write_plots(path, plots_dir, *, fmt: str = "png", overwrite: bool = True) -> list:
    """The plots of result ``path`` into ``plots_dir`` (png, pdf or svg), each naming its run;
    each file written atomically (rendered beside, moved into place when all are done).
    Returns the final paths."""
    from pathlib import Path

    from granpiv.analysis.results import read_result
    from granpiv.errors import FormatError
    from granpiv.figures.analysis import write_plots as _write
    from granpiv.io.results import open_result
    from granpiv.io.safe import atomic_files

    with open_result(path) as f:
        try:
            res = read_result(f)
        except (KeyError, ValueError, TypeError, OSError) as exc:
            raise FormatError(
                f"{path}: damaged result file ({type(exc).__name__}: {exc})"
            ) from None
    with atomic_files(plots_dir, overwrite=overwrite) as tmp:
        names = [p.name for p in _write(res, tmp, fmt=fmt)]
    return [Path(plots_dir) / n for n in names]


@click.command(name="report")
@click.argument("result", type=click.Path(dir_okay=False))
@click.option(
    "--plots",
    "plots",
    type=click.Path(file_okay=False),
    default=None,
    help="Write the plots into this folder (in --plot-format).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@plot_format_option()
@overwrite_option("Replace plots already in the --plots folder.")
def command(
    result: str, plots: str | None, as_json: bool, plot_format: str, overwrite: bool
) -> None:
    """Summary (and plots) of a finished RESULT.h5, without recomputing (also of an
    ENSEMBLE.h5 from ``granpiv ensemble`` and a TWIN.h5 from ``granpiv twin``).

    JSON keys: t0 [s, video clock], E0 [white px cm^2/s^2], t_jam [s from t0],
    sigma_exponent, sigma_exponent_ci, gamma, gamma_ci, phi0, a_cm [cm],
    v0_cm_s [cm/s], n_pairs; "warnings": a list of sentences, each naming a quantity the
    input cannot support ([] when none); plus the details under "details".
    """
    from granpiv.analysis.results import summary
    from granpiv.campaign.ensemble import is_ensemble, report_ensemble
    from granpiv.errors import FormatError
    from granpiv.io.results import open_result
    from granpiv.io.safe import check_input_file

    check_input_file(result, what="result")  # a FIFO or a device would be read forever
    if is_ensemble(result):  # granpiv ensemble's file (issue 13)
        return report_ensemble(
            result, as_json=as_json, plots=plots, echo=click.echo, overwrite=overwrite,
            fmt=plot_format,
        )  # fmt: skip
    from granpiv.cli.twin import is_twin, report_twin

    if is_twin(result):  # granpiv twin's file (issue 14)
        return report_twin(result, as_json=as_json, plots=plots, overwrite=overwrite,
                           fmt=plot_format)  # fmt: skip
    if plots:
        check_plots(plots, overwrite=overwrite, inputs=[result], fmt=plot_format)
    with open_result(result) as f:
        try:
            s = summary(f)
        except (KeyError, ValueError, TypeError, OSError) as exc:  # a damaged or foreign result
            raise FormatError(
                f"{result}: damaged result file ({type(exc).__name__}: {exc})"
            ) from None
    if as_json:
        out = {k: s[k] for k in JSON_KEYS}
        out["warnings"] = list(s.get("warnings", []))
        out["details"] = {k: v for k, v in s.items() if k not in (*JSON_KEYS, "warnings")}
        click.echo(json.dumps(out, indent=2))
    else:
        click.echo(format_summary(s))
    if plots:
        paths = write_plots(result, plots, fmt=plot_format, overwrite=overwrite)
        if not as_json:
            click.echo(f"plots: {len(paths)} {plot_format.upper()} files in {plots}")

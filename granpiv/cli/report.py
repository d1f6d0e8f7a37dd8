"""``granpiv report RESULT.h5``: summary and plots of a finished result, no recomputation."""

from __future__ import annotations

import json

import click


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


def write_plots(path, plots_dir) -> list:
    from granpiv.figures.analysis import write_plots as _write
    from granpiv.io.results import open_result, read_plot_data

    with open_result(path) as f:
        data = read_plot_data(f)
    return _write(data, plots_dir)


@click.command(name="report")
@click.argument("result", type=click.Path(dir_okay=False))
@click.option(
    "--plots",
    "plots",
    type=click.Path(file_okay=False),
    default=None,
    help="Write the PNG plots into this folder.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def command(result: str, plots: str | None, as_json: bool) -> None:
    """Summary (and plots) of a finished RESULT.h5, without recomputing.

    JSON keys: t0 [s, video clock], E0 [white px cm^2/s^2], t_jam [s from t0],
    sigma_exponent, sigma_exponent_ci, gamma, gamma_ci, phi0, a_cm [cm],
    v0_cm_s [cm/s], n_pairs; plus the details under "details".
    """
    from granpiv.campaign.ensemble import is_ensemble, report_ensemble
    from granpiv.io.results import open_result, summary

    if is_ensemble(result):  # granpiv ensemble's file (issue 13)
        return report_ensemble(result, as_json=as_json, plots=plots, echo=click.echo)
    with open_result(result) as f:
        s = summary(f)
    if as_json:
        out = {k: s[k] for k in JSON_KEYS}
        out["details"] = {k: v for k, v in s.items() if k not in JSON_KEYS}
        click.echo(json.dumps(out, indent=2))
    else:
        click.echo(format_summary(s))
    if plots:
        paths = write_plots(result, plots)
        if not as_json:
            click.echo(f"plots: {len(paths)} PNG files in {plots}")

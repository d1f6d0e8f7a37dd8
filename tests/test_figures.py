"""``granpiv figures``: the quick path writes PNGs, and the data behind them obey physics.

The MD-only figure (binary collisions, Fig. 2) and the pipeline figures (energy, Σ, P(v):
Figs. 4, 6a, 8) are built from scaled-down systems; the assertions are on the numbers the
figures show: conservation laws, Σ ≥ 0 and growing after contact, E_R ≪ E_T before contact,
PIV's E_T/E0 close to the truth's before contact, distributions normalized.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from granpiv.errors import InputError
from granpiv.figures import experiment as X
from granpiv.figures import paper_data as D

#: Momentum and angular momentum of free binary collisions are conserved to round-off.
CONSERVATION_RTOL = 1e-9
#: The paper's dry-ice collisions keep E_final/E_initial in 0.1–0.6; the MD model (A = 10,
#: β = 1, μ = 0.5) at 30–80 cm/s and random impact parameters must be dissipative, not absurd.
ENERGY_RATIO_RANGE = (0.02, 0.9)
#: Before contact, rotational energy is (numerically) absent: E_R / E_T below this.
ROTATION_BEFORE_CONTACT = 1e-3
#: After the clusters have jammed, most translational energy is gone (the paper: > 90 %).
SIGMA_AFTER_JAM = 0.6
#: PIV's E_T/E0 on the pre-contact plateau is 1 within this (PIV vs itself: noise only).
PLATEAU_TOL = 0.15
#: Densities integrate to 1 over the bins.
NORM_TOL = 1e-9

# A tiny experiment: two clusters of 12 disks on a 24 cm plate, 0.5 s of video after contact.
TINY = dataclasses.replace(
    D.QUICK_SPECS.experiment,
    n_per_cluster=14,
    box_cm=24.0,
    image_px=320,
    gap_cm=5.0,
    duration_s=0.6,
    seeds=(3,),
    dense_s=0.2,
)


@pytest.fixture(scope="module")
def binary():
    return D.binary_collisions(D.BinarySpec(n=6, seed=11))


def test_binary_collisions_conserve_momentum_and_angular_momentum(binary):
    p0, p1 = binary["p_initial"], binary["p_final"]
    scale = np.abs(p0).max()
    assert np.abs(p1 - p0).max() <= CONSERVATION_RTOL * scale
    L0, L1 = binary["L_initial"], binary["L_final"]
    assert np.abs(L1 - L0).max() <= CONSERVATION_RTOL * np.abs(L0).max()
    # the collisions really happened and ended: energy was lost, the disks separated
    lo, hi = ENERGY_RATIO_RANGE
    assert np.all((binary["energy_ratio"] > lo) & (binary["energy_ratio"] < hi))
    assert np.all(binary["contacts_final"] == 0)
    assert np.all((binary["speed"] >= 30) & (binary["speed"] <= 80))


def test_binary_figure_png(binary, tmp_path):
    from granpiv.figures.paper import fig_binary

    p = tmp_path / "b.png"
    fig_binary(binary).savefig(p, dpi=60)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    root = tmp_path_factory.mktemp("exp")
    (data,) = X.experiments(TINY, root, jobs=1)
    return data


def test_experiment_simulation_physics(experiment):
    s = experiment["sim"]
    t = s["time"]
    pre = t < 0
    assert pre.any() and (~pre).any()
    # no rotation before contact; energy only decreases after it (no driving)
    assert np.max(s["E_R"][pre] / s["E_T"][pre]) < ROTATION_BEFORE_CONTACT
    sigma = 1.0 - s["E_T"] / s["E0"]
    after = t >= 0
    assert np.all(sigma[after] >= -1e-9)
    # Σ grows early: larger at t_jam than at the first tenth of it, and large after jamming
    tj = float(s["t_jam"])
    assert np.isfinite(tj) and tj > 0
    early = sigma[np.argmin(np.abs(t - 0.1 * tj))]
    at_jam = sigma[np.argmin(np.abs(t - tj))]
    assert at_jam > early
    assert sigma[-1] > SIGMA_AFTER_JAM
    # v0 measured from the MD is the cluster speed we set (noise averages out)
    assert abs(float(s["v0"]) - TINY.v0_cm_s) < 0.1 * TINY.v0_cm_s


def test_experiment_piv_result_matches_simulation(experiment):
    r = experiment["result"]
    en = r["energy"]
    pre = en["time"] < 0
    assert pre.sum() >= 2
    assert np.all(np.abs(en["E_T_norm"][pre] - 1.0) < PLATEAU_TOL)
    # PIV's contact instant is within two frames of the MD's
    t0_md = float(experiment["sim"]["t_contact_video"])
    assert abs(float(en["attrs"]["t0"]) - t0_md) <= 2.0 / TINY.fps + 1e-9
    # PIV sees the same energy loss as the MD at the end of the video
    s = experiment["sim"]
    end_md = s["E_T"][-1] / s["E0"]
    assert abs(en["E_T_norm"][-1] - end_md) < 0.15
    di = r["distributions"]
    widths = np.diff(di["edges_vx"])
    for P in (di["P_vx"], di["P_vy"]):
        assert np.allclose((P * widths).sum(axis=1), 1.0, atol=NORM_TOL)


def test_pipeline_figures_and_their_data(experiment, tmp_path):
    from granpiv.figures import paper as F

    exps = [experiment]
    sd = F.sigma_data(exps)
    ok = np.isfinite(sd["mean"])
    assert np.all(sd["mean"][ok] >= -1e-9)
    dd = F.distribution_data(exps)
    w = np.diff(dd["edges"])
    assert np.allclose((dd["sim_vx"] * w).sum(axis=1), 1.0, atol=1e-6)
    for name, fig in (
        ("energy", F.fig_energy(exps)),
        ("sigma_frames", F.fig_frames(experiment)),
        ("dist", F.fig_distributions(exps)),
        ("montage", F.fig_montage(experiment)),
    ):
        p = tmp_path / f"{name}.png"
        fig.savefig(p, dpi=50)
        assert p.stat().st_size > 1000


def test_experiment_cache_is_reused(experiment):
    folder = experiment["folder"]
    mtime = (folder / "result.h5").stat().st_mtime_ns
    (again,) = X.experiments(TINY, folder.parent, jobs=1)
    assert (folder / "result.h5").stat().st_mtime_ns == mtime
    assert np.array_equal(again["sim"]["E_T"], experiment["sim"]["E_T"])


def test_common_grid_stats_against_direct_computation():
    grid = np.geomspace(0.1, 1.0, 7)
    xs = [grid, grid]
    ys = [grid**1.5, 3 * grid**1.5]
    mean, sd, lo, hi, count = D.common_grid_stats(xs, ys, grid)
    assert np.allclose(mean, 2 * grid**1.5)
    assert np.allclose(sd, np.std([ys[0], ys[1]], axis=0, ddof=1))
    assert np.allclose(lo, ys[0]) and np.allclose(hi, ys[1])
    assert np.all(count == 2)


def test_cli_binary_only_writes_png_and_summary(tmp_path, monkeypatch):
    from granpiv.cli import cli
    from granpiv.figures import paper as F

    small = D.FigureSpecs(binary=D.BinarySpec(n=3))
    real = F.make_figures
    monkeypatch.setattr(F, "make_figures", lambda out, **kw: real(out, **kw, specs=small))
    res = CliRunner().invoke(cli, ["figures", "--out", str(tmp_path), "--only", "binary"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "fig2_binary_collisions.png").exists()
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["binary"]["n"] == 3
    assert s["binary"]["max_momentum_error"] < 1e-9


def test_unknown_figure_name_is_one_clear_error():
    from granpiv.figures.paper import parse_only

    with pytest.raises(InputError, match="did you mean 'sigma'"):
        parse_only("sigam")


def test_data_module_does_not_import_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, granpiv.figures.paper_data as d; "
        "d.binary_collisions(d.BinarySpec(n=1)); "
        "sys.exit('matplotlib' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0


#: A planar front sweeping a circular cluster's cap gives Σ ∝ t^{3/2} (DESIGN §6); a small,
#: fast cluster bends the power law, so the measured exponent only has to lie in this band.
CIRCLE_EXPONENT_BAND = (1.0, 1.8)


def test_circular_cluster_sigma_follows_a_power_law_near_three_halves():
    spec = dataclasses.replace(D.QUICK_SPECS.ellipse, n_per_cluster=150, n_snapshots=50)
    run = D.ellipse_run(spec, 1.0, threads=1)
    sigma = run["sigma"]
    assert np.all(sigma >= -1e-9) and np.all(sigma <= 1.0)
    fit = D.ellipse_exponent(run)
    lo, hi = CIRCLE_EXPONENT_BAND
    assert lo < fit.exponent < hi
    # the jammed share grows with Σ and most of the clusters end jammed
    assert run["jammed_share"][-1] > 0.8
    assert np.all(run["E_R"] < 0.2)

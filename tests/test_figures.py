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


def test_library_code_does_not_print():
    import ast
    from pathlib import Path

    import granpiv.figures

    for p in Path(granpiv.figures.__file__).parent.glob("*.py"):
        calls = [
            n for n in ast.walk(ast.parse(p.read_text()))
            if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "print"
        ]  # fmt: skip
        assert not calls, f"{p.name} calls print"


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


#: PIV's E_T of a pair against the truth of what the pair can see (each disk's displacement
#: over the pair), with the paper config (16/8 windows): issue 5's bounds for the ``paper``
#: preset, measured on sample_frames/ (tests/piv/test_collision_energy.py).
BEFORE_TOL = 0.05
AFTER_TOL = 0.25


def test_experiment_piv_result_matches_simulation(experiment):
    from granpiv.synth.truth import pair_truth, read_collision_truth

    r = experiment["result"]
    en = r.energy
    pre = en.time < 0
    assert pre.sum() >= 2
    # PIV's contact instant is within two frames of the MD's
    t0_md = float(experiment["sim"]["t_contact_video"])
    t0 = float(en.t0)
    assert abs(t0 - t0_md) <= 2.0 / TINY.fps + 1e-9
    # every pair's E_T (absolute units) against the pair truth, to the last pair of the video
    pt = pair_truth(read_collision_truth(experiment["folder"] / "truth.h5"))
    tv = np.asarray(en.time) + t0
    idx = np.array([int(np.argmin(np.abs(pt.t_mid - x))) for x in tv])
    assert np.allclose(pt.t_mid[idx], tv, atol=1e-9)
    ratio = np.asarray(en.E_T) / pt.energy[idx]
    before = pt.t_mid[idx] < pt.t0 - 0.5 * pt.dt  # both frames before the contact frame
    assert before.sum() >= 2
    assert np.all(np.abs(ratio[before] - 1.0) <= BEFORE_TOL)
    assert np.all(np.abs(ratio[~before] - 1.0) <= AFTER_TOL)
    di = r.distributions
    widths = np.diff(di.edges_vx)
    for P in (di.P_vx, di.P_vy):
        assert np.allclose((P * widths).sum(axis=1), 1.0, atol=NORM_TOL)


def test_experiments_are_analysed_with_exactly_the_paper_config(experiment):
    from granpiv.figures.paper import experiments_summary
    from granpiv.pipeline import load_config

    s = json.loads(json.dumps(experiments_summary([experiment])))
    want = json.loads(json.dumps(load_config("paper")[0]))
    assert s["config"] == want
    assert s["data"] == "synthetic experiments"
    e = s["experiments"][0]
    for key in ("t_jam", "t_jam_front", "sigma_exponent", "gamma", "E_T_norm_md_start"):
        assert key in e
    assert {"range", "exponent", "ci"} <= set(s["sigma_exponent_band"][0])
    assert {"range", "exponent", "ci"} <= set(s["gamma_band"][0])


#: E_T/E0 of a simulation before the contact instant: the clusters fly freely (only the 3 %
#: velocity noise can make neighbours touch), so E_T is E0 to well within this (issue 16).
START_TOL = 0.005
#: The contact instant from straight-line flight is exact up to round-off in the gap (σ).
CONTACT_GAP_TOL = 1e-9


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_simulated_energy_starts_at_one_at_the_exact_contact_instant(seed):
    from granpiv.synth.truth import inter_cluster_gap

    # the paper's stiffness (c = 3e5 cm/s): a first contact lasts ~20 µs, far below 1 ms
    spec = dataclasses.replace(TINY, c_cm_s=3.0e5, duration_s=0.03, dense_s=0.03, seeds=(seed,))
    sim = X.simulate_experiment(spec, seed)
    tr = sim.traj
    kc = sim.k_contact
    assert tr.time[kc] == sim.t_contact
    assert abs(sim.contact_gap) < CONTACT_GAP_TOL
    gaps = inter_cluster_gap(tr.positions[:kc], sim.n_left, 2.0)
    assert np.all(gaps > 0)  # no sample before the instant has the clusters touching
    e = tr.E_T / tr.E_T[kc]
    assert np.all(np.abs(e[:kc] - 1.0) < START_TOL)
    # at the next millisecond sample the collision has begun (energy lost)
    assert e[kc + 1 :].min() < 1.0 - START_TOL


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


#: A planar front sweeping a convex cluster removes Σ in proportion to the swept area: a slab
#: of constant cross-section gives exponent 1, a circle's cap A(h) ∝ h^{3/2} as h → 0 and
#: less deeper in (1.435 over h/a ∈ [0.1, 1], the fit window FIT_SWEEP); so a circular
#: cluster's exponent lies in (1, 3/2).  Small clusters (150 disks) measure 1.2–1.36 here:
#: the paper-scale test of 3/2 (5000 disks, issue 16 section 4) is not a unit test.
SLAB_EXPONENT = 1.0
CAP_EXPONENT_LIMIT = 1.5


def test_circular_cluster_sigma_grows_between_a_slab_and_a_cap():
    spec = dataclasses.replace(D.QUICK_SPECS.ellipse, n_per_cluster=150, n_snapshots=50)
    run = D.ellipse_run(spec, 1.0, threads=1)
    sigma = run["sigma"]
    assert np.all(sigma >= -1e-9) and np.all(sigma <= 1.0)
    fit = D.ellipse_exponent(run)
    assert fit.exponent_ci[0] > SLAB_EXPONENT
    assert fit.exponent_ci[1] < CAP_EXPONENT_LIMIT
    # the jammed share grows with Σ and most of the clusters end jammed
    assert run["jammed_share"][-1] > 0.8
    assert np.all(run["E_R"] < 0.2)


def test_figure_registry_drives_the_cli_help_and_the_makers():
    from granpiv.cli import cli
    from granpiv.figures import paper as F
    from granpiv.figures.registry import FIGURES

    res = CliRunner().invoke(cli, ["figures", "--help"], terminal_width=2000)
    assert res.exit_code == 0
    for f in FIGURES:
        assert f.name in res.output
        assert callable(getattr(F, f.maker))
    assert F.parse_only(None) == [f.name for f in FIGURES]


def test_result_stores_both_t_jam_and_the_front_one_matches_the_figures(experiment, tmp_path):
    from granpiv.analysis.results import summary
    from granpiv.figures import measures as M
    from granpiv.pipeline import analyze_video, load_config

    ja = experiment["result"].jamming
    assert str(ja.t_jam_definition) == "share"
    assert float(ja.t_jam) == float(ja.t_jam_share)
    assert float(ja.t_jam_front) == pytest.approx(M.piv_t_jam_front(experiment), rel=1e-12)
    # the paper's definition selected: it becomes the result's t_jam
    cfg, text = load_config("paper", overrides={"jamming": {"t_jam": "front"}})
    out = tmp_path / "front.h5"
    analyze_video(experiment["folder"] / "video.cine", out=out, config=cfg, config_text=text,
                  jobs=1)  # fmt: skip
    s = summary(out)
    assert s["t_jam_definition"] == "front"
    assert s["t_jam"] == pytest.approx(float(ja.t_jam_front), rel=1e-12)
    assert s["t_jam_front"] == s["t_jam"]


def test_unknown_t_jam_definition_is_refused():
    from granpiv.errors import ConfigError
    from granpiv.pipeline import load_config

    with pytest.raises(ConfigError, match="jamming.t_jam"):
        load_config(None, overrides={"jamming": {"t_jam": "sweep"}})


def test_figures_from_analysed_results_are_labelled_experiments(experiment, tmp_path, capsys):
    from granpiv.cli import cli
    from granpiv.pipeline import load_config

    res = experiment["folder"] / "result.h5"  # a synthetic .cine analysed with -c paper
    out = tmp_path / "figs"
    r = CliRunner().invoke(cli, ["figures", "--out", str(out), "--only",
                                 "energy,montage,decay,distributions", "--experiments",
                                 str(res), str(res)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "figures ..." in r.stderr and "4/4" in r.stderr  # granpiv.progress, counted
    for name in ("fig4_energy.png", "fig5_velocity_montage.png", "fig7_late_decay.png",
                 "fig8_distributions.png"):  # fmt: skip
        assert (out / name).stat().st_size > 1000
    s = json.loads((out / "summary.json").read_text())
    assert s["data"] == "experiments"
    assert s["config"] == json.loads(json.dumps(load_config("paper")[0]))
    assert len(s["experiments"]) == 2 and s["experiments"][0]["E_T_norm_md_start"] is None
    assert s["experiments"][0]["t_jam"] == experiment["result"].summary["t_jam"]
    # Fig. 3 needs a synthetic run's frames and MD: one line, exit 1
    from granpiv.cli import main

    assert main(["figures", "--out", str(out), "--only", "frames", "--experiments", str(res)]) == 1
    assert "synthetic" in capsys.readouterr().err
    assert main(["figures", "--out", str(out), str(res)]) == 2  # results without --experiments
    assert "--experiments" in capsys.readouterr().err


def test_residual_energy_is_e_norm_at_t_jam_and_sweep_time_follows_the_formula(experiment):
    from granpiv.analysis.jamming import PHI_J
    from granpiv.figures import measures as M

    r = M.residual_energy([experiment])
    en = experiment["result"].energy
    tj = M.t_jam_of(experiment, "share", "piv")
    k = int(np.searchsorted(en.time, tj))
    lo, hi = sorted((en.E_T_norm[k - 1], en.E_T_norm[k]))
    assert lo <= r["experiments"]["piv_share"]["each"][0] <= hi  # interpolated between pairs
    assert r["n_disks_per_run"] == [2 * TINY.n_per_cluster]
    ja = experiment["result"].jamming
    want = 2 * ja.a * (PHI_J - ja.phi0) / (PHI_J * ja.v0_com)
    if ja.phi0 < PHI_J:
        assert M.sweep_time(experiment) == pytest.approx(want, rel=1e-6)


def test_prefactor_verdict_names_the_closer_power_with_its_numbers():
    from granpiv.figures.paper import prefactor_verdict

    t = np.geomspace(1.0, 100.0, 30)
    base = {"v0": 1e-3, "a": 10.0, "phi0": 0.71, "t_sweep": 100.0, "aspect": 1.0,
            "initial_positions": np.zeros((40, 2))}  # fmt: skip
    from granpiv.analysis.jamming import sigma_prediction

    runs = []
    for p in (1.5, 1.5):  # data made from the 3/2 form
        s = sigma_prediction(t, v0=1e-3, a=10.0, phi0=0.71, density_exponent=p)
        runs.append({**base, "time": t, "sigma": s})
    v = prefactor_verdict(runs)
    assert "power 1.5" in v.split(":")[0] and "0.000" in v and "2 of 2" in v


def test_sigma_study_runs_small_resumes_from_its_cache_and_states_a_verdict(tmp_path):
    from granpiv.figures.study import run_study

    spec = dataclasses.replace(D.QUICK_SPECS.ellipse, n_per_cluster=60, n_snapshots=40,
                               aspects=(1.0,))  # fmt: skip
    res = run_study("sigma", tmp_path, seeds=2, spec=spec)
    g = res["geometries"][0]
    assert g["seeds"] == 2
    d = g["rms_difference_1_minus_1.5"]
    r1, r15 = g["rms_log10_power_1"]["mean"], g["rms_log10_power_1.5"]["mean"]
    assert d["mean"] == pytest.approx(r1 - r15, rel=1e-9, abs=1e-12)
    assert d["ci"][0] <= d["mean"] <= d["ci"][1]
    assert "favours the power" in res["verdict"] or "does not decide" in res["verdict"]
    assert g["favours"] in res["verdict"]
    assert (tmp_path / "study_sigma.png").stat().st_size > 1000
    cached = sorted((tmp_path / "data").rglob("*.npz"))
    assert len(cached) == 2
    mtimes = [p.stat().st_mtime_ns for p in cached]
    again = run_study("sigma", tmp_path, seeds=2, spec=spec)  # resumes: nothing recomputed
    assert [p.stat().st_mtime_ns for p in cached] == mtimes
    assert again["geometries"] == res["geometries"]


def _campaign_folder(experiment, tmp_path):
    """A `granpiv batch`-like folder: two finished results (copies of the fixture's)."""
    import shutil

    d = tmp_path / "campaign"
    d.mkdir()
    for name in ("a", "b"):
        shutil.copy(experiment["folder"] / "result.h5", d / f"{name}.result.h5")
    return d


def test_figures_from_a_campaign_folder_hold_the_ensemble_and_every_summary_key(
    experiment, tmp_path
):
    from granpiv.cli import cli

    camp = _campaign_folder(experiment, tmp_path)
    out = tmp_path / "figs"
    r = CliRunner().invoke(cli, ["figures", "--out", str(out), "--only", "energy,decay",
                                 "--campaign", str(camp)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert (out / "fig4_energy.png").stat().st_size > 1000
    s = json.loads((out / "summary.json").read_text())
    assert s["data"] == "experiments" and len(s["experiments"]) == 2
    for key in ("config", "sigma_exponent_band", "gamma_band", "prefactor_verdict",
                "residual_energy"):  # fmt: skip
        assert key in s, key
    for key in ("t_jam", "t_jam_front", "sigma_exponent", "gamma", "E_T_norm_md_start"):
        assert key in s["experiments"][0], key
    assert "not computed" in s["prefactor_verdict"]  # no ellipse runs, no study: said so
    ens = s["ensemble"]
    assert ens["n_members"] == 2
    # two copies of one result: the ensemble's t_jam is that result's, with no spread
    assert ens["t_jam_mean"] == pytest.approx(s["experiments"][0]["t_jam"], rel=1e-12)
    assert ens["t_jam_sd"] == pytest.approx(0.0, abs=1e-12)
    for band in s["gamma_band"] + s["sigma_exponent_band"]:
        assert {"range", "exponent", "ci"} <= set(band)


def test_figures_with_twins_use_the_twin_command_and_cache_its_file(experiment, tmp_path):
    from granpiv.cli import cli

    res = experiment["folder"] / "result.h5"
    cfg = tmp_path / "twin.toml"
    cfg.write_text("[md]\nc_cm_per_s = 3.0e4\n")  # the tiny experiment's softer material
    out = tmp_path / "figs"
    args = ["figures", "--out", str(out), "--only", "energy", "--experiments", str(res),
            "--twins", "--twin-config", str(cfg)]  # fmt: skip
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    (tw,) = s["twins"]
    from granpiv.synth.twin import read_twin

    d = read_twin(tw)  # a real `granpiv twin` file
    assert d["attrs"]["result"] == str(res)
    e = s["experiments"][0]
    # before contact nothing dissipates: the twin's E_T/E0 at the last frame before t0 is ~1
    assert e["E_T_norm_md_start"] == pytest.approx(1.0, abs=0.01)
    assert e["t_jam_md"] == pytest.approx(float(d["twin"]["attrs"]["t_jam"]))
    mtime = __import__("os").stat(tw).st_mtime_ns
    r = CliRunner().invoke(cli, [*args, "--overwrite"])
    assert r.exit_code == 0, r.output
    assert __import__("os").stat(tw).st_mtime_ns == mtime  # reused, not recomputed


def test_sim_label_names_twins_and_data_label_names_synthetic_runs(experiment):
    from granpiv.figures.paper import data_label, sim_label

    assert data_label([experiment]) == "synthetic experiments"
    assert sim_label([experiment]) == "direct simulations (MD)"
    real = {**experiment, "synthetic": False, "sim": {**experiment["sim"], "kind": "twin"}}
    assert data_label([real]) == "experiments"
    assert sim_label([real]).startswith("twins")


def test_residual_study_reads_e_norm_at_each_t_jam_and_resumes(tmp_path):
    from granpiv.figures import measures as M
    from granpiv.figures.study import run_study

    spec = dataclasses.replace(D.QUICK_SPECS.ellipse, n_per_cluster=60, n_snapshots=40,
                               aspects=(1.0,))  # fmt: skip
    res = run_study("residual", tmp_path, seeds=2, spec=spec, experiment_spec=TINY)
    small, ell = res["systems"]
    assert small["n_disks"] == 2 * TINY.n_per_cluster and small["runs"] == 2
    assert ell["n_disks"] == 120 and ell["runs"] == 2
    for row, keys in ((small, ("at_t_jam_share", "at_t_jam_front")),
                      (ell, ("at_t_jam_share", "at_t_sweep_predicted"))):  # fmt: skip
        for k in keys:
            st = row[k]
            assert st["n"] == 2 and 0.0 < st["mean"] < 1.0  # energy left, less than E0
            assert st["range"][0] <= st["mean"] <= st["range"][1]
    # the MD runs hold the truth: the table is E_T/E0 interpolated at each run's t_jam
    (p,) = [q for q in (tmp_path / "data").rglob("md-1.npz")]
    with np.load(p) as z:
        want = M.residual_at(z["time"], z["E_T_norm"], float(z["t_jam"]))
    assert small["at_t_jam_share"]["each"][0] == pytest.approx(want, rel=1e-12)
    assert "5-20 %" in res["verdict"]
    mt = {q: q.stat().st_mtime_ns for q in (tmp_path / "data").rglob("*.npz")}
    again = run_study("residual", tmp_path, seeds=2, spec=spec, experiment_spec=TINY)
    assert {q: q.stat().st_mtime_ns for q in mt} == mt and again["systems"] == res["systems"]


def test_gamma_study_of_experiments_states_each_gamma_and_the_band(experiment):
    from granpiv.figures.study import gamma_study

    res = gamma_study([experiment, experiment])
    g = experiment["result"].summary["gamma"]
    assert res["gamma_each"] == [g, g]
    if g is not None:
        assert res["gamma"]["mean"] == pytest.approx(g)
    assert {b["source"] for b in res["gamma_band"]} == {"piv", "md"}
    assert "1.8 +- 0.2" in res["verdict"]


@pytest.mark.slow
def test_study_on_a_dask_local_cluster_equals_the_serial_study(tmp_path):
    pytest.importorskip("distributed")
    from granpiv.figures.study import run_study

    spec = dataclasses.replace(D.QUICK_SPECS.ellipse, n_per_cluster=40, n_snapshots=30,
                               aspects=(1.0,))  # fmt: skip
    serial = run_study("sigma", tmp_path / "a", seeds=2, spec=spec)
    dask = run_study("sigma", tmp_path / "b", seeds=2, spec=spec, scheduler="local", jobs=2)
    assert dask["geometries"] == serial["geometries"]  # the MD is deterministic per seed


@pytest.mark.parametrize(
    "args, words",
    [
        (["--scheduler", "local"], "--study"),
        (["--twins"], "--experiments"),
        (["--campaign", "."], "results"),  # a folder without finished results: one line
    ],
    ids=["scheduler-without-study", "twins-without-results", "empty-campaign"],
)
def test_figures_option_misuse_is_one_clear_line(args, words, tmp_path, monkeypatch, capsys):
    from granpiv.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["figures", "--out", str(tmp_path / "o"), *args]) != 0
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err

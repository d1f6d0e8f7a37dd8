"""Warnings on numbers the input cannot support, and the settings refused (issue 10)."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from granpiv.analysis.warnings import (
    MIN_DECAY_FACTOR,
    MIN_DECAY_POINTS,
    MIN_KURTOSIS_WINDOWS,
    analysis_warnings,
    decay_warnings,
    distribution_time_warnings,
    fit_warnings,
    kurtosis_warnings,
    settings_errors,
    tail_warnings,
)
from granpiv.cli import main
from granpiv.errors import ConfigError
from granpiv.pipeline import analyze_video, load_config
from tests.helpers.toy import ArraySource, make_toy


def test_a_fit_whose_interval_contains_zero_or_exceeds_its_value():
    # the example: gamma = 0.58 [-0.003, 1.17]
    (w,) = fit_warnings("late decay gamma", 0.58, (-0.003, 1.17))
    assert "late decay gamma" in w and "contains 0" in w
    (w,) = fit_warnings("Sigma exponent", 1.0, (0.3, 1.5))  # width 1.2 > 1.0
    assert "Sigma exponent" in w and "wider than the value" in w
    assert fit_warnings("Sigma exponent", 1.25, (1.10, 1.39)) == []  # the paper-like case
    assert fit_warnings("gamma", float("nan"), (0.1, 0.2)) == []  # failed fits: notes say why
    assert fit_warnings("gamma", 1.0, (float("nan"), float("nan"))) == []


def test_a_late_decay_range_too_short_or_too_sparse():
    ws = decay_warnings(1.2, (0.05, 0.12), 30)  # a factor 2.4 < 3
    assert len(ws) == 1 and "factor 2.4" in ws[0] and "late decay gamma" in ws[0]
    assert decay_warnings(1.2, (0.05, 0.05 * MIN_DECAY_FACTOR), MIN_DECAY_POINTS) == []
    ws = decay_warnings(1.2, (0.05, 5.0), MIN_DECAY_POINTS - 1)
    assert len(ws) == 1 and f"{MIN_DECAY_POINTS - 1} points" in ws[0]
    # the example: gamma = -0.07 from a 0.3 s video
    ws = decay_warnings(-0.07, (0.1, 0.25), 5)
    assert len(ws) == 3 and any("does not decay" in w for w in ws)


def test_a_distribution_time_outside_the_video_says_which_time_was_used():
    t = np.arange(-0.05, 0.3, 0.01)
    ws = distribution_time_warnings([-np.inf, 0.1, 9.0, -2.0], t, 0.01)
    assert len(ws) == 2
    assert "9 s" in ws[0] and "0.29 s was used" in ws[0]
    assert "-2 s" in ws[1] and "-0.05 s was used" in ws[1]
    assert distribution_time_warnings([0.295], t, 0.01) == []  # within half a frame


def test_tail_fits_before_contact_and_rising_tails():
    ws = tail_warnings([-0.005, 0.5, 0.7], {"vx": [17.1, -1.6, 0.4], "vy": [np.nan, -2.9, -3]})
    assert len(ws) == 2
    assert "P(vx) at t = -0.005 s" in ws[0] and "pre-contact" in ws[0]
    assert "P(vx) at t = +0.7 s" in ws[1] and "not a decaying tail" in ws[1]


def test_a_kurtosis_carried_by_a_few_windows_is_flagged():
    # the experiment film's pre-contact P(vy): a spike at 0 and one window off it
    ws = kurtosis_warnings(
        [-0.005, 0.5],
        {"vx": [1.0, 3.5], "vy": [4.44e3, 8.1]},
        {"vx": [1424, 158], "vy": [1.0, 9.9]},
    )
    assert len(ws) == 2
    assert "P(vy) at t = -0.005 s (4.44e+03)" in ws[0] and "1.0 window(s)" in ws[0]
    assert "P(vy) at t = +0.5 s (8.1)" in ws[1]
    assert kurtosis_warnings([0.5], {"vy": [8.0]}, {"vy": [MIN_KURTOSIS_WINDOWS]}) == []
    assert kurtosis_warnings([0.5], {"vy": [np.nan]}, {"vy": [1.0]}) == []  # nothing printed
    assert kurtosis_warnings([0.5], {"vy": [8.0]}, {}) == []  # an older file: not known
    ws = analysis_warnings(
        tail_times=[-0.01, 0.5], tail_kurtosis={"vy": [900.0, 8.0]},
        kurtosis_support={"vy": [2.0, 300.0]},
    )  # fmt: skip
    assert len(ws) == 1 and "kurtosis of P(vy) at t = -0.01 s" in ws[0]


def test_no_warning_when_all_is_well():
    t = np.linspace(-0.1, 3.0, 311)
    assert (
        analysis_warnings(
            sigma_exponent=0.77,
            sigma_exponent_ci=(0.68, 0.86),
            gamma=1.25,
            gamma_ci=(1.10, 1.39),
            decay_fit_range=(0.1, 2.9),
            decay_n=12,
            front_speeds={"front speed left": (60.0, (55.0, 66.0))},
            requested_times=[-np.inf, 0.5, 2.0],
            pair_times=t,
            dt=0.01,
            tail_times=[-0.05, 0.5, 2.0],
            tail_slopes={"vx": [np.nan, -2.0, -3.0]},
        )
        == []
    )


def test_settings_the_method_cannot_work_with():
    (e,) = settings_errors(window=16, step=40)
    assert "step = 40" in e and "window = 16" in e
    assert settings_errors(window=16, step=16) == []
    (e,) = settings_errors(window=8, step=4, particle_diameter_px=20.0)
    assert "window = 8 px" in e and "20.0 px" in e
    # the paper's setting: 16 px windows on 20 px grains is validated (paper.toml)
    assert settings_errors(window=16, step=8, particle_diameter_px=20.0) == []


def test_step_larger_than_window_is_a_config_error():
    with pytest.raises(ConfigError, match="step = 40"):
        load_config(overrides={"piv": {"window": 16, "step": 40}})


def test_window_inside_one_grain_is_refused_before_the_piv(tmp_path):
    toy = make_toy(cols=5, front_speed=60.0, n_frames=20)  # 6 px radius: 12 px grains
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    cfg, _ = load_config(overrides={"piv": {"window": 4, "step": 4}})
    with pytest.raises(ConfigError, match="particle diameter"):
        analyze_video(src, out=tmp_path / "a.h5", config=cfg)
    assert not (tmp_path / "a.h5").exists()


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A video too short for the late decay, with a distribution time past its end."""
    toy = make_toy(cols=6, front_speed=60.0, n_frames=22)
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    out = tmp_path_factory.mktemp("warn") / "short.h5"
    cfg, _ = load_config(
        overrides={"pipeline": {"chunk_pairs": 7, "jobs": 1}, "distributions": {"times": [5.0]}}
    )
    return out, analyze_video(src, out=out, config=cfg)


def test_warnings_are_stored_printed_and_in_report_json(short_run, capsys):
    out, s = short_run
    assert s["warnings"], "a 0.2 s video cannot support every number"
    assert any("distribution time 5 s is outside the video" in w for w in s["warnings"])
    with h5py.File(out) as f:
        assert json.loads(f.attrs["warnings"]) == s["warnings"]
    assert main(["report", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["warnings"] == s["warnings"]
    assert "warnings" not in doc["details"]
    assert main(["report", str(out)]) == 0
    text = capsys.readouterr().out
    for w in s["warnings"]:
        assert f"WARNING: {w}" in text


def test_report_json_warnings_is_an_empty_list_when_there_are_none(short_run, tmp_path, capsys):
    import shutil

    out, _ = short_run
    clean = tmp_path / "clean.h5"
    shutil.copy(out, clean)
    with h5py.File(clean, "r+") as f:
        f.attrs["warnings"] = json.dumps([])
    assert main(["report", str(clean), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []
    with h5py.File(clean, "r+") as f:  # a result of an older granpiv has no such attribute
        del f.attrs["warnings"]
    assert main(["report", str(clean), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []


def test_a_result_file_written_before_the_kurtosis_support_still_reads(short_run, tmp_path):
    """``kurtosis_v*_windows`` were added after result files were written: such a file reads
    (the support None) and ``report`` prints it."""
    import shutil

    from granpiv.analysis.stages.distributions import DistributionsResult

    out = tmp_path / "old.h5"
    shutil.copy(short_run[0], out)
    with h5py.File(out, "r+") as f:
        assert np.isfinite(DistributionsResult.read(f).kurtosis_vy_windows).all()
        del f["distributions/kurtosis_vx_windows"], f["distributions/kurtosis_vy_windows"]
    with h5py.File(out, "r") as f:
        old = DistributionsResult.read(f)
    assert old.kurtosis_vx_windows is None and old.kurtosis_vy_windows is None
    assert np.isfinite(old.kurtosis_vy).all()
    assert main(["report", str(out)]) == 0

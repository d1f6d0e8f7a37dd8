"""granpiv validate: the errors it predicts for a video are the errors actually made (issue 15)."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.pipeline import analyze_video, load_config
from granpiv.validate import ERROR_KEYS, collision_errors, validate_video

# the predictive bounds: within a factor 2, or both below these
FACTOR = 2.0
E_NORM_FLOOR = 0.02
T_JAM_FLOOR_FRAMES = 1.0
REALISM_KEYS = ("radius_px", "brightness_mean", "brightness_sd", "background",
                "background_unevenness", "noise_sd", "blur_px")  # fmt: skip

EXPERIMENTS = {
    # an "experiment" the test knows the truth of: paper realism, other seeds and sizes
    "small": dict(seed=3, n=30, phi0=0.75, v0=50.0, size=(480, 320), frames=41, realism="paper"),
    "denser": dict(seed=11, n=45, phi0=0.8, v0=40.0, size=(560, 360), frames=41,
                   realism={"preset": "paper", "noise": 0.03, "brightness": 0.6}),
}  # fmt: skip


def _experiment(tmp, spec):
    from granpiv.md import simulate
    from granpiv.simconfig import setup_from_dict
    from granpiv.synth import camera_from_config
    from granpiv.synth.video import make_video

    w, h = spec["size"]
    data = {
        "seed": spec["seed"], "physical": True,
        "clusters": {"n": spec["n"], "phi0": spec["phi0"], "v0": spec["v0"], "gap": 3.0,
                     "disorder": 0.3},
        "box": {"width": w / 12.5, "height": h / 12.5},
        "run": {"t_end": (spec["frames"] - 1) / 100.0, "snapshots": spec["frames"]},
        "camera": {"px_per_cm": 12.5, "width": w, "height": h, "fps": 100.0},
    }  # fmt: skip
    setup = setup_from_dict(data)
    cam = camera_from_config(setup.camera, box_size=(setup.box.width, setup.box.height),
                             units=setup.units)  # fmt: skip
    times = cam.md_snapshot_times(spec["frames"], setup.units)
    traj = simulate(setup.state, box=setup.box, model=setup.model, t_end=float(times[-1]),
                    snapshot_times=times)  # fmt: skip
    video, truth = tmp / "exp.cine", tmp / "exp.truth.h5"
    make_video(traj, cam, video, realism=spec["realism"], truth_path=truth, units=setup.units,
               seed=spec["seed"] + 50, truth_attrs={"phi0": spec["phi0"]})  # fmt: skip
    return video, truth


_MADE: dict = {}


def _validated(name, tmp_path_factory):
    """An experiment, its analysis, its actual errors and its validation (made once)."""
    if name not in _MADE:
        tmp = tmp_path_factory.mktemp(name)
        video, truth = _experiment(tmp, EXPERIMENTS[name])
        cfg, text = load_config("paper")
        result = tmp / "exp.result.h5"
        analyze_video(video, out=result, config=cfg, config_text=text)
        actual = collision_errors(result, truth, cfg)
        report = validate_video(video, out_dir=tmp / "val", config=cfg, config_text=text,
                                result=result, seeds=2)  # fmt: skip
        _MADE[name] = (tmp, actual, report, cfg)
    return _MADE[name]


@pytest.fixture(scope="module", params=sorted(EXPERIMENTS))
def validated(request, tmp_path_factory):
    return _validated(request.param, tmp_path_factory)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return _validated("small", tmp_path_factory)


def _agree(pred: float, act: float, floor: float) -> bool:
    if abs(pred) < floor and abs(act) < floor:
        return True
    lo, hi = sorted((abs(pred), abs(act)))
    return lo > 0 and hi / lo <= FACTOR


def test_the_predicted_errors_are_the_errors_made_on_the_experiment(validated):
    _tmp, actual, report, _cfg = validated
    pred = report["errors"]
    assert _agree(pred["E_T_norm_max_abs"]["worst"], actual["E_T_norm_max_abs"], E_NORM_FLOOR)
    assert _agree(pred["t_jam_frames"]["worst"], actual["t_jam_frames"], T_JAM_FLOOR_FRAMES)


def test_the_truth_is_the_experiments_twin_started_where_the_experiment_is(validated):
    """The twin's first frame holds the experiment's particles (measured, within a fraction of
    a pixel), and it touches within a frame of when the experiment does."""
    from scipy.spatial import cKDTree

    from granpiv.synth.truth import read_collision_truth

    tmp, _actual, report, cfg = validated
    assert report["truth"] == "twin" and report["twin"]["truth"] == "twin"
    twin = read_collision_truth(tmp / "val" / report["files"]["seed_0"]["truth"])
    exp = read_collision_truth(tmp / "exp.truth.h5")
    k = report["twin"]["start_frame"]
    assert twin["positions_px"].shape[1] == exp["positions_px"].shape[1]
    d, _ = cKDTree(exp["positions_px"][k]).query(twin["positions_px"][0])
    assert d.max() < 0.5
    from granpiv.validate import synthetic_truth

    k_twin = synthetic_truth(tmp / "val" / report["files"]["seed_0"]["truth"], cfg)
    k_exp = synthetic_truth(tmp / "exp.truth.h5", cfg)
    assert abs(k_twin["contact_frame"] + k - k_exp["contact_frame"]) <= 1


def test_the_report_holds_the_measured_look_and_every_error(validated):
    tmp, _actual, report, _cfg = validated
    on_disk = json.loads((tmp / "val" / "validate.json").read_text())
    # exactly the keys (and the specks, measured where they show)
    assert set(on_disk["realism"]) == {*REALISM_KEYS, "specks_per_mpx"}
    assert set(on_disk["errors"]) == set(ERROR_KEYS)
    for key in ERROR_KEYS:
        assert set(on_disk["errors"][key]) == {"mean", "worst"}
    assert len(on_disk["per_seed"]) == 2
    # the measured radius is the rendered one (10 px: sigma 0.8 cm at 12.5 px/cm)
    assert on_disk["realism"]["radius_px"] == pytest.approx(10.0, rel=0.03)
    # before contact, PIV's E_T is within a few per cent of the truth on every seed
    assert report["errors"]["E_T_rel_before_max"]["worst"] < 0.05


def test_an_earlier_report_is_kept_without_overwrite(validated):
    tmp, _actual, report, cfg = validated
    before = (tmp / "val" / "validate.json").read_bytes()
    with pytest.raises(InputError, match="--overwrite"):
        validate_video(report["video"], out_dir=tmp / "val", config=cfg, result=report["result"])
    assert (tmp / "val" / "validate.json").read_bytes() == before
    for bad in (0, 21, True, 2.5):
        with pytest.raises(InputError, match="seeds"):
            validate_video(report["video"], out_dir=tmp / "other", config=cfg, seeds=bad)
    assert not (tmp / "other" / "validate.json").exists()


def test_the_page_shows_the_tables_and_plots_in_a_real_browser(validated):
    from granpiv.figures.validate import make_page
    from granpiv.validate import page_data

    tmp, _actual, report, cfg = validated
    page = tmp / "val" / "index.html"
    make_page(report, page_data(report, tmp / "val", cfg), page)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("no chromium: apt-get install -y chromium")
    dom = subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--disable-component-update",
         f"--user-data-dir={tmp / 'chromium'}", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout  # fmt: skip
    assert dom.count("<img") == 4 and dom.count("data:image/png;base64,") == 4
    for key in ERROR_KEYS + REALISM_KEYS:
        assert f"<td>{key}</td>" in dom
    assert np.isfinite(report["errors"]["piv_rms_px"]["mean"])


def test_auto_falls_back_to_a_generic_collision_and_says_why(small, monkeypatch):
    import granpiv.validate as V

    tmp, actual, _report, cfg = small

    def no_twin(*_a, **_k):
        raise InputError("no disks found in frame 2")

    monkeypatch.setattr(V, "experiment_twin", no_twin)
    rep = validate_video(tmp / "exp.cine", out_dir=tmp / "generic", config=cfg,
                         result=tmp / "exp.result.h5", seeds=1)  # fmt: skip
    assert rep["truth"] == "generic" and "no disks found" in rep["twin"]["reason"]
    assert json.loads((tmp / "generic" / "validate.json").read_text())["truth"] == "generic"
    # the generic collision predicts the experiment's errors too
    pred = rep["errors"]
    assert _agree(pred["E_T_norm_max_abs"]["worst"], actual["E_T_norm_max_abs"], E_NORM_FLOOR)
    assert _agree(pred["t_jam_frames"]["worst"], actual["t_jam_frames"], T_JAM_FLOOR_FRAMES)
    with pytest.raises(InputError, match="no disks"):
        validate_video(tmp / "exp.cine", out_dir=tmp / "twin_only", config=cfg,
                       result=tmp / "exp.result.h5", seeds=1, truth="twin")  # fmt: skip


def _cli(args, capsys):
    from granpiv.cli import main

    code = main(["validate", *map(str, args)])
    return code, capsys.readouterr()


def test_the_command_errors_in_one_line_and_overwrites_only_when_told(small, capsys):
    tmp, _actual, _report, _cfg = small
    val = tmp / "cli"
    shutil.copytree(tmp / "val", val)
    before = (val / "validate.json").read_bytes()
    base = [tmp / "exp.cine", "-c", "paper", "--result", tmp / "exp.result.h5", "--out", val]
    for extra in (["--seeds", "1"], ["--seeds", "0"]):
        code, out = _cli([*base, *extra, "-q"], capsys)
        lines = out.err.strip().splitlines()
        assert code == 1 and len(lines) == 1 and lines[0].startswith("granpiv: error:")
        assert "--overwrite" in lines[0] or "seeds" in lines[0]
    assert (val / "validate.json").read_bytes() == before
    code, out = _cli([*base, "--seeds", "1", "--truth", "generic", "--overwrite", "-q"], capsys)
    assert code == 0, out.err
    rep = json.loads((val / "validate.json").read_text())
    assert rep["truth"] == "generic" and len(rep["per_seed"]) == 1
    assert "truth: generic collision" in out.out and (val / "index.html").stat().st_size > 0


def test_the_collision_truth_does_not_depend_on_the_particles_order(small):
    """A twin's particles come in detection order: told apart by their first x velocity, the
    shuffled truth is the ordered one (granpiv.synth.truth.pair_truth, left cluster first)."""
    from granpiv.synth.truth import left_by_first_velocity, pair_truth, read_collision_truth

    tmp = small[0]
    d = read_collision_truth(tmp / "exp.truth.h5")
    ordered = pair_truth(d)
    perm = np.random.default_rng(5).permutation(d["positions_px"].shape[1])
    shuffled = {**d, "positions_px": d["positions_px"][:, perm]}
    left = left_by_first_velocity(shuffled)
    assert np.array_equal(left, perm < d["positions_px"].shape[1] // 2)
    again = pair_truth(shuffled, left=left)
    assert again.contact_frame == ordered.contact_frame and again.t_jam == ordered.t_jam
    np.testing.assert_allclose(again.energy, ordered.energy, rtol=1e-12)
    np.testing.assert_array_equal(again.share, ordered.share)


def test_the_t_jam_error_uses_the_truths_definition_whatever_analyze_reports(small):
    """The truth's t_jam is the jammed share's crossing; with ``[jamming] t_jam = "front"``
    analyze reports the front's, and the error must still compare share with share."""
    import copy

    from granpiv.analysis.results import read_result

    tmp, actual, _report, cfg = small
    front = copy.deepcopy(cfg)
    front["jamming"]["t_jam"] = "front"
    res = tmp / "front.result.h5"
    analyze_video(tmp / "exp.cine", out=res, config=front)
    r = read_result(res)
    s, t_share, fps = r.summary, float(r.jamming.t_jam_share), float(r.frames.fps)
    assert s["t_jam_definition"] == "front" and abs(s["t_jam"] - t_share) * fps > 1.0
    err = collision_errors(res, tmp / "exp.truth.h5", front)
    assert err["t_jam_frames"] == pytest.approx(actual["t_jam_frames"], abs=1e-9)


def test_the_transferred_t_jam_error_is_the_share_error_over_the_experiments_slope():
    """A share read 0.02 high on a ramp rising 0.05 per frame crosses 0.4 frames early; the
    twin's own crossing does not enter (its share curve may differ)."""
    from granpiv.validate import transferred_t_jam_error

    fps = 100.0
    t = (np.arange(30) - 5) / fps
    share = np.clip(0.6 + 0.05 * t * fps, 0, 1)
    err_t = t[::2] + 0.001  # the twin's own pairs, not the experiment's
    assert transferred_t_jam_error(t, share, err_t, np.zeros(err_t.size), 0.95, fps) == 0.0
    pred = transferred_t_jam_error(t, share, err_t, np.full(err_t.size, 0.02), 0.95, fps)
    assert pred == pytest.approx(-0.4, abs=1e-9)
    nan_err = np.where(err_t < 0.05, np.nan, -0.01)  # no share error known: none assumed
    assert transferred_t_jam_error(t, share, err_t, nan_err, 0.95, fps) == pytest.approx(0.2)

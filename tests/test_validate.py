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


@pytest.fixture(scope="module", params=sorted(EXPERIMENTS))
def validated(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    video, truth = _experiment(tmp, EXPERIMENTS[request.param])
    cfg, text = load_config("paper")
    result = tmp / "exp.result.h5"
    analyze_video(video, out=result, config=cfg, config_text=text)
    actual = collision_errors(result, truth, cfg)
    report = validate_video(video, out_dir=tmp / "val", config=cfg, config_text=text,
                            result=result, seeds=2)  # fmt: skip
    return tmp, actual, report, cfg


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


def test_the_report_holds_the_measured_look_and_every_error(validated):
    tmp, _actual, report, _cfg = validated
    on_disk = json.loads((tmp / "val" / "validate.json").read_text())
    assert set(REALISM_KEYS) <= set(on_disk["realism"])
    assert set(ERROR_KEYS) <= set(on_disk["errors"])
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
    with pytest.raises(InputError, match="seeds"):
        validate_video(report["video"], out_dir=tmp / "other", config=cfg, seeds=0)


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

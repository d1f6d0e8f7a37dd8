"""`granpiv simulate CONFIG --video`: the engine filmed at the camera's frame times."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from granpiv.cli import cli, main
from granpiv.io import open_frames
from granpiv.io.trajectory import load_trajectory
from granpiv.io.truth import read_truth

FPS = 100.0
PX_PER_CM = 12.5
SIGMA_CM = 0.8
C_CM_S = 3e5
DURATION_S = 0.1
ENERGY_RTOL = 1e-9

CONFIG = f"""
seed = 3
physical = true
[units]
sigma_cm = {SIGMA_CM}
c_cm_per_s = {C_CM_S}
[clusters]
n = 12
phi0 = 0.7
v0 = 50.0
gap = 1.0
[box]
width = 24.0
height = 16.0
[run]
t_end = {DURATION_S}
snapshots = 3
[camera]
px_per_cm = {PX_PER_CM}
fps = {FPS}
width = 320
height = 220
"""


@pytest.fixture
def config(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text(CONFIG)
    return p


def test_video_has_one_frame_per_camera_frame_and_truth_matches_the_engine(tmp_path, config):
    video, traj_path = tmp_path / "v.cine", tmp_path / "t.h5"
    args = ["simulate", str(config), "--video", str(video), "--out", str(traj_path), "-q"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    n_frames = round(DURATION_S * FPS) + 1
    with open_frames(video) as src:
        assert len(src) == n_frames
        assert src.shape == (220, 320)
        np.testing.assert_allclose(np.diff(src.times), 1 / FPS, rtol=1e-6)
        assert src.read(0).max() > 0  # the clusters are in view
    truth = read_truth(tmp_path / "v.truth.h5")
    traj, _ = load_trajectory(traj_path)
    # --video replaces run.snapshots by the frame times: the trajectory has one per frame
    assert len(traj.time) == n_frames
    # truth energies are the engine's, in white px (disk area) x (cm/s)^2
    m_px = math.pi * (SIGMA_CM * PX_PER_CM) ** 2
    np.testing.assert_allclose(truth["E_T"], traj.E_T * m_px * C_CM_S**2, rtol=ENERGY_RTOL)
    # positions in px follow from cm with px_per_cm (same frame, same disk)
    pos_cm, pos_px = truth["positions_cm"], truth["positions_px"]
    disp_cm = pos_cm[-1] - pos_cm[0]
    np.testing.assert_allclose(pos_px[-1] - pos_px[0], disp_cm * PX_PER_CM, atol=1e-6)


def test_simulate_needs_an_output(config, capsys):
    assert main(["simulate", str(config)]) == 2


def test_existing_video_is_not_overwritten(tmp_path, config, capsys):
    video = tmp_path / "v.cine"
    video.write_bytes(b"keep me")
    assert main(["simulate", str(config), "--video", str(video), "-q"]) == 1
    assert "exists" in capsys.readouterr().err
    assert video.read_bytes() == b"keep me"


@pytest.mark.parametrize("video_name", ["v.cine", "frames/"])
def test_a_ctrl_c_that_python_lost_stops_simulate_and_publishes_nothing(
    tmp_path, config, monkeypatch, video_name
):
    """A Ctrl-C whose KeyboardInterrupt Python dropped (remembered by the CLI's handler) stops
    the run at its next snapshot: exit 130, and neither the trajectory, the video nor the
    truth file appears (their temporary files are removed), as for a Ctrl-C that arrived."""
    from granpiv import errors

    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    out, video, truth = tmp_path / "t.h5", tmp_path / video_name, tmp_path / "truth.h5"
    args = ["simulate", str(config), "--video", str(video), "--truth", str(truth),
            "--out", str(out), "-q"]  # fmt: skip
    errors.request_interrupt()
    assert main(args) == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.toml"]
    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    assert main(args) == 0 and out.exists() and video.exists() and truth.exists()


def test_a_remembered_ctrl_c_keeps_atomic_outputs_unpublished(tmp_path, monkeypatch):
    """Every atomic output checks for a remembered Ctrl-C before its rename: the old file
    stays, the temporary one goes."""
    from granpiv import errors
    from granpiv.io.safe import atomic_output

    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    final = tmp_path / "r.txt"
    final.write_text("old")
    errors.request_interrupt()
    with pytest.raises(KeyboardInterrupt), atomic_output(final) as tmp:
        tmp.write_text("new")
    assert final.read_text() == "old" and sorted(tmp_path.iterdir()) == [final]


def test_a_config_error_leaves_no_lock_files(tmp_path, capsys):
    """The outputs' locks are taken before the config is read; a config that then fails
    releases them, and their ``.NAME.lock`` files go with them."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[experiment]\nx = 1\n")
    args = ["simulate", str(bad), "--out", str(tmp_path / "t.h5"),
            "--video", str(tmp_path / "v.cine"), "-q"]  # fmt: skip
    assert main(args) == 1
    assert "unknown config section" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_ctrl_c_waits_for_the_md_block_then_stops_the_run(config, monkeypatch):
    """A Ctrl-C during a compiled MD block is only remembered (raised inside numba's call it
    came out as "SystemError: ... returned a result with an exception set", an internal
    error), and raised as KeyboardInterrupt when the block returns."""
    from granpiv import errors
    from granpiv.md import _kernels as K
    from granpiv.md import auto_dt, simulate
    from granpiv.simconfig import load_simulation

    monkeypatch.setattr(errors, "_INTERRUPTED", [])
    run_block, deferred = K.run_block, []

    def pressed_during_the_block(*args):
        deferred.append(not errors.request_interrupt())
        return run_block(*args)

    monkeypatch.setattr(K, "run_block", pressed_during_the_block)
    setup = load_simulation(config)
    dt = auto_dt(setup.state, setup.model, setup.box)
    with pytest.raises(KeyboardInterrupt):
        simulate(setup.state, box=setup.box, model=setup.model, t_end=setup.t_end, dt=dt,
                 snapshot_times=setup.snapshot_times, keep_snapshots=False)  # fmt: skip
    assert deferred == [True]  # raised after the first block, not inside it


def test_a_ctrl_c_wrapped_by_compiled_code_is_an_interruption(
    tmp_path, config, monkeypatch, capsys
):
    import granpiv.md

    def wrapped(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError(
                "CPUDispatcher(run_block) returned a result with an exception set"
            ) from exc

    monkeypatch.setattr(granpiv.md, "simulate", wrapped)
    assert main(["simulate", str(config), "--out", str(tmp_path / "t.h5"), "-q"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.toml"]

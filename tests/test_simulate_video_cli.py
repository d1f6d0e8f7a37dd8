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

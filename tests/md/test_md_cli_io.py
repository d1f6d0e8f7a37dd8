"""Trajectory files and ``granpiv simulate``: round trip, provenance, streaming, errors."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from granpiv import __version__
from granpiv.cli import cli
from granpiv.errors import FormatError, InputError
from granpiv.io.trajectory import load_trajectory, save_trajectory
from granpiv.md import Box, ContactModel, State, Units, simulate
from granpiv.md.clusters import two_cluster_collision
from granpiv.simconfig import setup_from_dict

SMALL_CONFIG = """
seed = 7
[clusters]
n = 30
v0 = 1e-2
gap = 0.5
disorder = 0.5
[box]
margin = 5.0
[run]
t_end = 600.0
snapshots = 13
"""


def _small_traj():
    st = two_cluster_collision(20, 0.71, 1e-2, gap=0.3)
    x = st.positions - st.positions.min(axis=0) + 5
    box = Box(float(x[:, 0].max() + 5), float(x[:, 1].max() + 5), tilt=(1e-7, 0.0))
    return simulate(State(x, st.velocities), box=box, model=ContactModel(clip_attractive=True),
                    t_end=400.0, snapshot_times=np.linspace(0, 400, 9))  # fmt: skip


def test_trajectory_round_trip_keeps_arrays_and_provenance(tmp_path):
    traj = _small_traj()
    path = save_trajectory(tmp_path / "t.h5", traj, units=Units(0.8, 3e5), seed=11,
                           config="x = 1")  # fmt: skip
    back, meta = load_trajectory(path)
    for name in ("time", "positions", "velocities", "omega", "E_T", "E_R", "contacts"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    assert back.model == traj.model and back.box == traj.box and back.dt == traj.dt
    assert meta["seed"] == 11 and meta["units"] == Units(0.8, 3e5) and meta["config"] == "x = 1"
    assert meta["granpiv_version"] == __version__
    with h5py.File(path) as f:
        assert f["positions"].attrs["units"] == "sigma"
    with pytest.raises(InputError, match="exists"):
        save_trajectory(path, traj)


def test_loading_a_foreign_file_is_a_format_error(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f["x"] = 1
    with pytest.raises(FormatError, match="not a granpiv MD trajectory"):
        load_trajectory(p)
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(FormatError):
        load_trajectory(tmp_path / "junk.h5")


def test_simulate_command_streams_the_same_run_as_the_api(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(SMALL_CONFIG)
    out = tmp_path / "traj.h5"
    result = CliRunner().invoke(cli, ["simulate", str(cfg), "--out", str(out), "--threads", "1"])
    assert result.exit_code == 0, result.output
    assert "particle-steps/s" in result.output
    back, meta = load_trajectory(out)
    assert meta["seed"] == 7 and "n = 30" in meta["config"]
    import tomllib

    setup = setup_from_dict(tomllib.loads(SMALL_CONFIG))
    ref = simulate(setup.state, box=setup.box, model=setup.model, t_end=setup.t_end,
                   snapshot_times=setup.snapshot_times)  # fmt: skip
    np.testing.assert_array_equal(back.positions, ref.positions)
    assert back.contacts.max() > 0
    assert not (tmp_path / "traj.h5.partial").exists()


def test_simulate_command_reports_a_bad_key_in_one_line(tmp_path):
    from granpiv.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text("[clusters]\nphi = 0.7\n")
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o.h5")]) == 1


def test_physical_config_converts_units():
    cfg = {"physical": True, "clusters": {"n": 20, "v0": 50.0, "gap": 1.6},
           "box": {"width": 61.0, "height": 61.0}, "run": {"t_end": 0.1}}  # fmt: skip
    setup = setup_from_dict(cfg)
    assert setup.box.width == pytest.approx(61.0 / 0.8)
    assert np.abs(setup.state.velocities[:, 0]).max() == pytest.approx(50 / 3e5)
    assert setup.t_end == pytest.approx(0.1 / (0.8 / 3e5))


@pytest.mark.parametrize(
    ("name", "n", "a_sigma", "v0"),
    [("paper-ellipse-5-2", 10000, 52.7, 1.6e-4), ("paper-ellipse-1-1", 10000, 83.7, 1.6e-4),
     ("paper-ellipse-2-5", 10000, 131.8, 1.6e-4), ("paper-experiment", 200, None, 50 / 3e5)],
)  # fmt: skip
def test_paper_configs_build_the_paper_runs(name, n, a_sigma, v0):
    REPO = Path(__file__).resolve().parents[2]

    from granpiv.md.clusters import min_distance
    from granpiv.simconfig import load_simulation

    setup = load_simulation(REPO / "configs" / f"{name}.toml")
    x = setup.state.positions
    assert setup.state.n == n and min_distance(x) >= 2.0
    np.testing.assert_allclose(np.abs(setup.state.velocities[:, 0]), v0, rtol=1e-12)
    assert setup.model == ContactModel(A=10.0, beta=1.0, mu=0.5)
    if a_sigma is not None:
        left = x[: n // 2, 0]
        assert (left.max() - left.min() + 2) / 2 == pytest.approx(a_sigma, rel=0.03)
    else:
        assert setup.box.width == pytest.approx(61.0 / 0.8)  # the plate, in σ

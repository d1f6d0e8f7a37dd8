"""``granpiv detect`` and ``granpiv twin`` from the command line, on sample_frames/."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from granpiv.cli import main

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_frames"
COLUMNS = ["x_cm", "y_cm", "r_cm", "x_px", "y_px", "score"]
VEL_COLUMNS = ["vx_cm_s", "vy_cm_s"]
# sample_frames/: 110 disks, radius 10 px = 0.8 cm, moving at ±50 cm/s before contact
N_DISKS, R_CM, V0 = 110, 0.8, 50.0
# twin of the sample's analysis against the sample's own MD truth: |Δ E_T/E0| (issue 14)
ENERGY_TOL = 0.05


def _need_sample():
    if not (SAMPLE / "truth.h5").exists():
        pytest.skip("sample_frames/ is absent")


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("granpiv: error: ")
    return err[0]


def test_detect_csv_and_h5(tmp_path, capsys):
    _need_sample()
    out = tmp_path / "p.csv"
    assert main(["detect", str(SAMPLE), "--frame", "4", "--out", str(out), "--velocities"]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header == COLUMNS + VEL_COLUMNS
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (N_DISKS, 8)
    assert np.median(data[:, 2]) == pytest.approx(R_CM, rel=0.01)
    assert np.allclose(data[:, 0] * 12.5, data[:, 3], atol=1e-3)  # cm and px agree
    assert np.median(np.abs(np.abs(data[:, 6]) - V0)) < 0.5  # ±50 cm/s along x
    # the file is never replaced without --overwrite
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["detect", str(SAMPLE), "--frame", "4", "--out", str(out)]) == 1
    assert "exists" in _one_error_line(capsys)
    assert out.read_bytes() == before
    assert main(["detect", str(SAMPLE), "--frame", "4", "--out", str(out), "--overwrite"]) == 0
    assert out.read_text().splitlines()[0].split(",") == COLUMNS
    h5 = tmp_path / "p.h5"
    assert main(["detect", str(SAMPLE), "--frame", "4", "--out", str(h5)]) == 0
    with h5py.File(h5, "r") as f:
        assert set(f["particles"]) == set(COLUMNS)
        assert f["particles"]["x_cm"].attrs["units"] == "cm"
        assert f["particles"]["x_cm"].shape == (N_DISKS,)
    capsys.readouterr()
    assert main(["detect", str(SAMPLE), "--frame", "999", "--out", str(tmp_path / "q.csv")]) == 1
    assert "outside the video" in _one_error_line(capsys)
    assert main(["detect", str(SAMPLE), "--frame", "1", "--out", str(tmp_path / "q.txt")]) == 1
    assert ".csv" in _one_error_line(capsys)


def test_twin_of_the_sample_analysis(tmp_path, capsys):
    _need_sample()
    res = tmp_path / "sample.result.h5"
    assert main(["analyze", str(SAMPLE), "--out", str(res)]) == 0
    out = tmp_path / "sample.twin.h5"
    cfg = tmp_path / "twin.toml"
    cfg.write_text("[md]\nA = 10.0\nbeta = 1.0\nmu = 0.5\nc_cm_per_s = 3e5\n")
    args = ["twin", str(res), "--out", str(out), "-c", str(cfg), "--t-end", "0.25",
            "--plots", str(tmp_path / "plots"), "--source", str(SAMPLE),
            "--video", str(tmp_path / "twin.cine")]  # fmt: skip
    capsys.readouterr()
    assert main(args) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "t_jam" in text and "experiment" in text
    assert (tmp_path / "plots" / "twin_comparison.png").stat().st_size > 10_000
    with h5py.File(out, "r") as f, h5py.File(res, "r") as r, h5py.File(SAMPLE / "truth.h5") as tr:
        g = f["twin"]
        t = g["time"][:]
        t0 = float(r["energy"].attrs["t0"])
        # same origin as the result's /energy/time: the start frame's time minus t0
        frame = int(f.attrs["frame"])
        assert frame == int(r["energy"].attrs["t0_frame"]) - 2
        assert t[0] == pytest.approx(float(tr["time"][frame]) - t0)
        assert t[-1] == pytest.approx(0.25, abs=0.006)
        e = g["E_T_norm"][:]
        assert e[0] == pytest.approx(1.0)
        assert g["positions_cm"].shape == (t.size, N_DISKS, 2)
        assert {"E_R_norm", "jammed_share", "front_left", "front_right"} <= set(g)
        assert np.isfinite(g.attrs["t_jam"])
        # t_jam by the result's own definition (analyze's [jamming] t_jam), both stored
        ja = r["jamming"].attrs
        assert g.attrs["t_jam_definition"] == ja["t_jam_definition"]
        assert g.attrs["t_jam"] == g.attrs["t_jam_" + str(ja["t_jam_definition"])]
        assert np.isfinite(g.attrs["t_jam_front"]) and np.isfinite(g.attrs["t_jam_share"])
        assert f["experiment"].attrs["t_jam"] == pytest.approx(float(ja["t_jam"]))
        # against the sample's own truth (its MD run, instantaneous E_T)
        e_md = np.asarray(tr.attrs["E_T_md"])[frame : frame + t.size]
        e_md = e_md / e_md[0]
        win = t <= 2 * float(g.attrs["t_jam"])
        assert np.max(np.abs(e - e_md)[win]) < ENERGY_TOL
    # --video films the twin with the experiment's camera: same size, scale and rate
    from granpiv.io import open_frames

    with open_frames(tmp_path / "twin.cine") as v, open_frames(SAMPLE) as s:
        assert v.shape == s.shape and v.fps == pytest.approx(s.fps)
        assert len(v) == t.size
        first = v.read(0)
    with h5py.File(tmp_path / "twin.truth.h5", "r") as tt, h5py.File(SAMPLE / "truth.h5") as st:
        assert float(tt.attrs["px_per_cm"]) == pytest.approx(float(st.attrs["px_per_cm"]))
    from granpiv.image import detect_disks

    assert len(detect_disks(first)) == N_DISKS
    # the twin file reports itself again without running
    assert main(["twin", str(out)]) == 0
    assert "t_jam" in capsys.readouterr().out
    # and is never replaced without --overwrite
    assert main(args) == 1
    assert "exists" in _one_error_line(capsys)
    bad = tmp_path / "bad.toml"
    bad.write_text("[md]\nAA = 3\n")
    args2 = ["twin", str(res), "--out", str(tmp_path / "t2.h5"), "-c", str(bad),
             "--source", str(SAMPLE)]  # fmt: skip
    assert main(args2) == 1
    assert "md.AA" in _one_error_line(capsys)


def test_report_reads_a_twin_file(tmp_path, capsys):
    """``granpiv report TWIN.h5``: the comparison as text and JSON, and its plot (not replaced
    without --overwrite)."""
    _need_sample()
    res = tmp_path / "s.result.h5"
    assert main(["analyze", str(SAMPLE), "--out", str(res), "-q"]) == 0
    twin = tmp_path / "s.twin.h5"
    assert main(["twin", str(res), "--out", str(twin), "--t-end", "0.15",
                 "--source", str(SAMPLE)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["report", str(twin), "--json"]) == 0
    cmp = json.loads(capsys.readouterr().out)
    assert {"t_jam_twin", "t_jam_experiment", "rms_E", "max_E"} <= set(cmp)
    assert np.isfinite(cmp["t_jam_twin"]) and np.isfinite(cmp["rms_E"])
    plots = tmp_path / "p"
    assert main(["report", str(twin), "--plots", str(plots)]) == 0
    png = plots / "twin_comparison.png"
    before = png.read_bytes()
    assert len(before) > 10_000
    capsys.readouterr()
    assert main(["report", str(twin), "--plots", str(plots)]) == 1
    assert "exist" in capsys.readouterr().err and png.read_bytes() == before
    assert main(["report", str(twin), "--plots", str(plots), "--overwrite"]) == 0
    # a new twin whose plot would replace that one is refused before its MD runs
    other = tmp_path / "other.twin.h5"
    assert main(["twin", str(res), "--out", str(other), "--t-end", "0.15",
                 "--source", str(SAMPLE), "--plots", str(plots)]) == 1  # fmt: skip
    assert not other.exists() and png.stat().st_size > 10_000

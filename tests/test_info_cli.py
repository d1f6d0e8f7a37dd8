"""``granpiv info``: text and JSON output, dropped-frame flags, one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from granpiv.cli import main
from granpiv.io.cine_writer import write_cine

JSON_KEYS = {
    "format",
    "width",
    "height",
    "frame_count",
    "bit_depth",
    "packing",
    "fps",
    "dt_mean",
    "dt_min",
    "dt_max",
    "first_image_number",
    "trigger_time",
    "camera",
    "exposure_s",
}
DT_TOL = 1e-9  # s (TIME64 resolution is 2.3e-10 s)
FPS = 2000.0


@pytest.fixture
def gappy_cine(tmp_path, rng):
    """A P10 video at 2000 fps whose frames 4 and 5 were never saved (gap after index 3)."""
    numbers = np.array([0, 1, 2, 3, 6, 7, 8, 9])
    times = (numbers - 2) / FPS
    frames = rng.integers(0, 1024, (len(numbers), 10, 16)).astype(np.uint16)
    path = tmp_path / "gap.cine"
    write_cine(
        path,
        frames,
        fps=FPS,
        times=times,
        packing="P10",
        first_image_number=-2,
        trigger_time=1_600_000_000.5,
        exposure_s=1e-4,
        camera_model="Phantom v9.1",
    )
    return path, times


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_has_the_documented_keys_and_true_timing(capsys, gappy_cine):
    path, times = gappy_cine
    code, out, err = run(capsys, "info", str(path), "--json")
    assert code == 0 and err == ""
    d = json.loads(out)
    assert JSON_KEYS <= set(d)
    assert (d["width"], d["height"], d["frame_count"]) == (16, 10, 8)
    assert d["format"] == "cine" and d["packing"] == "P10" and d["bit_depth"] == 10
    assert d["fps"] == FPS and d["first_image_number"] == -2
    dt = np.diff(times)
    assert d["dt_mean"] == pytest.approx(dt.mean(), abs=DT_TOL)
    assert d["dt_min"] == pytest.approx(dt.min(), abs=DT_TOL)
    assert d["dt_max"] == pytest.approx(dt.max(), abs=DT_TOL)
    assert d["dropped_after"] == [3]
    assert d["trigger_time"] == "2020-09-13T12:26:40.500000Z"
    assert d["camera"] == "Phantom v9.1"
    assert d["exposure_s"] == pytest.approx(1e-4, abs=1e-9)
    assert d["duration"] == pytest.approx(times[-1] - times[0], abs=DT_TOL)


def test_text_output_flags_dropped_frames(capsys, gappy_cine):
    path, _ = gappy_cine
    code, out, _ = run(capsys, "info", str(path))
    assert code == 0
    assert "16 x 10 px" in out
    assert "DROPPED FRAMES after 1 frame(s): [3]" in out
    assert "10 real / 10 stored, packing P10" in out
    assert "Phantom v9.1" in out and "100 us" in out


def test_image_folder_with_fps_option(capsys, tmp_path, rng):
    import cv2

    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), rng.integers(0, 256, (4, 5)).astype(np.uint8))
    code, out, _ = run(capsys, "info", str(tmp_path), "--json", "--fps", "500")
    d = json.loads(out)
    assert code == 0 and d["fps"] == 500.0 and d["dt_mean"] == pytest.approx(0.002)
    assert d["frame_count"] == 3 and d["trigger_time"] is None


@pytest.mark.parametrize("content", [b"", b"CI" + bytes(10), b"hello world"])
def test_bad_files_give_one_line_and_exit_1(capsys, tmp_path, content):
    bad = tmp_path / "bad.cine"
    bad.write_bytes(content)
    code, out, err = run(capsys, "info", str(bad))
    assert code == 1 and out == ""
    assert err.startswith("granpiv: error: ") and err.count("\n") == 1
    assert "Traceback" not in err


def test_real_camera_file(capsys, shared_cine):
    code, out, _ = run(capsys, "info", str(shared_cine / "pims_cine_781.cine"), "--json")
    d = json.loads(out)
    assert code == 0 and d["camera"] == "Phantom v2012" and d["fps"] == 9000.0
    assert d["bit_depth"] == 12 and d["stored_bit_depth"] == 16 and d["dropped_after"] == []

"""``granpiv preview``: raw | binary | overlay PNG with the threshold and the white mass."""

from __future__ import annotations

import sys
from pathlib import Path

# the private scene helpers live next to the tests (no conftest: its module name is taken)
sys.path.insert(0, str(Path(__file__).resolve().parent))

import re

import cv2
import numpy as np
from _scenes_image import disk_field  # noqa: E402
from click.testing import CliRunner

from granpiv.cli import cli, main
from granpiv.image import binarize, white_mass
from granpiv.synth import render_disks


def _write_frames(folder, n=3):
    pts = disk_field()
    frames = []
    for k in range(n):
        img = render_disks(
            pts + [2.0 * k, 0.0], 10.0, (320, 320), realism="paper", seed=1, frame_index=k
        )
        f = np.round(255 * img).astype(np.uint8)
        cv2.imwrite(str(folder / f"frame_{k:03d}.png"), f)
        frames.append(f)
    return frames


def test_preview_writes_three_panels_and_reports_the_white_mass(tmp_path):
    frames = _write_frames(tmp_path)
    out = tmp_path / "p.png"
    args = [
        "preview",
        str(tmp_path / "frame_*.png"),
        "--frame",
        "1",
        "--out",
        str(out),
        "--scale",
        "1",
    ]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    mass = int(re.search(r"white mass (\d+) px", res.output).group(1))
    assert mass == white_mass(binarize(frames[1]))
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] >= 3 * 320 and img.shape[0] > 320


def test_preview_errors_are_one_line(tmp_path, capsys):
    _write_frames(tmp_path, 2)
    code = main(
        ["preview", str(tmp_path / "frame_*.png"), "--frame", "7", "--out", str(tmp_path / "p.png")]
    )
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "out of range" in err


def test_preview_reads_the_analyze_settings_binarize_and_roi(tmp_path, capsys):
    """One settings model: preview takes the analyze config ([binarize], [roi]) and its checks."""
    frames = _write_frames(tmp_path, 2)
    pattern = str(tmp_path / "frame_*.png")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[binarize]\nmin_area = 20\n[roi]\nrectangle = [0, 0, 160, 320]\n")
    assert main(["preview", pattern, "-c", str(cfg), "--out", str(tmp_path / "p.png")]) == 0
    half = int(re.search(r"white mass (\d+)", capsys.readouterr().out).group(1))
    assert main(["preview", pattern, "--out", str(tmp_path / "q.png")]) == 0
    whole = int(re.search(r"white mass (\d+)", capsys.readouterr().out).group(1))
    assert 0 < half < whole  # the ROI keeps the left half of the frame only
    assert whole == white_mass(binarize(frames[0], method="otsu"))
    cfg.write_text("[binarize]\nblock_size = 50\n")
    assert main(["preview", pattern, "-c", str(cfg), "--out", str(tmp_path / "r.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "binarize.block_size" in err and "odd" in err

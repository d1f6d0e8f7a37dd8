"""``granpiv preview``: raw | binary | overlay PNG with the threshold and the white mass."""

from __future__ import annotations

import re

import cv2
import numpy as np
from click.testing import CliRunner

from granpiv.cli import cli, main
from granpiv.image import white_mass
from granpiv.io import open_frames
from granpiv.pipeline import _binarizer, load_config
from granpiv.piv.video import video_binarization
from granpiv.synth import render_disks
from tests.helpers.scenes_image import disk_field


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
    # analyze's binarization: one level for the video, from the same sampled frames
    src = open_frames(str(tmp_path / "frame_*.png"))
    cfg, _ = load_config()
    bz = video_binarization(src, cfg, 0, len(src))
    opts, level = bz.options, bz.level
    assert mass == white_mass(_binarizer(opts, level)(frames[1]))
    assert f"threshold {level:.4g} (one level" in res.output
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] >= 3 * 320 and img.shape[0] > 320


def test_preview_uses_the_level_analyze_and_piv_use(tmp_path):
    """The level preview prints is the one `granpiv piv` stores (the same function makes it)."""
    import h5py

    _write_frames(tmp_path, 4)
    (tmp_path / "granpiv.toml").write_text("fps = 100.0\npx_per_cm = 12.5\n")
    cfg = tmp_path.parent / f"{tmp_path.name}_c.toml"
    cfg.write_text('[binarize]\nmethod = "triangle"\nlevel_frames = 3\n')
    out = tmp_path.parent / f"{tmp_path.name}_preview.png"  # not into the frames' folder
    res = CliRunner().invoke(cli, ["preview", str(tmp_path), "-c", str(cfg), "--out", str(out)])
    assert res.exit_code == 0, res.output
    shown = float(re.search(r"threshold ([0-9.e+-]+) \(one level", res.output).group(1))
    fields = tmp_path.parent / f"{tmp_path.name}_fields.h5"
    assert main(["piv", str(tmp_path), "-c", str(cfg), "--out", str(fields), "-q"]) == 0
    with h5py.File(fields) as f:
        assert f"{f.attrs['binarization_level']:.4g}" == f"{shown:.4g}"


def test_preview_refuses_unknown_keys_as_analyze_does(tmp_path, capsys):
    _write_frames(tmp_path, 2)
    cfg = tmp_path.parent / f"{tmp_path.name}.toml"
    cfg.write_text("[binarize]\nmethd = 'otsu'\n")
    code = main(["preview", str(tmp_path / "frame_*.png"), "-c", str(cfg), "--out", "x.png"])
    err = capsys.readouterr().err
    assert code == 1 and "unknown config key 'binarize.methd'" in err and "method" in err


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
    bz = video_binarization(open_frames(pattern), load_config()[0], 0, 2)
    assert whole == white_mass(_binarizer(bz.options, bz.level)(frames[0]))
    cfg.write_text("[binarize]\nblock_size = 50\n")
    assert main(["preview", pattern, "-c", str(cfg), "--out", str(tmp_path / "r.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "binarize.block_size" in err and "odd" in err

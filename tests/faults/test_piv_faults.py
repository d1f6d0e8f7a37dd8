"""``granpiv piv``, and configs and results that are not regular files: the rules of issue
"Nothing lost" for the fields command (found by the first-hour audit after the merge)."""

from __future__ import annotations

import os
import shutil

import pytest

from ._helpers import SAMPLE, assert_unchanged, one_line, run, snapshot, start, wait_for

#: a few pairs of the sample: enough for three 4-pair blocks
PIV_FRAMES = "28:40"


def _piv(out, *extra, src=SAMPLE):
    return ["piv", src, "-c", "fast.toml", "--frames", PIV_FRAMES, "--out", out, *extra]


@pytest.mark.parametrize("fmt", ["h5", "nc", "mat"])
@pytest.mark.parametrize("limit_kb", [30, 100])
def test_a_file_size_limit_keeps_the_old_fields_and_leaves_no_temporary_file(
    tmp_path, fast, fmt, limit_kb
):
    """At 30 kB the file's first write does not fit, at 100 kB its first block does not."""
    old = tmp_path / f"f.{fmt}"
    old.write_bytes(b"an earlier result, to keep")
    before = snapshot(tmp_path)
    res = run(_piv(old.name, "--overwrite"), cwd=tmp_path, fsize=limit_kb * 1024)
    line = one_line(res, match="limit")
    assert f"cannot write f.{fmt}:" in line and "--resume" not in line  # piv does not resume
    assert_unchanged(before)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in before)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--fps", "0"], "fps must be a positive number"),
        (["--px-per-cm", "0"], "must be a positive number"),
        (["--px-per-cm", "1e9"], "not a camera's scale"),
        (["--jobs", "-1"], "--jobs"),
    ],
)
def test_bad_rates_scales_and_jobs_are_refused_before_any_work(tmp_path, fast, extra, match):
    before = snapshot(tmp_path)
    res = run(_piv("f.nc", *extra), cwd=tmp_path)
    one_line(res, match=match)
    assert not res.stderr.strip().startswith("PIV")  # no progress for a refused run
    assert_unchanged(before)
    assert not (tmp_path / "f.nc").exists()


def test_a_folder_without_a_frame_rate_is_an_error_not_1_fps(tmp_path, fast):
    folder = tmp_path / "nofps"
    folder.mkdir()
    for i in range(28, 34):
        shutil.copy(SAMPLE / f"frame_{i:06d}.png", folder)
    one_line(run(["piv", "nofps", "--out", "f.nc"], cwd=tmp_path), match="frame rate is unknown")
    res = run(["piv", "nofps", "--fps", "100", "--out", "f.nc", "-q"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr


def test_a_gap_is_refused_or_allowed_with_its_true_time_step(tmp_path, frames, fast):
    (frames / "frame_000030.png").unlink()
    one_line(run(_piv("f.nc", src="frames"), cwd=tmp_path), match="--allow-gaps")
    res = run(_piv("f.nc", "--allow-gaps", "-q", src="frames"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(tmp_path / "f.nc") as ds:
        dt = ds["dt"].values
    assert sorted(set(dt.round(6))) == [0.01, 0.02] and (dt.round(6) == 0.02).sum() == 1


def test_an_empty_out_and_a_video_as_out_are_one_line(tmp_path, fast):
    video = tmp_path / "in.h5"
    video.write_bytes(b"not touched")
    before = snapshot(tmp_path)
    one_line(run(_piv(""), cwd=tmp_path), match="path is empty")
    one_line(run(_piv("in.h5", "--overwrite", src=video), cwd=tmp_path), match="input")
    assert_unchanged(before)


def test_a_second_piv_run_on_the_same_fields_is_refused_at_once(tmp_path, fast):
    first = start(_piv("f.h5", "-q"), cwd=tmp_path)
    wait_for((tmp_path / ".f.h5.lock").exists, proc=first)
    one_line(run(_piv("f.h5"), cwd=tmp_path), match="another granpiv run")
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert not (tmp_path / ".f.h5.lock").exists()


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero"])
@pytest.mark.parametrize(
    "args",
    [
        ["piv", SAMPLE, "-c", "{p}", "--out", "f.nc"],
        ["detect", SAMPLE, "--frame", "0", "-c", "{p}", "--out", "d.csv"],
        ["report", "{p}"],
    ],
    ids=["piv-config", "detect-config", "report-result"],
)
def test_a_pipe_or_device_as_config_or_result_is_refused_not_read(tmp_path, kind, args):
    """These commands once read a FIFO or /dev/zero forever (the run timeout catches a hang)."""
    path = tmp_path / "pipe" if kind == "fifo" else "/dev/zero"
    if kind == "fifo":
        os.mkfifo(path)
    one_line(run([str(a).replace("{p}", str(path)) for a in args], cwd=tmp_path),
             match="not a regular file")  # fmt: skip


@pytest.mark.parametrize("grey", [0, 255])
@pytest.mark.parametrize("command", ["analyze", "piv"])
def test_uniform_frames_are_named_as_such_not_no_white_pixels(tmp_path, grey, command):
    """An all-white (saturated) video once gave "the frame has no white pixels" (analyze) or
    exit 0 with a NaN median speed (piv)."""
    import numpy as np

    from granpiv.io import write_cine

    write_cine(tmp_path / "u.cine", np.full((8, 48, 64), grey, np.uint8), fps=100.0)
    out = "u.nc" if command == "piv" else "u.h5"
    res = run([command, "u.cine", "--px-per-cm", "10", "--out", out], cwd=tmp_path)
    one_line(res, match=f"uniform (all pixels {grey})")
    assert not (tmp_path / out).exists()


def test_allow_gaps_on_a_video_file_is_not_an_error(tmp_path):
    """--allow-gaps concerns image sequences; on a .cine it once gave "option 'allow_gaps' is
    not understood by the cine reader" (analyze, piv; preview had no such flag)."""
    from granpiv.io import open_frames, write_cine

    with open_frames(SAMPLE) as src:
        write_cine(tmp_path / "v.cine", src.read_range(28, 34), fps=100.0)
    res = run(["piv", "v.cine", "--allow-gaps", "--out", "f.nc", "-q"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    res = run(["preview", "v.cine", "--frame", "1", "--allow-gaps", "--out", "p.png"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr

"""Inputs: gaps and lies are errors or stated, never absorbed (issue "Nothing lost")."""

from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from ._helpers import SAMPLE, assert_unchanged, one_line, run, snapshot

FPS = 100.0  # sample_frames' granpiv.toml


def test_a_missing_frame_is_an_error_reported_by_info_and_allowed_with_its_true_dt(
    tmp_path, frames, fast
):
    (frames / "frame_000030.png").unlink()
    before = snapshot(tmp_path)
    args = ["analyze", "frames", "-c", "fast.toml", "--frames", "0:40", "--out", "r.h5"]
    one_line(run(args, cwd=tmp_path), match="frame_000029.png the next is frame_000031.png")
    res = run(["info", "frames"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "DROPPED FRAMES" in res.stdout and "1 frame number(s) absent" in res.stdout
    assert_unchanged(before)
    res = run([*args, "--allow-gaps"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    import h5py

    with h5py.File(tmp_path / "r.h5") as f:
        dt = f["piv/dt"][()]
    # pair 29 of 0:40 is (frame_000029, frame_000031): two frame intervals
    np.testing.assert_allclose(dt, np.where(np.arange(dt.size) == 29, 2 / FPS, 1 / FPS))


def test_no_frame_rate_and_a_zero_rate_are_errors(tmp_path, frames, fast):
    toml = frames / "granpiv.toml"
    text = toml.read_text()
    args = ["analyze", "frames", "--frames", "0:12", "--out", "r.h5"]
    toml.write_text("".join(ln + "\n" for ln in text.splitlines() if not ln.startswith("fps")))
    before = snapshot(tmp_path)
    line = one_line(run(args, cwd=tmp_path), match="frame rate is unknown")
    assert "--fps" in line and "granpiv.toml" in line
    one_line(run([*args, "--fps", "0"], cwd=tmp_path), match="positive")
    assert_unchanged(before)
    toml.write_text(text.replace("fps = 100.0", "fps = 0"))
    one_line(run(args, cwd=tmp_path), match="is 0")


def _avi(path, n=30):
    import cv2

    from granpiv.io import open_frames

    with open_frames(SAMPLE) as src:
        h, w = src.shape
        wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (w, h), False)
        for i in range(n):
            wr.write(src.read(i))
        wr.release()


def test_a_truncated_video_is_read_as_the_shorter_video_it_is_and_says_so(tmp_path):
    from granpiv.io import open_frames

    full, cut = tmp_path / "full.avi", tmp_path / "cut.avi"
    _avi(full)
    data = full.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    res = run(["info", cut], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "TRUNCATED" in res.stdout and "announces 30 frames" in res.stdout
    with pytest.warns(UserWarning, match="truncated"), open_frames(cut) as src:
        n = len(src)
        tr = src.meta["truncated"]
        assert n == tr["decoded"] - 1 < 30
        with open_frames(full) as ref:  # every frame used decodes as in the whole file
            for i in range(n):
                np.testing.assert_array_equal(src.read(i), ref.read(i))


@pytest.fixture
def cine(tmp_path):
    from granpiv.io import open_frames, write_cine

    path = tmp_path / "v.cine"
    with open_frames(SAMPLE) as src:
        write_cine(path, src.read_range(0, 6), fps=FPS)
    return path


def _pointers(path):
    from granpiv.io.cine import CineReader

    with CineReader(path) as r:
        hd = r.header
        return hd.off_image_offsets, hd.pointer_size, [int(p) for p in hd.pointers]


@pytest.mark.parametrize("fault", ["duplicate", "backwards"])
def test_a_cine_pointer_table_with_duplicates_or_going_back_is_an_error(tmp_path, cine, fault):
    off, size, ptr = _pointers(cine)
    if fault == "duplicate":
        ptr[3] = ptr[1]
    else:
        ptr[2], ptr[3] = ptr[3], ptr[2]
    fmt = "<I" if size == 4 else "<q"
    raw = bytearray(cine.read_bytes())
    for i, p in enumerate(ptr):
        struct.pack_into(fmt, raw, off + i * size, p)
    cine.write_bytes(bytes(raw))
    before = snapshot(tmp_path)
    one_line(run(["info", cine], cwd=tmp_path), match="pointer table")
    one_line(run(["analyze", cine, "--out", "r.h5"], cwd=tmp_path), match="pointer table")
    assert_unchanged(before)


def test_info_reads_the_last_frames_annotation(tmp_path, cine):
    off, size, ptr = _pointers(cine)
    raw = bytearray(cine.read_bytes())
    struct.pack_into("<I", raw, ptr[-1], 10**6)  # the last image's annotation size
    cine.write_bytes(bytes(raw))
    one_line(run(["info", cine], cwd=tmp_path), match="corrupt image 5")


@pytest.mark.parametrize("what", ["video", "config"])
@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "huge"])
def test_pipes_devices_and_huge_files_are_refused_not_read(tmp_path, what, kind):
    if kind == "fifo":
        path = tmp_path / "pipe"
        os.mkfifo(path)
    elif kind == "/dev/zero":
        path = "/dev/zero"
    else:
        if what == "video":
            pytest.skip("a large video is a video")
        path = tmp_path / "huge.toml"
        path.write_text("# " + "x" * (2 << 20) + "\n")
    if what == "video":
        args = ["analyze", path, "--out", "r.h5"]
        match = "not a regular file"
    else:
        args = ["analyze", SAMPLE, "-c", path, "--out", "r.h5"]
        match = "bytes, more than" if kind == "huge" else "not a regular file"
    one_line(run(args, cwd=tmp_path), match=match)
    if what == "video":
        one_line(run(["info", path], cwd=tmp_path), match=match)


def test_a_corrupt_png_is_one_line_without_libpng_noise_before_it(tmp_path, frames, fast):
    f = frames / "frame_000005.png"
    raw = bytearray(f.read_bytes())
    i = raw.index(b"IDAT") + 40  # inside the compressed pixels: the chunk's CRC fails
    raw[i : i + 16] = bytes(16)
    f.write_bytes(bytes(raw))
    before = snapshot(tmp_path)
    res = run(["analyze", "frames", "-c", "fast.toml", "--frames", "0:12", "--out", "r.h5"],
              cwd=tmp_path)  # fmt: skip
    one_line(res, match="frame_000005.png")
    assert "libpng" not in res.stderr
    assert_unchanged(before)

"""Image sequences, OpenCV video, and how open_frames picks a reader."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from granpiv.errors import ConfigError, FormatError
from granpiv.io import open_frames
from granpiv.io.base import NO_RATE
from granpiv.io.cine import CineReader
from granpiv.io.cine_writer import write_cine
from granpiv.io.sequence import ImageSequence, natural_key
from granpiv.io.video import VideoReader

JPEG_TOL = 6  # grey levels: JPEG of a smooth ramp


def _write_images(folder, frames, names):
    folder.mkdir(exist_ok=True)
    for f, name in zip(frames, names, strict=True):
        assert cv2.imwrite(str(folder / name), f)


def test_natural_sort_puts_f2_before_f10(tmp_path, rng):
    frames = rng.integers(0, 256, (12, 5, 6)).astype(np.uint8)
    names = [f"f{i}.png" for i in range(12)]
    _write_images(tmp_path / "s", frames, names)
    src = open_frames(tmp_path / "s", fps=10.0)
    assert [p.name for p in src.files][:3] == ["f0.png", "f1.png", "f2.png"]
    assert src.files[-1].name == "f11.png"
    np.testing.assert_array_equal(src.read_range(0, 12), frames)
    assert sorted(["a10", "a2", "a1"], key=natural_key) == ["a1", "a2", "a10"]


def test_times_from_granpiv_toml_beside_the_images_and_the_fps_option(tmp_path, rng):
    frames = rng.integers(0, 256, (4, 5, 6)).astype(np.uint8)
    _write_images(tmp_path / "s", frames, [f"x_{i:03d}.bmp" for i in range(4)])
    (tmp_path / "s" / "granpiv.toml").write_text(
        "fps = 2000\npx_per_cm = 12.5\n[piv]\nwindow = 32\n"
    )
    src = open_frames(tmp_path / "s")
    assert src.fps == 2000.0 and src.meta["px_per_cm"] == 12.5
    np.testing.assert_allclose(src.times, np.arange(4) / 2000.0)
    assert "granpiv.toml" in src.meta["time_source"]
    assert open_frames(tmp_path / "s", fps=50.0).fps == 50.0  # the option wins
    (tmp_path / "s" / "granpiv.toml").write_text("fsp = 2000\n")
    with pytest.raises(ConfigError, match="did you mean 'fps'"):
        open_frames(tmp_path / "s")


def test_without_any_fps_times_are_frame_numbers_and_say_so(tmp_path, rng):
    frames = rng.integers(0, 256, (3, 5, 6)).astype(np.uint8)
    _write_images(tmp_path / "s", frames, [f"{i}.png" for i in range(3)])
    src = open_frames(tmp_path / "s")
    np.testing.assert_array_equal(src.times, [0.0, 1.0, 2.0])
    assert src.meta["time_source"] == NO_RATE  # analyze refuses this without --fps


def test_glob_selects_files_and_a_size_mismatch_names_the_file(tmp_path, rng):
    frames = rng.integers(0, 256, (4, 5, 6)).astype(np.uint8)
    _write_images(tmp_path, frames, ["a1.png", "a2.png", "b1.png", "a3.png"])
    src = open_frames(str(tmp_path / "a*.png"))
    assert isinstance(src, ImageSequence) and len(src) == 3
    np.testing.assert_array_equal(src.read(2), frames[3])
    cv2.imwrite(str(tmp_path / "a4.png"), frames[0][:, :4])
    with pytest.raises(FormatError, match="a4.png: frame of 4 x 5"):
        open_frames(str(tmp_path / "a*.png"))  # the last file is checked on open


def test_multipage_16_bit_tiff_and_jpeg(tmp_path, rng):
    stack = rng.integers(0, 65536, (5, 7, 9)).astype(np.uint16)
    cv2.imwritemulti(str(tmp_path / "t.tiff"), list(stack))
    src = open_frames(tmp_path / "t.tiff", fps=1.0)
    assert len(src) == 5 and src.dtype == np.uint16 and src.bit_depth == 16
    np.testing.assert_array_equal(src.read_range(0, 5), stack)
    ramp = np.tile(np.linspace(20, 220, 32).astype(np.uint8), (16, 1))
    cv2.imwrite(str(tmp_path / "r.jpg"), ramp)
    jpg = open_frames(tmp_path / "r.jpg")
    assert np.abs(jpg.read(0).astype(int) - ramp).max() <= JPEG_TOL


def _video(path, frames, fourcc="FFV1", fps=40.0):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, frames.shape[:0:-1], False)
    if not w.isOpened():
        pytest.skip(f"no {fourcc} encoder in this OpenCV")
    for f in frames:
        w.write(f)
    w.release()


def test_lossless_video_is_frame_accurate_in_any_access_order(tmp_path, rng):
    frames = rng.integers(0, 256, (150, 16, 24)).astype(np.uint8)
    _video(tmp_path / "v.avi", frames)
    src = open_frames(tmp_path / "v.avi")
    assert isinstance(src, VideoReader) and len(src) == 150
    assert src.fps == 40.0
    np.testing.assert_allclose(src.times, np.arange(150) / 40.0, atol=1e-6)
    order = [0, 1, 1, 2, 149, 3, 80, 79, 10, 140, 0]
    for i in order:  # backward and long forward jumps included
        np.testing.assert_array_equal(src.read(i), frames[i])
    np.testing.assert_array_equal(src.read_range(60, 70), frames[60:70])
    assert not src.read(5).flags.writeable


def test_lossy_mp4_random_access_equals_sequential_decoding(tmp_path, rng):
    base = rng.integers(0, 256, (1, 32, 32)).astype(np.uint8)
    frames = np.stack([np.roll(base[0], k, axis=1) for k in range(90)])
    _video(tmp_path / "v.mp4", frames, "mp4v", 30.0)
    src = open_frames(tmp_path / "v.mp4")
    seq = [np.array(src.read(i)) for i in range(len(src))]
    again = open_frames(tmp_path / "v.mp4")
    for i in (89, 0, 45, 44, 12, 88, 70):
        np.testing.assert_array_equal(again.read(i), seq[i])


def test_content_beats_the_suffix(tmp_path, rng):
    frames = rng.integers(0, 256, (2, 4, 6)).astype(np.uint8)
    write_cine(tmp_path / "really_cine.png", frames, fps=10.0)
    assert isinstance(open_frames(tmp_path / "really_cine.png"), CineReader)
    cv2.imwrite(str(tmp_path / "img.png"), frames[0])
    (tmp_path / "really_png.cine").write_bytes((tmp_path / "img.png").read_bytes())
    assert isinstance(open_frames(tmp_path / "really_png.cine"), ImageSequence)


def test_a_list_of_files_is_an_image_sequence_in_the_given_order(tmp_path, rng):
    frames = rng.integers(0, 256, (3, 4, 5)).astype(np.uint8)
    _write_images(tmp_path, frames, ["c.png", "a.png", "b.png"])
    src = open_frames([tmp_path / "c.png", tmp_path / "a.png", tmp_path / "b.png"], fps=5.0)
    assert len(src) == 3
    np.testing.assert_array_equal(src.read(0), frames[0])

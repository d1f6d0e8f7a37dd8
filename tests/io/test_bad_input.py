"""Bad input: one clear GranpivError each, never a crash, a hang or a huge allocation."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granpiv.errors import FormatError, GranpivError, InputError, UnsupportedFormatError
from granpiv.io import open_frames
from granpiv.io.cine import CineReader
from granpiv.io.cine_writer import write_cine
from tests.helpers.iohelpers import N_FRAMES


def _read_all(path, **kw):
    with open_frames(path, **kw) as src:
        for i in range(len(src)):
            src.read(i)
        return src


@pytest.fixture
def cine_bytes(make_cine):
    path, _ = make_cine("P10", n=3, h=4, w=8)
    r = CineReader(path)
    sections = {
        "file header": 20,
        "image header": r.header.off_image_header + 10,
        "setup": r.header.off_setup + 200,
        "tagged blocks": r.header.off_setup + r.header.setup_length + 12,
        "pointer table": r.header.off_image_offsets + 4,
        "first image annotation": int(r.header.pointers[0]) + 2,
        "first image pixels": int(r.header.pointers[0]) + 8 + 3,
        "last byte": r.header.size - 1,
    }
    del r
    return path, path.read_bytes(), sections


@pytest.mark.parametrize(
    "section",
    [
        "file header",
        "image header",
        "setup",
        "tagged blocks",
        "pointer table",
        "first image annotation",
        "first image pixels",
        "last byte",
    ],
)
def test_truncated_at_every_section_is_a_format_error(cine_bytes, tmp_path, section):
    _, data, cuts = cine_bytes
    bad = tmp_path / "cut.cine"
    bad.write_bytes(data[: cuts[section]])
    with pytest.raises(FormatError, match="truncated|beyond the end|corrupt"):
        _read_all(bad)


def test_wrong_magic_zero_frames_and_empty_file(cine_bytes, tmp_path):
    path, data, _ = cine_bytes
    bad = tmp_path / "x.cine"
    bad.write_bytes(b"XX" + data[2:])
    with pytest.raises(UnsupportedFormatError, match="cine: no 'CI' magic"):
        open_frames(bad)
    with pytest.raises(FormatError, match="no 'CI' magic"):
        CineReader(bad)
    zero = bytearray(data)
    struct.pack_into("<I", zero, 20, 0)
    bad.write_bytes(zero)
    with pytest.raises(FormatError, match="zero frames"):
        open_frames(bad)
    bad.write_bytes(b"")
    with pytest.raises(FormatError, match="empty"):
        open_frames(bad)


def test_pointer_beyond_the_end_of_the_file(cine_bytes, tmp_path):
    path, data, _ = cine_bytes
    r = CineReader(path)
    off = r.header.off_image_offsets + 8
    del r
    bad = bytearray(data)
    struct.pack_into("<q", bad, off, len(data) + 10)
    (tmp_path / "p.cine").write_bytes(bad)
    with pytest.raises(FormatError, match="image 1 .* beyond the end"):
        open_frames(tmp_path / "p.cine")


def test_absurd_annotation_size_fails_on_read_without_allocating(cine_bytes, tmp_path):
    path, data, _ = cine_bytes
    p0 = int(CineReader(path).header.pointers[0])
    bad = bytearray(data)
    struct.pack_into("<I", bad, p0, 0xFFFF_FFF0)
    (tmp_path / "a.cine").write_bytes(bad)
    src = open_frames(tmp_path / "a.cine")  # opening stays instant: images are checked lazily
    np.testing.assert_array_equal(src.read(1), CineReader(path).read(1))
    with pytest.raises(FormatError, match="annotation size 4294967280"):
        src.read(0)


def test_zero_sized_tagged_block_is_an_error_not_a_hang(cine_bytes, tmp_path):
    path, data, _ = cine_bytes
    r = CineReader(path)
    at = r.header.off_setup + r.header.setup_length
    del r
    bad = bytearray(data)
    struct.pack_into("<I", bad, at, 0)
    (tmp_path / "t.cine").write_bytes(bad)
    with pytest.raises(FormatError, match="tagged block"):
        open_frames(tmp_path / "t.cine")


def test_image_size_smaller_than_the_frame(cine_bytes, tmp_path):
    path, data, _ = cine_bytes
    p0 = int(CineReader(path).header.pointers[0])
    bad = bytearray(data)
    struct.pack_into("<I", bad, p0 + 4, 3)
    (tmp_path / "s.cine").write_bytes(bad)
    with pytest.raises(FormatError, match="ImageSize 3"):
        open_frames(tmp_path / "s.cine").read(0)


def test_missing_path_empty_folder_and_non_image_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        open_frames(tmp_path / "nope.cine")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FormatError, match="no images"):
        open_frames(tmp_path / "empty")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(UnsupportedFormatError) as exc:
        open_frames(tmp_path / "notes.txt")
    for reader in ("cine:", "image sequence:", "video:"):
        assert reader in str(exc.value)
    fake = tmp_path / "fake.png"
    fake.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(50))
    with pytest.raises(FormatError, match="fake.png: cannot decode"):
        open_frames(fake)
    with pytest.raises(FormatError, match="no files match"):
        open_frames(str(tmp_path / "*.bmp"))


def test_unknown_reader_option_names_the_valid_ones(make_cine):
    path, _ = make_cine("8bit")
    with pytest.raises(InputError, match="linearize, bayer"):
        open_frames(path, fps=10.0)


def test_corrupt_video_is_a_format_error(tmp_path):
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"RIFF" + bytes(4) + b"AVI " + bytes(200))
    with pytest.raises(FormatError):
        open_frames(bad)


# ---------------------------------------------------------------- property-based
@pytest.fixture(scope="module")
def small_cine(tmp_path_factory):
    rng = np.random.default_rng(7)
    path = tmp_path_factory.mktemp("prop") / "small.cine"
    frames = rng.integers(0, 1024, size=(2, 4, 8)).astype(np.uint16)
    write_cine(path, frames, fps=100.0, packing="P10", setup_length=0x400, trigger_time=1e9)
    data = path.read_bytes()
    r = CineReader(path)
    regions = [
        (0, 44),  # file header
        (r.header.off_image_header, 40),
        (r.header.off_setup + 0x80, 0x20),  # around SETUP Length
        (r.header.off_setup + 0x2E0, 0xA8),  # serial, frame rate, versions, RealBPP
        (r.header.off_setup + r.header.setup_length, r.header.off_image_offsets + 16),
        (int(r.header.pointers[0]), 12),
    ]
    return data, regions


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_mutated_headers_never_crash_the_parser(small_cine, tmp_path, data):
    raw, regions = small_cine
    buf = bytearray(raw)
    for _ in range(data.draw(st.integers(1, 6))):
        start, length = data.draw(st.sampled_from(regions))
        pos = data.draw(st.integers(start, start + length - 1))
        value = data.draw(st.one_of(st.integers(0, 255), st.sampled_from([0, 1, 0x7F, 0xFF])))
        buf[pos % len(buf)] = value
    if data.draw(st.booleans()):
        buf = buf[: data.draw(st.integers(0, len(buf)))]
    path = tmp_path / "m.cine"
    path.write_bytes(bytes(buf))
    try:
        with CineReader(path, bayer="gray") as src:
            assert len(src) >= 1
            for i in range(min(len(src), 4)):
                img = src.read(i)
                assert img.shape == src.shape
            assert np.all(np.isfinite(src.times))
    except GranpivError:
        pass


def test_sequence_with_a_colour_image_is_converted_and_a_16_bit_one_rejected(tmp_path, rng):
    g = rng.integers(0, 256, (N_FRAMES, 6, 9)).astype(np.uint8)
    for i, f in enumerate(g):
        cv2.imwrite(str(tmp_path / f"a{i}.png"), f)
    cv2.imwrite(str(tmp_path / "a3.png"), cv2.cvtColor(g[3], cv2.COLOR_GRAY2BGR))
    src = open_frames(tmp_path)
    np.testing.assert_array_equal(src.read(3), g[3])  # gray -> BGR -> gray is exact
    cv2.imwrite(str(tmp_path / "a4.png"), g[4].astype(np.uint16) * 256)
    with pytest.raises(FormatError, match="a4.png: .* uint16, but the sequence is .* uint8"):
        src.read(4)

"""The .cine reader against files assembled field by field here, independently of granpiv's
writer and of the reader's own offset table.

Layout (Vision Research, "Cine File Format"; the same as pims.cine's sequential structures):

- CINEFILEHEADER, 44 bytes at 0: Type "CI", Headersize u16, Compression u16, Version u16,
  FirstMovieImage i32, TotalImageCount u32, FirstImageNo i32, ImageCount u32, OffImageHeader u32,
  OffSetup u32, OffImageOffsets u32, TriggerTime TIME64 (fractions u32, then seconds u32).
- BITMAPINFOHEADER, 40 bytes: biSize, biWidth, biHeight, biPlanes, biBitCount, biCompression,
  biSizeImage, biXPelsPerMeter, biYPelsPerMeter, biClrUsed, biClrImportant.
- SETUP, ``Length`` (u16 at 0x8E) bytes; the fields read are at the offsets of SETUP_AT below.
  Up to WhiteLevel they follow from the documented sequence of fields (as pims lays it out);
  CameraModel, fDecimation and dFrameRate lie beyond what pims reads: their offsets are
  confirmed by the four real files in ../shared/cine (REAL_SETUP, embedded here so that the
  check runs on a clean clone; test_real_files_hold_the_embedded_values checks the embedding).
- Tagged blocks after SETUP: BlockSize u32, Type u16, Reserved u16, data.  1002: TIME64 per
  image (fractions, seconds); 1003: exposure per image in 2^-32 s.
- Image pointer table (u64 with Version 1) at OffImageOffsets; each image: AnnotationSize u32,
  annotation, whose last u32 is ImageSize, then the pixels, rows bottom-up.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from granpiv.io import open_frames

# SETUP field -> (offset, struct format)
SETUP_AT = {
    "FrameRate16": (0x000, "<H"),
    "DescriptionOld": (0x013, "<121s"),
    "Length": (0x08E, "<H"),
    "Serial": (0x2E7, "<I"),
    "FrameRate": (0x300, "<I"),
    "Shutter": (0x304, "<I"),  # µs
    "CameraVersion": (0x318, "<I"),
    "FirmwareVersion": (0x31C, "<I"),
    "SoftwareVersion": (0x320, "<I"),
    "CFA": (0x328, "<I"),
    "RealBPP": (0x380, "<I"),
    "ShutterNs": (0x620, "<I"),
    "Description": (0x63C, "<4096s"),
    "BlackLevel": (0x1664, "<i"),
    "WhiteLevel": (0x1668, "<i"),
    "CameraModel": (0x2790, "<256s"),
    "fDecimation": (0x2894, "<f"),
    "dFrameRate": (0x28A0, "<d"),
}
SETUP_LENGTH = 0x28A8  # holds every field above

#: values the real Phantom files hold at those offsets (read once from ../shared/cine)
REAL_SETUP = {
    "pims_cine_781": {
        "Length": 10412,
        "FrameRate": 90000,
        "fDecimation": 10.0,
        "dFrameRate": 90000.0,
        "CameraModel": b"Phantom v2012",
        "RealBPP": 12,
        "Serial": 20861,
        "ShutterNs": 10000,
        "Shutter": 10,
        "CameraVersion": 25001,
        "BlackLevel": 64,
        "WhiteLevel": 4064,
    },
    "dice_packed_raw_12bpp": {
        "Length": 10384,
        "FrameRate": 100,
        "CameraModel": b"Phantom v1610",
        "RealBPP": 10,
        "Serial": 13509,
        "ShutterNs": 99000,
        "CameraVersion": 16001,
        "BlackLevel": 64,
        "WhiteLevel": 1014,
    },
    "dice_phantom_v9_raw_16bpp": {
        "Length": 10392,
        "FrameRate": 300,
        "fDecimation": 1.0,
        "CameraModel": b"Phantom v9.1",
        "RealBPP": 8,
        "Serial": 7140,
        "ShutterNs": 1000000,
        "CameraVersion": 91,
    },
}

TIME64 = 2.0**32


def _assemble(
    path,
    frames,
    *,
    setup: dict,
    first_image_no=-3,
    first_movie_image=-10,
    total_image_count=50,
    trigger=(1_700_000_000, 2**31),  # (seconds, fraction): half a second past
    stamps=None,  # (n,) float s since the trigger second, tag 1002
    exposures=None,  # (n,) float s, tag 1003
    setup_length=SETUP_LENGTH,
):
    """Write a Version 1 gray .cine of ``frames`` (n, h, w) uint8 or uint16, bottom-up rows."""
    n, h, w = frames.shape
    bits = 8 * frames.dtype.itemsize
    off_bi = 44
    off_setup = off_bi + 40
    s = bytearray(setup_length)
    struct.pack_into("<H", s, 0x8E, setup_length)
    for key, val in setup.items():
        off, fmt = SETUP_AT[key]
        struct.pack_into(fmt, s, off, val)
    tags = b""
    if stamps is not None:
        sec0 = trigger[0]
        raw = b"".join(
            struct.pack("<II", int(round((t % 1) * TIME64)) % 2**32, sec0 + int(t // 1))
            for t in stamps
        )
        tags += struct.pack("<IHH", 8 + len(raw), 1002, 0) + raw
    if exposures is not None:
        raw = b"".join(struct.pack("<I", int(round(e * TIME64))) for e in exposures)
        tags += struct.pack("<IHH", 8 + len(raw), 1003, 0) + raw
    off_ptr = off_setup + setup_length + len(tags)
    frame_bytes = h * w * frames.dtype.itemsize
    first_image = off_ptr + 8 * n
    image_size = 8 + frame_bytes  # an 8-byte annotation: AnnotationSize, ImageSize
    pointers = [first_image + k * image_size for k in range(n)]
    head = struct.pack(
        "<2sHHHiIiIIIIII",
        b"CI",
        44,
        0,  # gray
        1,  # 64-bit image pointers
        first_movie_image,
        total_image_count,
        first_image_no,
        n,
        off_bi,
        off_setup,
        off_ptr,
        trigger[1],
        trigger[0],
    )
    bi = struct.pack("<IiiHHIIiiII", 40, w, h, 1, bits, 0, frame_bytes, 0, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(head + bi + bytes(s) + tags + struct.pack(f"<{n}q", *pointers))
        for fr in frames:
            f.write(struct.pack("<II", 8, frame_bytes))
            f.write(np.ascontiguousarray(fr[::-1]).astype(fr.dtype.newbyteorder("<")).tobytes())
    return path


def _frames(rng, n=5, h=6, w=10, dtype=np.uint16, top=4095):
    return rng.integers(0, top + 1, size=(n, h, w)).astype(dtype)


def test_geometry_pixels_rows_and_counts(tmp_path, rng):
    frames = _frames(rng)
    frames[0, 0, :] = 4095  # the top row (stored last) is the brightest
    path = _assemble(tmp_path / "a.cine", frames, setup={"FrameRate": 250, "RealBPP": 12})
    with open_frames(path) as src:
        assert len(src) == 5 and src.shape == (6, 10) and src.dtype == np.uint16
        assert src.bit_depth == 12  # RealBPP, not the 16-bit container
        np.testing.assert_array_equal(src.read_range(0, 5), frames)
        assert src.first_image_number == -3
        assert src.meta["total_image_count"] == 50
        assert src.meta["container_bits"] == 16 and src.meta["setup_length"] == SETUP_LENGTH
        assert src.meta["pointer_width"] == 64


def test_8_bit_frames_and_a_short_setup(tmp_path, rng):
    """An old-style SETUP that ends before the late fields: only FrameRate16 and the rest up to
    its Length are read."""
    frames = _frames(rng, dtype=np.uint8, top=255)
    setup = {"FrameRate16": 500, "RealBPP": 8, "DescriptionOld": b"old camera"}
    path = _assemble(tmp_path / "b.cine", frames, setup=setup, setup_length=0x400)
    with open_frames(path) as src:
        np.testing.assert_array_equal(src.read_range(0, 5), frames)
        assert src.bit_depth == 8 and src.fps == 500.0
        assert src.meta["description"] == "old camera"
        np.testing.assert_allclose(src.times, (-3 + np.arange(5)) / 500.0, rtol=0, atol=1e-12)


def test_frame_rate_decimation_and_nominal_times(tmp_path, rng):
    # dFrameRate wins over FrameRate (which wins over FrameRate16); fDecimation divides it
    setup = {"FrameRate16": 7, "FrameRate": 1000, "dFrameRate": 1234.5, "fDecimation": 2.5}
    path = _assemble(tmp_path / "c.cine", _frames(rng), setup=setup)
    with open_frames(path) as src:
        assert src.fps == pytest.approx(1234.5 / 2.5, rel=1e-12)
        assert src.meta["recorded_fps"] == 1234.5 and src.meta["decimation"] == 2.5
        assert src.meta["time_source"] == "nominal"
        np.testing.assert_allclose(src.times, (-3 + np.arange(5)) / src.fps, rtol=0, atol=1e-12)
    path = _assemble(tmp_path / "d.cine", _frames(rng), setup={"FrameRate16": 7, "FrameRate": 800})
    with open_frames(path) as src:
        assert src.fps == 800.0


def test_time_and_exposure_blocks(tmp_path, rng):
    """Times are first_image_no / fps, then the differences of the 1002 timestamps (which
    need not be regular); exposures come from block 1003 in 2^-32 s."""
    stamps = 0.25 + np.array([0.0, 0.001, 0.0021, 0.0030, 1.0041])  # crosses a whole second
    exposures = np.array([100e-6, 101e-6, 102e-6, 103e-6, 104e-6])
    path = _assemble(
        tmp_path / "e.cine",
        _frames(rng),
        setup={"FrameRate": 1000, "ShutterNs": 5000},
        stamps=stamps,
        exposures=exposures,
    )
    with open_frames(path) as src:
        assert src.meta["time_source"] == "timestamps"
        want = -3 / 1000.0 + (stamps - stamps[0])
        np.testing.assert_allclose(src.times, want, rtol=0, atol=1e-9)  # TIME64: 2^-32 s steps
        np.testing.assert_allclose(src.exposures, exposures, rtol=0, atol=1e-9)
        assert src.meta["exposure_s"] == pytest.approx(np.median(exposures), abs=1e-9)


def test_camera_fields_and_trigger_time(tmp_path, rng):
    setup = {
        "FrameRate": 100,
        "Serial": 424242,
        "CameraVersion": 2012,
        "FirmwareVersion": 17,
        "SoftwareVersion": 803,
        "ShutterNs": 12345,
        "Shutter": 99,
        "BlackLevel": -3,
        "WhiteLevel": 4000,
        "CameraModel": b"Phantom TEST",
        "Description": b"dry ice, run 7",
        "DescriptionOld": b"not this one",
    }
    path = _assemble(tmp_path / "f.cine", _frames(rng), setup=setup)
    with open_frames(path) as src:
        m = src.meta
        assert m["serial"] == 424242 and m["camera"] == "Phantom TEST"
        assert m["camera_version"] == 2012
        assert m["firmware_version"] == 17 and m["software_version"] == 803
        assert m["exposure_s"] == pytest.approx(12345e-9, rel=1e-12)  # ShutterNs before Shutter
        assert m["black_level"] == -3 and m["white_level"] == 4000
        assert m["description"] == "dry ice, run 7"
        assert m["trigger_time"].startswith("2023-11-14T22:13:20.5")  # 1.7e9 s + 2^31 / 2^32
    setup = {"FrameRate": 100, "Shutter": 99, "CameraVersion": 91}
    path = _assemble(tmp_path / "g.cine", _frames(rng), setup=setup)
    with open_frames(path) as src:
        assert src.meta["exposure_s"] == pytest.approx(99e-6, rel=1e-12)  # µs
        assert src.meta["camera"] == "Phantom v91"  # no CameraModel: from CameraVersion


@pytest.mark.parametrize("name", sorted(REAL_SETUP))
def test_setups_as_the_real_cameras_write_them(tmp_path, rng, name):
    """The real files' SETUP values (embedded), placed at the documented offsets, read back
    as the cameras meant them: runs on a clean clone without ../shared/cine."""
    vals = dict(REAL_SETUP[name])
    length = vals.pop("Length")
    path = _assemble(tmp_path / "r.cine", _frames(rng), setup=vals, setup_length=length)
    with open_frames(path) as src:
        m = src.meta
        assert m["camera"] == vals["CameraModel"].decode()
        assert m["serial"] == vals["Serial"] and src.bit_depth == vals["RealBPP"]
        assert m["exposure_s"] == pytest.approx(vals["ShutterNs"] * 1e-9, rel=1e-12)
        fps = vals.get("dFrameRate", vals["FrameRate"]) / vals.get("fDecimation", 1.0)
        assert src.fps == pytest.approx(fps, rel=1e-12)
        if "BlackLevel" in vals:
            assert (m["black_level"], m["white_level"]) == (vals["BlackLevel"], vals["WhiteLevel"])


@pytest.mark.realdata
@pytest.mark.parametrize("name", sorted(REAL_SETUP))
def test_real_files_hold_the_embedded_values(shared_cine, name):
    """The embedded REAL_SETUP are what the real files hold at the documented offsets, and the
    reader's metadata of the real files agree with them."""
    raw = (shared_cine / f"{name}.cine").read_bytes()
    off_setup = struct.unpack_from("<I", raw, 28)[0]
    for key, want in REAL_SETUP[name].items():
        off, fmt = SETUP_AT[key]
        (got,) = struct.unpack_from(fmt, raw, off_setup + off)
        if isinstance(got, bytes):
            got = got.split(b"\0", 1)[0]
        assert got == want, key
    vals = REAL_SETUP[name]
    with open_frames(shared_cine / f"{name}.cine") as src:
        assert src.meta["camera"] == vals["CameraModel"].decode()
        assert src.meta["serial"] == vals["Serial"]
        assert src.meta["recorded_fps"] == vals.get("dFrameRate", vals["FrameRate"])

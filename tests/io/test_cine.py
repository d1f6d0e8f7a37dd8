"""Phantom .cine: round trips through our writer, layout variants, kernels against references."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io import open_frames
from granpiv.io._kernels import pack_p10, pack_p12, unpack_p10, unpack_p12
from granpiv.io.cine import (
    FILE_HEADER,
    SETUP_FIELDS,
    TAG_HEAD,
    CineReader,
    bayer_to_gray,
    p10_linearization_table,
)
from granpiv.io.cine_writer import CineWriter, write_cine
from tests.helpers.iohelpers import CINE_VARIANTS, N_FRAMES, TRIGGER

TIME64_STEP = 2.0**-32  # s: resolution of a TIME64 stamp
TIME_TOL = 4 * TIME64_STEP  # two roundings (trigger, frame) on each of two stamps


def patch(path, offset: int, fmt: str, value) -> None:
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(struct.pack(fmt, value))


def header_fields(path):
    with open(path, "rb") as f:
        return FILE_HEADER.unpack(f.read(FILE_HEADER.size))


# ------------------------------------------------------------------ references for the kernels
def unpack_reference(raw: np.ndarray, bits: int, n: int) -> np.ndarray:
    """Slow, obvious: the bit stream MSB first, cut into ``bits``-bit words."""
    stream = np.unpackbits(raw.astype(np.uint8))[: n * bits].reshape(n, bits)
    weights = 1 << np.arange(bits - 1, -1, -1)
    return (stream.astype(np.int64) * weights).sum(axis=1).astype(np.uint16)


@pytest.mark.parametrize("bits", [10, 12])
@pytest.mark.parametrize("n", [4, 7, 64, 1001])
def test_unpack_kernels_match_bitstream_reference(bits, n, rng):
    raw = rng.integers(0, 256, size=(bits * n + 7) // 8).astype(np.uint8)
    out = np.empty(n, dtype=np.uint16)
    (unpack_p10 if bits == 10 else unpack_p12)(raw, out)
    np.testing.assert_array_equal(out, unpack_reference(raw, bits, n))


@pytest.mark.parametrize("bits", [10, 12])
@pytest.mark.parametrize("n", [4, 5, 6, 7, 999])
def test_pack_inverts_unpack(bits, n, rng):
    pix = rng.integers(0, 1 << bits, size=n).astype(np.uint16)
    raw = np.empty((bits * n + 7) // 8, dtype=np.uint8)
    (pack_p10 if bits == 10 else pack_p12)(pix, raw)
    np.testing.assert_array_equal(unpack_reference(raw, bits, n), pix)


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("variant", sorted(CINE_VARIANTS))
def test_round_trip_pixels_times_exposure(variant, make_cine):
    path, frames = make_cine(variant, fps=1000.0)
    with CineReader(path) as r:
        assert len(r) == N_FRAMES
        np.testing.assert_array_equal(r.read_range(0, len(r)), frames)
        assert r.first_image_number == -3
        assert r.fps == pytest.approx(1000.0)
        expected_t = (np.arange(N_FRAMES) - 3) / 1000.0
        np.testing.assert_allclose(r.times, expected_t, rtol=0, atol=TIME_TOL)
        bits = CINE_VARIANTS[variant][1]
        assert r.bit_depth == bits
        assert r.meta["time_source"] == "timestamps"
        assert r.meta["exposure_s"] == pytest.approx(0.9e-3, abs=1e-9)
        assert r.meta["trigger_time"] == "2023-11-14T22:13:20.250000Z"
        assert r.meta["pointer_width"] == CINE_VARIANTS[variant][0].get("pointer_width", 64)


def test_plain_frames_are_zero_copy_views_of_the_map(make_cine):
    path, frames = make_cine("16bit-12real")
    r = CineReader(path)
    f = r.read(2)
    assert not f.flags.writeable
    assert np.shares_memory(f, r._mm)
    assert f.base is not None
    np.testing.assert_array_equal(f, frames[2])


def test_rows_are_stored_bottom_up_for_plain_and_top_down_for_packed(tmp_path):
    ramp8 = np.repeat(np.arange(6, dtype=np.uint8)[:, None], 8, axis=1)[None]
    write_cine(tmp_path / "a.cine", ramp8, fps=10.0)
    r = CineReader(tmp_path / "a.cine")
    first_stored = r.raw_bytes(0)[:8]
    assert np.all(first_stored == 5)  # bottom row first on disk
    assert r.read(0)[0, 0] == 0  # row 0 at the top once read
    ramp = ramp8.astype(np.uint16)
    write_cine(tmp_path / "p.cine", ramp, fps=10.0, packing="P12L")
    r = CineReader(tmp_path / "p.cine")
    assert unpack_reference(r.raw_bytes(0), 12, 8)[0] == 0  # top row first on disk
    np.testing.assert_array_equal(r.read(0), ramp[0])


def test_streaming_without_a_frame_count_and_explicit_times(tmp_path, rng):
    frames = rng.integers(0, 256, size=(5, 9, 11)).astype(np.uint8)
    times = np.array([0.0, 0.001, 0.002, 0.005, 0.006])  # two frames dropped after index 2
    exposures = np.array([1e-4, 2e-4, 3e-4, 4e-4, 5e-4])
    with CineWriter(tmp_path / "s.cine", 11, 9, fps=1000.0, max_frames=100) as w:
        for f, t, e in zip(frames, times, exposures, strict=True):
            w.append(f, time=t, exposure=e)
    r = CineReader(tmp_path / "s.cine")
    assert len(r) == 5
    np.testing.assert_array_equal(r.read_range(0, 5), frames)
    np.testing.assert_allclose(r.times, times, atol=TIME_TOL)
    np.testing.assert_allclose(r.exposures, exposures, atol=TIME64_STEP)


def test_tagged_blocks_in_any_order_with_range_data_between(make_cine):
    path, frames = make_cine("8bit")
    r = CineReader(path)
    start_time, len_time = r.header.tags[1002]
    start_exp, len_exp = r.header.tags[1003]
    end = r.header.off_image_offsets
    area0 = r.header.off_setup + r.header.setup_length
    with open(path, "rb") as f:
        data = bytearray(f.read())
    time_body = bytes(data[start_time : start_time + len_time])
    exp_body = bytes(data[start_exp : start_exp + len_exp])
    del r
    # rebuild the block area as exposure, range data, time; move the pointer table to suit
    range_body = bytes(range(24))
    blocks = (
        TAG_HEAD.pack(8 + len(exp_body), 1003, 0)
        + exp_body
        + TAG_HEAD.pack(8 + len(range_body), 1004, 0)
        + range_body
        + TAG_HEAD.pack(8 + len(time_body), 1002, 0)
        + time_body
    )
    shift = len(blocks) - (end - area0)
    new = data[:area0] + blocks + data[end:]
    # header: OffImageOffsets, then every pointer, move by `shift`
    struct.pack_into("<I", new, 32, end + shift)
    ptr = np.frombuffer(bytes(new[end + shift : end + shift + 8 * N_FRAMES]), "<i8") + shift
    new[end + shift : end + shift + 8 * N_FRAMES] = ptr.astype("<i8").tobytes()
    with open(path, "wb") as f:
        f.write(new)
    r = CineReader(path)
    assert sorted(r.header.tags) == [1002, 1003, 1004]
    np.testing.assert_array_equal(r.read_range(0, N_FRAMES), frames)
    np.testing.assert_allclose(r.times, (np.arange(N_FRAMES) - 3) / 1000.0, atol=TIME_TOL)
    assert r.meta["time_source"] == "timestamps"


def test_frame_rate_preference_dframerate_framerate_decimation(make_cine):
    path, _ = make_cine("8bit", fps=1000.0)
    off_setup = header_fields(path)[9]
    patch(path, off_setup + SETUP_FIELDS["dFrameRate"][0], "<d", 3000.0)
    assert CineReader(path).fps == 3000.0  # dFrameRate wins over FrameRate (1000)
    patch(path, off_setup + SETUP_FIELDS["dFrameRate"][0], "<d", 0.0)
    assert CineReader(path).fps == 1000.0  # then FrameRate
    patch(path, off_setup + SETUP_FIELDS["fDecimation"][0], "<f", 4.0)
    r = CineReader(path)
    assert r.fps == 250.0  # divided by the save decimation
    assert r.meta["recorded_fps"] == 1000.0 and r.meta["decimation"] == 4.0


def test_short_setup_reads_only_fields_inside_its_length(make_cine):
    path, frames = make_cine("16bit-short-setup")
    r = CineReader(path)
    assert r.meta["setup_length"] == 0x400
    # CameraModel (0x2790), BlackLevel (0x1664), dFrameRate lie beyond 0x400: absent, not garbage
    assert r.meta["camera"] is None
    assert r.meta["black_level"] is None and r.meta["white_level"] is None
    assert r.bit_depth == 12  # RealBPP (0x380) is inside
    assert r.fps == 1000.0  # from FrameRate
    np.testing.assert_array_equal(r.read(3), frames[3])


def test_oldest_setup_has_no_real_bpp_and_falls_back_to_the_stored_depth(make_cine):
    path, frames = make_cine("8bit-oldest-setup")
    r = CineReader(path)
    assert r.bit_depth == 8 and r.fps == 1000.0  # FrameRate16 only
    np.testing.assert_array_equal(r.read(6), frames[6])


def test_p10_linearize_maps_codes_through_the_vendor_table(make_cine):
    lut = p10_linearization_table()
    assert lut.shape == (1024,) and np.all(np.diff(lut.astype(int)) >= 0)
    assert lut[0] < 8 and lut[-1] == 4095
    path, frames = make_cine("P10")
    lin = CineReader(path, linearize=True)
    assert lin.bit_depth == 12 and lin.meta["linearized"]
    np.testing.assert_array_equal(lin.read_range(0, N_FRAMES), lut[frames])
    with pytest.raises(InputError):
        CineReader(make_cine("8bit")[0], linearize=True)


@pytest.mark.parametrize("h, w", [(3, 5), (1, 7), (5, 1)])
def test_packed_frames_whose_pixel_count_is_not_a_multiple_of_the_group(make_cine, h, w):
    for variant in ("P10", "P12L"):
        path, frames = make_cine(variant, h=h, w=w)
        np.testing.assert_array_equal(CineReader(path).read_range(0, N_FRAMES), frames)


def _as_raw_bayer(path):
    patch(path, 4, "<H", 2)  # Compression 2: raw Bayer
    off_setup = header_fields(path)[9]
    patch(path, off_setup + SETUP_FIELDS["CFA"][0], "<I", 0x0100_0003)  # high byte: flags


def test_raw_bayer_reads_as_the_mosaic_or_as_gray(make_cine):
    path, frames = make_cine("8bit", h=8, w=10)
    _as_raw_bayer(path)
    mosaic = CineReader(path)
    assert mosaic.meta["colour"] == "raw bayer" and mosaic.meta["cfa"] == 3
    np.testing.assert_array_equal(mosaic.read(1), frames[1])
    gray = open_frames(path, bayer="gray")
    np.testing.assert_array_equal(gray.read(1), bayer_to_gray(frames[1]))


@pytest.mark.parametrize("phase", [(0, 0), (0, 1), (1, 0), (1, 1)])
def test_bayer_to_gray_gives_r_plus_2g_plus_b_over_4_for_every_cfa_phase(phase):
    r_val, g_val, b_val = 200, 100, 40
    tile = np.array([[r_val, g_val], [g_val, b_val]], dtype=np.uint8)
    mosaic = np.roll(np.tile(tile, (4, 5)), phase, axis=(0, 1))
    gray = bayer_to_gray(mosaic)
    expected = (r_val + 2 * g_val + b_val) / 4
    assert np.all(gray[:-1, :-1] == expected)


def test_interpolated_colour_is_converted_to_gray(tmp_path, rng):
    h, w = 6, 4
    bgr = rng.integers(0, 256, size=(3, h, w, 3)).astype(np.uint8)
    # write the BGR bytes as an 8-bit file 3x as wide, then declare it 24-bit colour
    write_cine(tmp_path / "c.cine", bgr.reshape(3, h, 3 * w), fps=50.0)
    off_bitmap = header_fields(tmp_path / "c.cine")[8]
    patch(tmp_path / "c.cine", off_bitmap + 4, "<i", w)
    patch(tmp_path / "c.cine", off_bitmap + 14, "<H", 24)
    r = CineReader(tmp_path / "c.cine")
    assert r.shape == (h, w) and r.meta["colour"].startswith("colour")
    luma = 0.114 * bgr[..., 0] + 0.587 * bgr[..., 1] + 0.299 * bgr[..., 2]
    np.testing.assert_array_equal(r.read(2), np.rint(luma[2]).astype(np.uint8))


def test_files_larger_than_4_gib_with_64_bit_pointers(tmp_path, rng):
    """A sparse file whose last image sits beyond 4 GiB (only a few kB on disk)."""
    path, frames = tmp_path / "big.cine", rng.integers(0, 256, (2, 16, 16)).astype(np.uint8)
    write_cine(path, frames, fps=100.0, trigger_time=TRIGGER)
    r = CineReader(path)
    p1 = int(r.header.pointers[1])
    image = bytes(r._mm[p1 : p1 + 8 + 256])
    off_ptr = r.header.off_image_offsets
    del r
    far = 5 * 2**30 + 12_345 * 16
    with open(path, "r+b") as f:
        f.seek(far)
        f.write(image)
        f.seek(off_ptr + 8)
        f.write(struct.pack("<q", far))
    try:
        r = CineReader(path)
    except OSError as exc:  # pragma: no cover - a filesystem without sparse files
        pytest.skip(f"cannot map a sparse 5 GiB file here: {exc}")
    assert r.header.size > 2**32
    np.testing.assert_array_equal(r.read(1), frames[1])
    np.testing.assert_array_equal(r.read(0), frames[0])


def test_32_bit_pointers_refuse_files_beyond_4_gib(tmp_path):
    w = CineWriter(tmp_path / "x.cine", 8, 8, pointer_width=32, frame_count=2)
    w._pos = 2**32 - 16  # as if 4 GiB had been written already
    with pytest.raises(InputError, match="4 GiB"):
        w.append(np.zeros((8, 8), np.uint8))
    w._f.close()


@pytest.mark.parametrize(
    "kwargs, frame, match",
    [
        ({"bit_depth": 8}, np.full((4, 5), 256, np.uint16), "0..255"),
        ({"packing": "P10"}, np.full((4, 5), 1024, np.uint16), "0..1023"),
        ({"bit_depth": 16, "real_bpp": 12}, np.full((4, 5), 4096, np.uint16), "0..4095"),
        ({"bit_depth": 8}, np.zeros((5, 4), np.uint8), "shape"),
        ({"bit_depth": 8}, np.zeros((4, 5), np.float32), "integer"),
    ],
)
def test_writer_refuses_frames_that_do_not_fit(tmp_path, kwargs, frame, match):
    with pytest.raises(InputError, match=match):
        with CineWriter(tmp_path / "w.cine", 5, 4, **kwargs) as w:
            w.append(frame)
    assert not (tmp_path / "w.cine").exists()  # a failed write leaves no half file


def test_writer_refuses_bad_options(tmp_path):
    for kw in ({"bit_depth": 12}, {"packing": "P9"}, {"fps": 0.0}, {"setup_length": 10}):
        with pytest.raises(InputError):
            CineWriter(tmp_path / "o.cine", 4, 4, **kw)
    with pytest.raises(InputError):
        write_cine(tmp_path / "e.cine", [])
    w = CineWriter(tmp_path / "z.cine", 4, 4)
    with pytest.raises(InputError, match="no frames"):
        w.close()


def test_read_range_survives_short_reads(make_cine, monkeypatch):
    """preadv may return fewer bytes than asked; the packed reader must finish the job."""
    import os as _os

    real = _os.preadv

    def short(fd, buffers, offset):  # at most a third of what was asked, at least 1 byte
        first = memoryview(buffers[0]).cast("B")
        return real(fd, [first[: max(1, first.nbytes // 3)]], offset)

    monkeypatch.setattr("granpiv.io.cine.os.preadv", short)
    p10, packed = make_cine("P10")
    np.testing.assert_array_equal(CineReader(p10).read_range(0, N_FRAMES), packed)


def test_short_or_non_increasing_time_block_falls_back_to_the_nominal_rate(make_cine):
    path, frames = make_cine("8bit", fps=500.0)
    r = CineReader(path)
    start, _ = r.header.tags[1002]
    del r
    patch(path, start + 8 * 3, "<Q", 0)  # stamp 3 jumps back to 1970
    r = CineReader(path)
    assert r.meta["time_source"] == "nominal"
    np.testing.assert_allclose(r.times, (np.arange(N_FRAMES) - 3) / 500.0)
    np.testing.assert_array_equal(r.read(3), frames[3])


def test_no_frame_rate_anywhere_is_a_format_error(make_cine):
    from granpiv.errors import FormatError

    path, _ = make_cine("8bit", time_block=False)
    off_setup = header_fields(path)[9]
    for key, fmt in (("dFrameRate", "<d"), ("FrameRate", "<I"), ("FrameRate16", "<H")):
        patch(path, off_setup + SETUP_FIELDS[key][0], fmt, 0)
    with pytest.raises(FormatError, match="no frame rate"):
        CineReader(path)


def test_timestamps_alone_give_the_rate_when_setup_has_none(make_cine):
    path, _ = make_cine("8bit", fps=400.0)
    off_setup = header_fields(path)[9]
    for key, fmt in (("dFrameRate", "<d"), ("FrameRate", "<I"), ("FrameRate16", "<H")):
        patch(path, off_setup + SETUP_FIELDS[key][0], fmt, 0)
    assert CineReader(path).fps == pytest.approx(400.0, rel=1e-6)


def test_read_range_into_a_strided_buffer(make_cine):
    for variant in ("8bit", "P10"):
        path, frames = make_cine(variant)
        buf = np.zeros((N_FRAMES, *frames.shape[1:], 2), dtype=frames.dtype)[..., 0]
        assert not buf.flags.c_contiguous
        CineReader(path).read_range(0, N_FRAMES, out=buf)
        np.testing.assert_array_equal(buf, frames)


@pytest.mark.parametrize("variant", ["8bit", "16bit-12real", "P10", "P12L", "P12L-annotated"])
def test_our_files_read_the_same_in_pims(variant, make_cine):
    """An independent reader agrees on our writer's output (pims ignores u32 pointers, so 64)."""
    import warnings

    pims = pytest.importorskip("pims")
    path, frames = make_cine(variant)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = pims.Cine(str(path))
        assert len(ref) == N_FRAMES
        for i in range(N_FRAMES):
            np.testing.assert_array_equal(np.asarray(ref[i]), frames[i])
        stamps = np.array([d.timestamp() + frac for d, frac in ref.frame_time_stamps])
    np.testing.assert_allclose(np.diff(stamps), 1e-3, atol=1e-6)

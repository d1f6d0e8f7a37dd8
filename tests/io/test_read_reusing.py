"""``FrameSource.read_reusing``: the frames ``read`` gives, read into a caller's buffer
(a .cine's plain frames by one pread each, issue 17), and the video stream that uses it."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.io import open_frames
from granpiv.io.arrays import ArrayFrames
from granpiv.io.cine import CineReader
from tests.helpers.iohelpers import CINE_VARIANTS, N_FRAMES
from tests.io.test_cine import _as_raw_bayer


@pytest.mark.parametrize("variant", sorted(CINE_VARIANTS))
def test_every_frame_equals_read_and_the_buffer_is_reused(variant, make_cine):
    path, frames = make_cine(variant)
    with CineReader(path) as r:
        buf = None
        for i in [*range(N_FRAMES), N_FRAMES - 1, 0, -1]:
            frame, new = r.read_reusing(i, buf)
            expected = r.read(i)
            assert frame.shape == expected.shape and frame.dtype == expected.dtype
            np.testing.assert_array_equal(frame, expected)
            np.testing.assert_array_equal(frame, frames[i])
            if r.packing is None:  # plain frames: copied into the caller's buffer
                assert new is not None and not np.shares_memory(frame, r._mm)
                assert np.shares_memory(frame, new)
                if buf is not None:
                    assert new is buf  # the same buffer, overwritten
            else:  # packed frames are decoded by read
                assert new is None
            buf = new


def test_a_buffer_of_another_frame_size_is_replaced(make_cine):
    path, frames = make_cine("16bit-12real")
    with CineReader(path) as r:
        small = np.zeros(7, np.uint8)
        frame, buf = r.read_reusing(1, small)
        np.testing.assert_array_equal(frame, frames[1])
        assert buf is not small and small.sum() == 0


def test_raw_bayer_as_gray_is_read_as_read_gives_it(make_cine):
    path, frames = make_cine("8bit", h=8, w=10)
    _as_raw_bayer(path)
    gray = open_frames(path, bayer="gray")
    frame, buf = gray.read_reusing(1)
    np.testing.assert_array_equal(frame, gray.read(1))
    assert buf is None
    mosaic = CineReader(path)
    frame, buf = mosaic.read_reusing(1)
    np.testing.assert_array_equal(frame, frames[1])
    assert buf is not None


def test_a_slice_reads_its_parents_frames(make_cine):
    path, frames = make_cine("8bit")
    with CineReader(path) as r:
        part = r[1:N_FRAMES:2]
        frame, buf = part.read_reusing(1)
        np.testing.assert_array_equal(frame, frames[3])
        frame, _ = part.read_reusing(-1, buf)
        np.testing.assert_array_equal(frame, part.read(-1))
        with pytest.raises(IndexError):
            part.read_reusing(len(part))


def test_other_sources_give_read_and_no_buffer():
    stack = np.arange(3 * 4 * 5, dtype=np.uint8).reshape(3, 4, 5)
    src = ArrayFrames(stack, fps=10.0)
    frame, buf = src.read_reusing(2)
    np.testing.assert_array_equal(frame, stack[2])
    assert buf is None


def test_the_stream_of_a_cine_equals_the_stream_of_its_frames_in_memory(tmp_path):
    """The video PIV on a .cine (frames read into three recycled buffers) and on the same
    frames held in memory give the same fields, bit for bit."""
    from granpiv.io.cine_writer import write_cine
    from granpiv.piv import iter_piv_video

    rng = np.random.default_rng(5)
    n, h, w = 12, 96, 128
    frames = np.zeros((n, h, w), np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]
    for k in range(n):  # disks drifting right, on a noisy plate
        img = rng.integers(0, 30, (h, w))
        for cy, cx in ((30, 20), (60, 50), (40, 90)):
            img[(yy - cy) ** 2 + (xx - cx - 2 * k) ** 2 < 36] = 220
        frames[k] = img
    path = write_cine(tmp_path / "drift.cine", frames, fps=100.0)
    cfg = {"piv": {"window": 16, "step": 8}, "pipeline": {"jobs": 2, "chunk_pairs": 4}}
    with CineReader(path) as r:
        from_file = [f for _, _, _, f in iter_piv_video(r, cfg)]
    in_memory = [f for _, _, _, f in iter_piv_video(ArrayFrames(frames, fps=100.0), cfg)]
    assert len(from_file) == len(in_memory) == n - 1
    moved = 0
    for a, b in zip(from_file, in_memory, strict=True):
        for name in ("u", "v", "valid", "mass", "weight", "peak_ratio"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        moved += int(np.sum(a.valid & (np.abs(a.u - 2.0) < 0.5)))
    assert moved > 0  # the disks' motion was measured, not only empty windows

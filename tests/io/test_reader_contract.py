"""The contract every FrameSource passes (pims' common-test idea): one suite, every reader."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io import FrameSource, open_frames
from tests.helpers.iohelpers import CINE_VARIANTS, N_FRAMES, random_frames

MAX_PICKLE_BYTES = 4096
REQUIRED_META = ("format", "camera", "exposure_s", "trigger_time", "description")


def _cine(variant):
    def make(tmp_path, rng, make_cine):
        path, frames = make_cine(variant)
        return open_frames(path), frames

    return make


def _sequence(suffix, bits=8, lossless=True):
    def make(tmp_path, rng, make_cine):
        frames = random_frames(rng, bits)
        if not lossless:  # smooth content so JPEG stays close; only self-consistency is checked
            frames = (np.linspace(0, 200, frames.shape[2])[None, None, :] + 0 * frames).astype(
                np.uint8
            )
        for i, f in enumerate(frames):
            assert cv2.imwrite(str(tmp_path / f"img_{i}{suffix}"), f)
        return open_frames(tmp_path, fps=250.0), frames if lossless else None

    return make


def _multipage_tiff(tmp_path, rng, make_cine):
    frames = random_frames(rng, 16)
    assert cv2.imwritemulti(str(tmp_path / "stack.tif"), list(frames))
    return open_frames(tmp_path / "stack.tif", fps=50.0), frames


def _video(tmp_path, rng, make_cine):
    frames = random_frames(rng, 8)
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(
        str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, frames.shape[:0:-1], False
    )
    if not w.isOpened():
        pytest.skip("OpenCV has no FFV1 encoder here")
    for f in frames:
        w.write(f)
    w.release()
    return open_frames(path), frames


def _hdf5_stack(tmp_path, rng, make_cine):
    from granpiv.io.truth import FrameStackWriter

    frames = random_frames(rng, 12).astype(np.uint16)
    path = tmp_path / "stack.h5"
    with FrameStackWriter(path, frames.shape[1:], frames.dtype, 40.0, 12, None) as w:
        w.append(frames, np.arange(len(frames)) / 40.0)
    return open_frames(path), frames


def _array(bits):
    def make(tmp_path, rng, make_cine):
        from granpiv.io import ArrayFrames

        frames = random_frames(rng, bits)
        return ArrayFrames(frames, fps=60.0), frames

    return make


def _pims(tmp_path, rng, make_cine):
    pims = pytest.importorskip("pims")
    from granpiv.io import from_pims

    frames = random_frames(rng, 8)
    for i, f in enumerate(frames):
        assert cv2.imwrite(str(tmp_path / f"img_{i}.png"), f)
    return from_pims(pims.ImageSequence(str(tmp_path / "*.png")), fps=30.0), frames


def _slice_of_cine(tmp_path, rng, make_cine):
    path, frames = make_cine("P12L", n=N_FRAMES + 5)
    return open_frames(path)[2 : 2 + N_FRAMES], frames[2 : 2 + N_FRAMES]


def _strided_slice_of_pngs(tmp_path, rng, make_cine):
    frames = random_frames(rng, 8, n=2 * N_FRAMES + 1)
    for i, f in enumerate(frames):
        assert cv2.imwrite(str(tmp_path / f"img_{i:03d}.png"), f)
    src = open_frames(tmp_path, fps=250.0)
    return src[1::2][: N_FRAMES + 3][:N_FRAMES], frames[1::2][:N_FRAMES]  # a slice of a slice


FACTORIES = {f"cine-{v}": _cine(v) for v in CINE_VARIANTS}
FACTORIES.update(
    {
        "png-8": _sequence(".png", 8),
        "png-16": _sequence(".png", 16),
        "tiff-16": _sequence(".tif", 16),
        "tiff-multipage-16": _multipage_tiff,
        "bmp-8": _sequence(".bmp", 8),
        "jpeg-8": _sequence(".jpg", 8, lossless=False),
        "video-ffv1": _video,
        "hdf5-stack": _hdf5_stack,
        # issue 10: in-memory frames, a pims reader, and slices pass the same contract
        "array-8": _array(8),
        "array-16": _array(16),
        "pims-png": _pims,
        "slice-cine": _slice_of_cine,
        "slice-png-step-2": _strided_slice_of_pngs,
    }
)


@pytest.fixture(params=sorted(FACTORIES))
def source(request, tmp_path, rng, make_cine):
    src, expected = FACTORIES[request.param](tmp_path, rng, make_cine)
    yield src, expected
    src.close()


def test_length_shape_dtype(source):
    src, _ = source
    assert isinstance(src, FrameSource)
    assert len(src) == N_FRAMES
    h, w = src.shape
    for i in (0, len(src) - 1):
        f = src.read(i)
        assert f.shape == (h, w)
        assert f.dtype == src.dtype


def test_values_fit_the_bit_depth(source):
    src, _ = source
    assert 1 <= src.bit_depth <= 8 * src.dtype.itemsize
    top = max(int(src.read(i).max()) for i in range(len(src)))
    assert top <= (1 << src.bit_depth) - 1


def test_frames_equal_what_was_written(source):
    src, expected = source
    if expected is None:
        pytest.skip("lossy format: only self-consistency is checked")
    for i in range(len(src)):
        np.testing.assert_array_equal(src.read(i), expected[i])


def test_read_range_matches_read(source):
    src, _ = source
    n = len(src)
    block = src.read_range(1, n - 1)
    assert block.shape == (n - 2, *src.shape)
    for k, i in enumerate(range(1, n - 1)):
        np.testing.assert_array_equal(block[k], src.read(i))
    assert src.read_range(2, 2).shape == (0, *src.shape)
    buf = np.zeros((3, *src.shape), dtype=src.dtype)
    assert src.read_range(2, 5, out=buf) is buf
    np.testing.assert_array_equal(buf, block[1:4])
    with pytest.raises(InputError):
        src.read_range(0, 2, out=buf)  # wrong length


def test_random_order_matches_sequential(source):
    src, _ = source
    seq = [np.array(src.read(i)) for i in range(len(src))]
    for i in (5, 0, 6, 2, 2, 1):
        np.testing.assert_array_equal(src.read(i), seq[i])
    np.testing.assert_array_equal(src.read(-1), seq[-1])
    for k, f in enumerate(src):
        np.testing.assert_array_equal(f, seq[k])


def test_index_errors(source):
    src, _ = source
    n = len(src)
    with pytest.raises(IndexError):
        src.read(n)
    with pytest.raises(IndexError):
        src.read(-n - 1)
    with pytest.raises(TypeError):
        src.read(1.0)
    with pytest.raises(IndexError):
        src.read_range(0, n + 1)
    with pytest.raises(IndexError):
        src.read_range(3, 2)


def test_times_monotonic_and_consistent_with_fps(source):
    src, _ = source
    t = np.asarray(src.times)
    assert t.shape == (len(src),) and t.dtype == np.float64
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)
    assert src.fps > 0
    np.testing.assert_allclose(np.diff(t), 1.0 / src.fps, rtol=1e-6)


def test_meta_has_the_common_keys(source):
    src, _ = source
    for key in REQUIRED_META:
        assert key in src.meta
    assert isinstance(src.first_image_number, int)


def test_pickles_as_a_small_reopen_recipe(source):
    """Readers travel to worker processes as 'reopen this path', never as pixels or handles."""
    import pickle

    src, _ = source
    blob = pickle.dumps(src)
    assert len(blob) < MAX_PICKLE_BYTES
    twin = pickle.loads(blob)
    assert len(twin) == len(src) and twin.shape == src.shape
    np.testing.assert_array_equal(twin.read(len(src) - 1), src.read(len(src) - 1))
    np.testing.assert_array_equal(twin.times, src.times)
    twin.close()

"""The preparation's blur kernel (granpiv.piv._prep_kernels.gauss7_t) against cv2.GaussianBlur,
and the active-region frames it makes against the cv2 path, bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from granpiv.piv import _prep_kernels
from granpiv.piv.prepare import frame_level, prepare_frame, soft_floor
from granpiv.piv.settings import PIVSettings

#: gauss7_t reproduces OpenCV's AVX2 blur; on a machine where OpenCV blurs with SSE code the
#: video path keeps cv2.GaussianBlur (prepare._opencv_blurs_avx2) and these checks do not apply
needs_avx2 = pytest.mark.skipif(
    "*AVX2" not in cv2.getCPUFeaturesLine().split(),
    reason="OpenCV does not blur with its AVX2 code on this machine",
)


def _image(rng, shape):
    """A soft-like image: values in [0, 1], many exactly 0 or 1."""
    img = rng.random(shape).astype(np.float32)
    img[rng.random(shape) < 0.3] = 0.0
    img[rng.random(shape) < 0.2] = 1.0
    return img


@needs_avx2
@pytest.mark.parametrize("sigma", [1.0, 0.8, 0.7])
def test_gauss7_t_equals_opencv_on_every_region_width(sigma):
    """Every width 1-300 and 1190-1207 (vector part, 4-column block and 1-3 column tails),
    heights 1-30, regions anywhere in a larger image, and parts of a region."""
    rng = np.random.default_rng(int(sigma * 10))
    img = _image(rng, (40, 1300))
    kern = cv2.getGaussianKernel(7, sigma, cv2.CV_32F).ravel()
    for w in list(range(1, 301)) + list(range(1190, 1208)):
        h = int(rng.choice([1, 2, 5, 30]))
        r0, c0 = int(rng.integers(0, 40 - h + 1)), int(rng.integers(0, 1300 - w + 1))
        want = np.zeros_like(img)
        region = (slice(r0, r0 + h), slice(c0, c0 + w))
        cv2.GaussianBlur(img[region], (7, 7), sigma, dst=want[region],
                         borderType=cv2.BORDER_CONSTANT)  # fmt: skip
        got = np.zeros(img.shape[::-1], np.float32)
        _prep_kernels.gauss7_t(img, r0, r0 + h, c0, c0 + w, r0, r0 + h, c0, c0 + w, kern, got)
        np.testing.assert_array_equal(got.T, want, err_msg=f"width {w}, height {h}")
        part = np.zeros(img.shape[::-1], np.float32)  # an inner part: the same pixels
        pr0, pc0 = r0 + h // 3, c0 + w // 3
        pr1, pc1 = max(pr0 + 1, r0 + h - h // 4), max(pc0 + 1, c0 + w - w // 4)
        _prep_kernels.gauss7_t(img, r0, r0 + h, c0, c0 + w, pr0, pr1, pc0, pc1, kern, part)
        np.testing.assert_array_equal(part.T[pr0:pr1, pc0:pc1], want[pr0:pr1, pc0:pc1])
        assert not part.T[:pr0].any() and not part.T[pr1:].any()


def _video(n=8, shape=(300, 420)):
    """Disks in two, then three groups (one rectangle, then several), drifting."""
    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    centres = [(60.0, 60.0), (70.0, 95.0), (200.0, 330.0), (230.0, 300.0)]
    frames = []
    for k in range(n):
        img = np.full(shape, 20.0)
        for i, (r, c) in enumerate(centres):
            if i >= 2 and k < 3:
                continue
            d2 = (yy - r - 1.3 * k) ** 2 + (xx - c + 0.7 * k) ** 2
            img += 200.0 * np.clip(10.5 - np.sqrt(d2), 0.0, 1.0)
        frames.append(np.clip(img + rng.normal(0, 2, shape), 0, 255).astype(np.uint8))
    return frames


@needs_avx2
@pytest.mark.parametrize(
    ("dtype", "roi"), [(np.uint8, False), (np.uint16, False), (np.uint8, True)]
)
def test_active_frames_blurred_transposed_equal_the_opencv_path(monkeypatch, dtype, roi):
    """prepare_frame's active path with the kernel (8/16-bit frames read as their soft image;
    with a region of interest, through the soft image) gives the images of the
    cv2.GaussianBlur + transpose path, frame after frame with recycled buffers, one or several
    rectangles; the soft image made on first use is the one the other paths make."""
    from granpiv.piv import prepare

    frames = [f.astype(dtype) * (16 if dtype == np.uint16 else 1) for f in _video()]
    st = PIVSettings(window=16, step=8)
    level, floor = frame_level(frames[0]), soft_floor(frames[0])
    opts = None
    if roi:
        mask = np.zeros(frames[0].shape, bool)
        mask[20:280, 30:400] = True
        opts = {"roi": mask}

    def run():
        prev, spare, out = None, None, []
        for f in frames:
            cur = prepare_frame(f, st, opts, level, True, spare, floor, near=prev)
            out.append((cur.smooth_t.copy(), cur.smooth.copy(), cur.soft.copy(), len(cur.spans)))
            spare, prev = prev, cur
        return out

    fused = run()
    monkeypatch.setattr(prepare, "_opencv_blurs_avx2", lambda: False)  # a machine without AVX2
    no_avx2 = run()
    monkeypatch.setattr(prepare, "_fit_reads_transposed", lambda st: False)
    plain = run()
    counts = {n for *_, n in fused}
    assert min(counts) == 1 and max(counts) > 1  # one rectangle, and several
    for a, b, c in zip(fused, no_avx2, plain, strict=True):
        for x, y, z in zip(a[:3], b[:3], c[:3], strict=True):
            np.testing.assert_array_equal(x, y)
            np.testing.assert_array_equal(x, z)


@pytest.mark.parametrize("seed", range(8))
def test_active_regions_equal_the_numpy_reference(seed):
    """tiles_of and active_regions against _white_tiles, _active_spans and _rectangles."""
    from granpiv.piv.prepare import ACTIVE_TILE, _active_spans, _rectangles, _white_tiles

    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(40, 700)), int(rng.integers(40, 700))
    white = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(0, 6))):  # a few blobs, or none
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        white[r : r + int(rng.integers(1, 90)), c : c + int(rng.integers(1, 90))] = 1
    integ = cv2.integral(white, sdepth=cv2.CV_32S)
    tiles = _prep_kernels.tiles_of(white.view(bool), ACTIVE_TILE)
    np.testing.assert_array_equal(tiles, _white_tiles(integ))
    radius, kr = int(rng.integers(0, 80)), 3
    want = np.array(_rectangles(_active_spans(tiles, (h, w), radius), h), np.int64).reshape(-1, 4)
    k = -(-radius // ACTIVE_TILE)
    rects, halo = _prep_kernels.active_regions(tiles, h, w, ACTIVE_TILE, k, kr, 1.3)
    np.testing.assert_array_equal(rects, want)
    grown = want + np.array([-kr, kr, -kr, kr])
    np.testing.assert_array_equal(halo, np.clip(grown, 0, [h, h, w, w]))


@needs_avx2
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_gauss7_t_of_grey_values_equals_the_blur_of_their_soft_image(dtype):
    """gauss7_t reading an 8/16-bit frame through the soft map gives, bit for bit, OpenCV's
    blur of the soft image the lookup table makes, on every region width 1-300 and 1190-1207
    (a stale or wrong map, or a load that skips or shifts a column, fails)."""
    from granpiv.piv.prepare import _soft_lut, _soft_map

    rng = np.random.default_rng(3 if dtype == np.uint8 else 4)
    top = 255 if dtype == np.uint8 else 4095
    grey = rng.integers(0, top + 1, (40, 1300)).astype(dtype)
    level, floor = 0.43 * top + 0.37, 0.05 * top
    lut = _soft_lut(np.dtype(dtype), level, floor)
    soft = lut[grey]
    f, inv = _soft_map(np.dtype(dtype), level, floor)
    kern = cv2.getGaussianKernel(7, 1.0, cv2.CV_32F).ravel()
    for w in list(range(1, 301)) + list(range(1190, 1208)):
        h = int(rng.choice([1, 2, 5, 30]))
        r0, c0 = int(rng.integers(0, 40 - h + 1)), int(rng.integers(0, 1300 - w + 1))
        region = (slice(r0, r0 + h), slice(c0, c0 + w))
        want = np.zeros_like(soft)
        cv2.GaussianBlur(soft[region], (7, 7), 1.0, dst=want[region],
                         borderType=cv2.BORDER_CONSTANT)  # fmt: skip
        got = np.zeros(soft.shape[::-1], np.float32)
        args = (r0, r0 + h, c0, c0 + w)
        _prep_kernels.gauss7_t(grey, *args, *args, kern, got, f, inv)
        np.testing.assert_array_equal(got.T, want, err_msg=f"width {w}, height {h}")
        flipped = grey[::-1][::-1]  # a view with negative strides reads the same
        back = np.zeros_like(got)
        _prep_kernels.gauss7_t(flipped, *args, *args, kern, back, f, inv)
        np.testing.assert_array_equal(back, got)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize(("level", "floor"), [(124.48, 0.0), (60.5, 17.0), (31.0, 30.0)])
def test_the_kernels_soft_map_is_the_lookup_table(dtype, level, floor):
    """soft_values (the blur kernel's map of grey values) equals _soft_lut on every grey level;
    a step (level at the floor) has no map and keeps the table."""
    from granpiv.piv.prepare import _soft_lut, _soft_map

    d = np.dtype(dtype)
    levels = np.arange(256 if dtype == np.uint8 else 65536).astype(dtype)
    f, inv = _soft_map(d, level, floor)
    got = _prep_kernels.soft_values(levels, f, inv)
    np.testing.assert_array_equal(got.view(np.uint32), _soft_lut(d, level, floor).view(np.uint32))
    assert _soft_map(d, 20.0, 20.0) is None and _soft_map(d, 19.0, 20.0) is None


@pytest.mark.parametrize(
    ("window", "step", "roi"), [(16, 8, False), (24, 16, False), (20, 12, True), (16, 6, False)]
)
def test_active_frames_with_specks_drop_them_in_place_as_the_clean_up_does(window, step, roi):
    """The minimum area applied in the frame's own binary buffer (recycled frame after frame)
    gives _clean's pixels, and the frame's integral image is that of the cleaned binary: at
    the PIV grid's block lattice (grid margins not 0, pitch 8 or 4; with a region of
    interest), whole when the window and step share no divisor >= 4 (16/6)."""
    from granpiv.piv.energy import block_lattice, mass_and_weights
    from granpiv.piv.grid import make_grid
    from granpiv.piv.prepare import _clean

    rng = np.random.default_rng(11)
    frames = []
    for f in _video():
        f = f.copy()
        r, c = rng.integers(0, f.shape[0] - 3, 12), rng.integers(0, f.shape[1] - 3, 12)
        for i in range(12):  # specks of 1-9 px, some beside a disk
            f[r[i] : r[i] + 1 + i % 3, c[i] : c[i] + 1 + i // 4] = 250
        frames.append(f)
    st = PIVSettings(window=window, step=step)
    grid = make_grid(frames[0].shape, window, step)
    level, floor = frame_level(frames[0]), soft_floor(frames[0])
    opts = {"min_area": 20}
    mask = np.ones(frames[0].shape, bool)
    if roi:
        mask[:, 250:] = False  # a region of interest cutting a cluster
        opts["roi"] = mask
    prev = spare = None
    dropped = 0
    for f in frames:
        cur = prepare_frame(f, st, opts, level, True, spare, floor, near=prev)
        want = _clean((f > level) & mask, {"min_area": 20})
        dropped += int(((f > level) & mask).sum() - want.sum())
        np.testing.assert_array_equal(cur.binary, want)
        integ = cv2.integral(want.view(np.uint8), sdepth=cv2.CV_32S)
        lattice = block_lattice(grid)
        if lattice is None:
            np.testing.assert_array_equal(cur.integral, integ)
        else:
            r0, c0, g, m, n = lattice
            lat = cur.integral
            assert (lat.r0, lat.c0, lat.pitch) == (r0, c0, g) and (r0, c0) != (0, 0)
            np.testing.assert_array_equal(cur.integral.values, integ[r0::g, c0::g][:m, :n])
        for a, b in zip(mass_and_weights(want, grid, cur.integral), mass_and_weights(want, grid),
                        strict=True):  # fmt: skip
            np.testing.assert_array_equal(a, b)
        spare, prev = prev, cur
    assert dropped > 0

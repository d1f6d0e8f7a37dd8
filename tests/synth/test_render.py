"""Disk rendering: exact coverage, centroids, the y-up convention, seeds, input checks."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import ConfigError, InputError
from granpiv.synth import Realism, Renderer, render_disks
from granpiv.synth import _kernels as K

COVERAGE_REL_TOL = 0.005  # issue 4: summed coverage = N pi r^2 within 0.5 %
CENTROID_TOL_PX = 0.05  # issue 4: intensity centroid within 0.05 px of the true centre
SUPERSAMPLE = 32  # reference: 32 x 32 point samples per pixel
SUPERSAMPLE_PIXEL_TOL = 3.0 / SUPERSAMPLE  # a boundary crossing a pixel miscounts < 2 rows


def naive_coverage(centers, r, shape, n=SUPERSAMPLE):
    """Slow obvious reference: point-sample every pixel n x n times (y up, DESIGN §2)."""
    h, w = shape
    off = (np.arange(n) + 0.5) / n
    img = np.zeros(shape)
    for cx, cy in centers:
        for row in range(h):
            ys = (h - row - 1) + off
            for col in range(w):
                xs = col + off
                inside = (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2 < r * r
                img[row, col] += inside.mean()
    return np.minimum(img, 1.0)


def separated_centers(rng, n, r, shape, gap=3.0):
    """n disks on a jittered grid, none overlapping and all inside the frame."""
    h, w = shape
    pitch = 2 * r + gap
    nx, ny = int((w - 2) // pitch), int((h - 2) // pitch)
    assert nx * ny >= n
    cells = rng.choice(nx * ny, n, replace=False)
    jit = rng.uniform(-gap / 4, gap / 4, (n, 2))  # neighbours stay >= 2r + gap/2 apart
    x = 1 + pitch * (cells % nx + 0.5) + jit[:, 0]
    y = 1 + pitch * (cells // nx + 0.5) + jit[:, 1]
    return np.column_stack([x, y])


def pixel_centres(shape):
    h, w = shape
    rows, cols = np.mgrid[:h, :w]
    return cols + 0.5, h - rows - 0.5


@pytest.mark.parametrize("r", [2.3, 10.0, 10.71])
def test_exact_coverage_matches_supersampled_reference(rng, r):
    shape = (30, 34)
    centers = rng.uniform([r - 3, r - 3], [34 - r + 3, 30 - r + 3], (2, 2))  # may poke out
    img = render_disks(centers, r, shape)
    ref = naive_coverage(centers, r, shape)
    assert img.dtype == np.float32
    assert np.max(np.abs(img - ref)) < SUPERSAMPLE_PIXEL_TOL


def test_circle_rect_area_matches_monte_carlo_and_full_disk(rng):
    r = 7.3
    assert K.circle_rect_area(-8.0, 8.0, -8.0, 8.0, r) == pytest.approx(np.pi * r * r, rel=1e-12)
    pts = rng.uniform(-r, r, (400_000, 2))
    for _ in range(5):
        x0, y0 = rng.uniform(-r - 1, r, 2)
        x1, y1 = x0 + rng.uniform(0.2, 4), y0 + rng.uniform(0.2, 4)
        box = (pts[:, 0] >= x0) & (pts[:, 0] < x1) & (pts[:, 1] >= y0) & (pts[:, 1] < y1)
        mc = np.mean(box & (np.hypot(pts[:, 0], pts[:, 1]) < r)) * (2 * r) ** 2
        exact = K.circle_rect_area(x0, x1, y0, y1, r)
        # Monte-Carlo standard error of a fraction p of the square is sqrt(p (1 - p) / n)
        se = (2 * r) ** 2 * np.sqrt(max(mc / (2 * r) ** 2, 1e-6) / pts.shape[0])
        assert abs(exact - mc) < 5 * se + 1e-9


@pytest.mark.parametrize("r", [4.0, 10.0, 12.5])
def test_summed_coverage_equals_n_pi_r2(rng, r):
    shape = (300, 320)
    centers = separated_centers(rng, 60, r, shape)
    img = render_disks(centers, r, shape)
    n_pi_r2 = centers.shape[0] * np.pi * r * r
    assert abs(img.sum(dtype=np.float64) / n_pi_r2 - 1) < COVERAGE_REL_TOL
    assert img.min() >= 0 and img.max() <= 1


def test_each_disk_centroid_is_its_true_centre(rng):
    r = 10.0
    shape = (240, 260)
    centers = separated_centers(rng, 40, r, shape, gap=4.0)
    img = render_disks(centers, r, shape).astype(np.float64)
    xc, yc = pixel_centres(shape)
    for cx, cy in centers:
        near = (xc - cx) ** 2 + (yc - cy) ** 2 < (r + 1) ** 2
        m = img[near].sum()
        gx, gy = (img[near] * xc[near]).sum() / m, (img[near] * yc[near]).sum() / m
        assert abs(gx - cx) < CENTROID_TOL_PX and abs(gy - cy) < CENTROID_TOL_PX


def test_y_is_up_from_the_bottom_edge():
    h, w = 50, 40
    img = render_disks([[10.5, 5.5]], 0.4, (h, w))
    # pixel (row, col) covers y in [h-row-1, h-row): the centre y = 5.5 is row h - 6
    assert set(zip(*np.nonzero(img), strict=True)) == {(h - 6, 10)}
    assert img[h - 6, 10] == pytest.approx(np.pi * 0.4**2)
    img = render_disks([[10.5, 5.5]], 3.0, (h, w))
    assert img[:20].sum() == 0  # nothing in the top rows


def test_overlapping_disks_are_clipped_at_one():
    img = render_disks([[20.0, 20.0], [21.0, 20.0]], 6.0, (40, 40))
    assert img.max() == pytest.approx(1.0)


def test_same_seed_gives_identical_frames_with_realism(rng):
    centers = separated_centers(rng, 30, 10.0, (200, 200))
    a = render_disks(centers, 10.0, (200, 200), realism="paper", seed=7)
    b = render_disks(centers, 10.0, (200, 200), realism="paper", seed=7)
    c = render_disks(centers, 10.0, (200, 200), realism="paper", seed=8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == np.float32 and a.min() >= 0 and a.max() <= 1


def test_renderer_keeps_particles_static_and_redraws_noise_per_frame(rng):
    centers = separated_centers(rng, 20, 8.0, (120, 120))
    noiseless = Renderer((120, 120), 8.0, 20, realism=Realism(brightness_spread=0.2), seed=3)
    assert np.array_equal(
        noiseless.render(centers, frame_index=0), noiseless.render(centers, frame_index=5)
    )
    noisy = Renderer((120, 120), 8.0, 20, realism="paper", seed=3)
    f0, f1 = noisy.render(centers, frame_index=0), noisy.render(centers, frame_index=1)
    assert not np.array_equal(f0, f1)
    # the frames differ only by noise: their difference has the sensor noise's size
    assert np.std(f0 - f1) < 4 * np.hypot(noisy.realism.noise, noisy.realism.shot_noise)


def test_disks_outside_the_frame_are_ignored():
    img = render_disks([[-50.0, 10.0], [10.0, 1e9]], 5.0, (30, 30))
    assert img.sum() == 0


@pytest.mark.parametrize(
    "args",
    [
        ([[1.0, np.nan]], 5.0, (10, 10)),
        ([[1.0, 2.0, 3.0]], 5.0, (10, 10)),
        ([[1.0, 2.0]], -1.0, (10, 10)),
        ([[1.0, 2.0]], 5.0, (0, 10)),
        ([[1.0, 2.0]], 5.0, (10**6, 10**6)),
    ],
)
def test_bad_input_raises_input_error(args):
    with pytest.raises(InputError):
        render_disks(*args)


def test_unknown_realism_knob_names_the_closest():
    with pytest.raises(ConfigError, match="blur"):
        Realism().replace(blurr=1.0)
    with pytest.raises(ConfigError):
        render_disks([[1.0, 2.0]], 5.0, (10, 10), realism="fancy")

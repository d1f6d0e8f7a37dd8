"""Realism knobs: each does what it says (measured), and binarization still finds the mass."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import ConfigError
from granpiv.image import binarize, white_mass
from granpiv.synth import Camera, Realism, Renderer, render_disks
from granpiv.synth.realism import PAPER, get_realism

MASS_REL_TOL = 0.03  # issue 4: a standard binarization recovers the true white mass within 3 %
SHAPE = (400, 400)
R = 10.0


def hex_cluster(cx, cy, n, r):
    """n touching disks, hexagonally close-packed around (cx, cy) (the paper's clusters)."""
    j, i = np.mgrid[-9:10, -9:10]
    x = cx + 2 * r * (i + 0.5 * (j % 2))
    y = cy + np.sqrt(3) * r * j
    pts = np.column_stack([x.ravel(), y.ravel()])
    return pts[np.argsort(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy), kind="stable")[:n]]


def grid(n_side, pitch, offset):
    g = np.arange(n_side) * pitch + offset
    x, y = np.meshgrid(g, g)
    return np.column_stack([x.ravel(), y.ravel()])


def empty_plate(realism, seed, frame_index=10_000):
    """A frame of the plate without particles (what one films before an experiment)."""
    return Renderer(SHAPE, R, 0, realism, seed=seed).render(
        np.zeros((0, 2)), frame_index=frame_index
    )


@pytest.mark.parametrize("scene", ["clusters", "gas"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_binarization_recovers_the_white_mass_with_paper_realism(scene, seed):
    rng = np.random.default_rng(seed)
    if scene == "clusters":  # two close-packed clusters of 55, as in sample_frames
        c = np.vstack([hex_cluster(120, 200, 55, R), hex_cluster(280, 200, 55, R)])
    else:  # a sparse gas of separated disks
        c = grid(5, 70.0, 60.0) + rng.uniform(-12, 12, (25, 2))
    cam = Camera(width=SHAPE[1], height=SHAPE[0])
    ren = Renderer(SHAPE, R, len(c), "paper", seed=seed)
    frame = cam.to_counts(ren.render(c, angles=rng.uniform(0, 2 * np.pi, len(c)), frame_index=1))
    plate = cam.to_counts(empty_plate("paper", seed))
    true_mass = render_disks(c, R, SHAPE).sum(dtype=np.float64)  # exact union area, px
    # background subtraction + Otsu.  fill_holes=False: the dark interstices between touching
    # close-packed disks are enclosed by white and are not particle (filling them adds ~8 %).
    mask = binarize(frame, "otsu", background=plate, fill_holes=False)
    assert abs(white_mass(mask) / true_mass - 1) < MASS_REL_TOL


def test_sensor_noise_has_the_set_standard_deviation():
    rz = Realism(background=0.3, noise=0.02, shot_noise=0.05)
    img = empty_plate(rz, seed=1).astype(np.float64)
    expected = np.sqrt(0.02**2 + 0.05**2 * 0.3)
    assert np.std(img) == pytest.approx(expected, rel=0.03)
    assert np.mean(img) == pytest.approx(0.3, abs=0.002)


def test_brightness_spread_and_transparency_are_per_particle():
    c = grid(12, 32.0, 24.0)  # 144 separated disks
    rz = Realism(brightness=0.6, brightness_spread=0.1, background=0.2,
                 transparent_fraction=0.4, opacity_min=0.5, opacity_max=0.5)  # fmt: skip
    ren = Renderer(SHAPE, R, len(c), rz, seed=5)
    img = ren.render(c)
    h = SHAPE[0]
    centre = img[(h - 1 - np.floor(c[:, 1])).astype(int), np.floor(c[:, 0]).astype(int)]
    # a particle of brightness b and opacity a shows a b + (1 - a) background at its centre
    model = ren.opacity * ren.brightness + (1 - ren.opacity) * 0.2
    np.testing.assert_allclose(centre, model, atol=1e-5)
    opaque = ren.opacity == 1
    assert 0.25 < 1 - opaque.mean() < 0.55  # binomial(144, 0.4): 5 σ band
    assert np.std(ren.brightness / 0.6) == pytest.approx(0.1, rel=0.2)


def test_texture_and_outline_turn_with_the_particle():
    rz = Realism(texture=0.2, outline=0.05, limb=0.1)
    c = np.array([[200.0, 200.0]])  # on a pixel corner: a quarter turn maps the grid onto itself
    a = render_disks(c, 30.0, SHAPE, realism=rz, seed=3, angles=[0.0])
    b = render_disks(c, 30.0, SHAPE, realism=rz, seed=3, angles=[np.pi / 2])
    assert np.std(a[a > 0.5]) > 0.03  # the texture is visible
    # in y-up coordinates a counter-clockwise quarter turn is np.rot90 of the row-0-top array
    np.testing.assert_allclose(b, np.rot90(a), atol=2e-3)


def test_outline_changes_the_edge_but_keeps_the_area():
    c = grid(8, 48.0, 32.0)
    ideal = render_disks(c, R, SHAPE)
    bumpy = render_disks(c, R, SHAPE, realism=Realism(outline=0.04), seed=2)
    assert np.max(np.abs(bumpy - ideal)) > 0.2  # edges moved by a good part of a pixel
    # area π r² (1 + ½ Σ a_m²): 0.08 % for an rms departure of 4 %
    assert bumpy.sum() / ideal.sum() == pytest.approx(1.0, abs=0.004)


def test_blur_keeps_the_light_and_softens_the_edges():
    c = grid(8, 48.0, 32.0)
    sharp = render_disks(c, R, SHAPE)
    soft = render_disks(c, R, SHAPE, realism=Realism(blur=1.0))
    assert soft.sum() == pytest.approx(sharp.sum(), rel=1e-4)
    assert np.abs(np.diff(soft, axis=1)).max() < 0.6 * np.abs(np.diff(sharp, axis=1)).max()


def test_background_variation_and_static_specks():
    rz = Realism(background=0.1, background_variation=0.3, specks_per_mpx=100.0,
                 speck_brightness=0.6, speck_radius=1.0)  # fmt: skip
    plain = empty_plate(Realism(background=0.1, background_variation=0.3), seed=4)
    assert np.max(np.abs(plain / 0.1 - 1)) == pytest.approx(0.3, rel=1e-3)
    f0, f1 = empty_plate(rz, seed=4, frame_index=0), empty_plate(rz, seed=4, frame_index=1)
    assert np.array_equal(f0, f1)  # no noise: the plate and its specks are static
    specks = (f0 - plain) > 0.15
    from scipy import ndimage

    n_blobs = ndimage.label(specks)[1]
    assert 8 <= n_blobs <= 16  # 100 per megapixel on 0.16 Mpx = 16, some dim or merged
    # a particle hides the plate: specks under it vanish
    ren = Renderer(SHAPE, R, 1, rz, seed=4)
    ys, xs = np.nonzero(specks)
    x, y = xs[0] + 0.5, SHAPE[0] - ys[0] - 0.5
    covered = ren.render([[x, y]])
    assert covered[ys[0], xs[0]] == pytest.approx(rz.brightness, abs=1e-5)


def test_presets_and_overrides():
    assert get_realism(None).is_ideal and get_realism("ideal").is_ideal
    assert get_realism("paper") == PAPER
    r = get_realism({"preset": "paper", "blur": 0.0})
    assert r.blur == 0.0 and r.noise == PAPER.noise
    with pytest.raises(ConfigError, match="transparent_fraction"):
        get_realism("paper", transparent_fractio=0.2)
    with pytest.raises(ConfigError):
        Realism(opacity_min=0.9, opacity_max=0.5)
    with pytest.raises(ConfigError):
        Realism(noise=-1.0)


def naive_particle(cx, cy, r, theta, out_amp, out_phase, tex_amp, tex_phase, limb, shape, n=32):
    """Slow obvious reference of one textured, non-circular disk (brightness 1, opaque).

    Point-samples the true outline R(phi) n x n times per pixel; the texture is evaluated at the
    pixel centre, as the kernel does.
    """
    h, w = shape
    off = (np.arange(n) + 0.5) / n
    img = np.zeros(shape)
    for row in range(h):
        for col in range(w):
            xs = col + off[None, :] - cx
            ys = (h - row - 1) + off[:, None] - cy
            phi = np.arctan2(ys, xs) - theta
            rr = r * (1 + sum(a * np.cos((m + 2) * phi + p) for m, (a, p) in enumerate(
                zip(out_amp, out_phase, strict=True))))  # fmt: skip
            cover = np.mean(xs**2 + ys**2 < rr**2)
            if cover == 0:
                continue
            px, py = col + 0.5 - cx, h - row - 0.5 - cy
            pc = np.arctan2(py, px) - theta
            rc = r * (1 + sum(a * np.cos((m + 2) * pc + p) for m, (a, p) in enumerate(
                zip(out_amp, out_phase, strict=True))))  # fmt: skip
            q = min(np.hypot(px, py) / rc, 1.0)
            t = (
                1
                - limb * q * q
                + sum(
                    a * q ** (m + 1) * np.cos((m + 1) * pc + p)
                    for m, (a, p) in enumerate(zip(tex_amp, tex_phase, strict=True))
                )
            )
            img[row, col] = cover * max(t, 0.0)
    return img


def test_textured_outlined_disk_kernel_matches_the_naive_reference():
    from granpiv.synth import _kernels as K

    shape = (36, 40)
    args = dict(cx=19.3, cy=17.8, r=12.0, theta=0.7, out_amp=[0.05, -0.03, 0.02],
                out_phase=[0.3, 2.0, 4.1], tex_amp=[0.2, -0.1, 0.05], tex_phase=[1.0, 0.2, 3.0],
                limb=0.1)  # fmt: skip
    ref = naive_particle(**args, shape=shape)
    layer = np.zeros(shape, np.float32)
    alpha = np.zeros(shape, np.float32)
    K.particles_add(
        layer, alpha, np.array([args["cx"]]), np.array([args["cy"]]), args["r"],
        np.array([args["theta"]]), np.ones(1), np.ones(1), np.array([args["out_amp"]]),
        np.array([args["out_phase"]]), np.array([args["tex_amp"]]),
        np.array([args["tex_phase"]]), args["limb"],
    )  # fmt: skip
    # boundary pixels: point sampling miscounts < 3/32; the local-circle coverage of the
    # kernel differs from the true outline at second order in the amplitudes (~0.02)
    assert np.max(np.abs(layer - ref)) < 3 / 32 + 0.03
    assert layer.sum() == pytest.approx(ref.sum(), rel=0.005)
    rows, cols = np.mgrid[: shape[0], : shape[1]]
    rho = np.hypot(cols + 0.5 - args["cx"], shape[0] - rows - 0.5 - args["cy"])
    inside = rho < args["r"] * (1 - 0.1) - 1  # whole pixels inside the outline: texture only
    np.testing.assert_allclose(layer[inside], ref[inside], atol=1e-5)


def test_sensor_noise_is_independent_between_pixels_and_frames():
    rz = Realism(background=0.5, noise=0.05)
    a = empty_plate(rz, seed=2, frame_index=0).astype(np.float64) - 0.5
    b = empty_plate(rz, seed=2, frame_index=1).astype(np.float64) - 0.5
    n = a.size
    corr_tol = 5 / np.sqrt(n)  # 5 standard errors of a correlation of independent samples
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < corr_tol
    assert abs(np.corrcoef(a[:, 1:].ravel(), a[:, :-1].ravel())[0, 1]) < corr_tol
    assert abs(np.corrcoef(a[1:].ravel(), a[:-1].ravel())[0, 1]) < corr_tol
    assert abs(a.mean()) < 5 * 0.05 / np.sqrt(n)

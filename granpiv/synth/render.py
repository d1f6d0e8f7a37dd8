"""Render disks into frames: exact anti-aliased coverage, optionally with realism.

Coordinates follow DESIGN section 2: centres are in pixels with x to the right and y **up** from
the bottom edge; the pixel at (row r, column c) of an H-row image covers x in [c, c+1),
y in [H-r-1, H-r).  A disk centred at (x, y) = (c + 0.5, H - r - 0.5) is centred on that pixel.
"""

from __future__ import annotations

import math

import numpy as np

from granpiv.errors import InputError
from granpiv.synth.realism import Realism, get_realism

#: Largest frame side and pixel count accepted (a guard against huge accidental allocations).
MAX_SIDE = 16384
MAX_PIXELS = 2**27
_STATIC_STREAM = 1
_NOISE_STREAM = 2
_BACKGROUND_STREAM = 3
_N_OUTLINE_MODES = 3  # modes 2, 3, 4
_N_TEXTURE_MODES = 3  # modes 1, 2, 3


def _check_shape(shape) -> tuple[int, int]:
    try:
        h, w = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise InputError(f"shape must be (height, width), got {shape!r}") from None
    if (h, w) != tuple(shape) or h < 1 or w < 1:
        raise InputError(f"shape must be two positive whole numbers, got {shape!r}")
    if h > MAX_SIDE or w > MAX_SIDE or h * w > MAX_PIXELS:
        raise InputError(f"frame of {w} x {h} px is larger than granpiv renders")
    return h, w


def _check_radius(radius_px) -> float:
    try:
        r = float(radius_px)
    except (TypeError, ValueError):
        raise InputError(f"radius_px must be a number, got {radius_px!r}") from None
    if not math.isfinite(r) or r <= 0 or r > 1000:
        raise InputError(f"radius_px must be in (0, 1000] px, got {radius_px!r}")
    return r


def _check_centers(centers_px) -> np.ndarray:
    c = np.asarray(centers_px, dtype=np.float64)
    if c.ndim == 1 and c.size == 0:
        c = c.reshape(0, 2)
    if c.ndim != 2 or c.shape[1] != 2:
        raise InputError(f"centers_px must have shape (N, 2), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise InputError("centers_px contains NaN or infinite values")
    return c


def _seed_entropy(seed) -> int:
    if seed is None:
        return int(np.random.SeedSequence().entropy)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be a non-negative integer or None, got {seed!r}")
    return int(seed)


class Renderer:
    """Renders frames of one video: static properties drawn once, noise drawn per frame.

    Per-particle properties (brightness, opacity, outline, texture) belong to the particle index,
    and the background and specks are static, so a video rendered with one ``Renderer`` shows
    the same particles on the same plate in every frame; sensor noise is drawn afresh for each
    ``frame_index`` (reproducibly: same seed and index give the same frame).

    Parameters
    ----------
    shape : (int, int)
        Frame (height, width) in pixels.
    radius_px : float
        Disk radius in pixels.
    n_particles : int
        Number of particles (the length of every ``centers_px`` passed to :meth:`render`).
    realism : Realism, str or None
        Realism knobs or a preset name (``"ideal"``, ``"paper"``); None is ideal.
    seed : int or None
        Seed of every random choice; None draws a fresh one (kept in :attr:`seed`).
    """

    def __init__(self, shape, radius_px, n_particles, realism=None, seed=None):
        self.shape = _check_shape(shape)
        self.radius_px = _check_radius(radius_px)
        if isinstance(n_particles, bool) or not isinstance(n_particles, int | np.integer):
            raise InputError(f"n_particles must be a whole number, got {n_particles!r}")
        if n_particles < 0:
            raise InputError(f"n_particles must be >= 0, got {n_particles}")
        self.n_particles = int(n_particles)
        self.realism: Realism = get_realism(realism)
        self.seed = _seed_entropy(seed)
        self._static()

    # -- static properties -------------------------------------------------------------------
    def _static(self) -> None:
        rz = self.realism
        n = self.n_particles
        rng = np.random.default_rng([self.seed, _STATIC_STREAM])
        b = rz.brightness * (1.0 + rz.brightness_spread * rng.standard_normal(n))
        self.brightness = np.clip(b, 0.05 * rz.brightness, 1.0)
        transparent = rng.random(n) < rz.transparent_fraction
        op = rng.uniform(rz.opacity_min, rz.opacity_max, n)
        self.opacity = np.where(transparent, op, 1.0)
        # rms departure of the outline over angle equals rz.outline (cos has rms 1/sqrt 2)
        amp = math.sqrt(2.0 / _N_OUTLINE_MODES)
        self.outline_amp = rz.outline * amp * rng.standard_normal((n, _N_OUTLINE_MODES))
        self.outline_phase = rng.uniform(0, 2 * np.pi, (n, _N_OUTLINE_MODES))
        self._max_outline = float(np.abs(self.outline_amp).sum(axis=1).max(initial=0.0))
        amp = math.sqrt(2.0 / _N_TEXTURE_MODES)
        self.texture_amp = rz.texture * amp * rng.standard_normal((n, _N_TEXTURE_MODES))
        self.texture_phase = rng.uniform(0, 2 * np.pi, (n, _N_TEXTURE_MODES))
        # the plate does not depend on the particles: its own stream, so an empty-plate frame
        # rendered with the same seed shows the same background and specks
        self.background = self._background(np.random.default_rng([self.seed, _BACKGROUND_STREAM]))

    def _background(self, rng) -> np.ndarray | None:
        rz = self.realism
        h, w = self.shape
        if rz.background == 0 and rz.specks_per_mpx == 0:
            return None
        y = (np.arange(h, dtype=np.float64)[:, None] + 0.5) / max(h, w)
        x = (np.arange(w, dtype=np.float64)[None, :] + 0.5) / max(h, w)
        field = np.zeros((h, w))
        for _ in range(4):  # smooth illumination: a few waves of wavelength ~ image size
            kx, ky = rng.uniform(-1.5, 1.5, 2) * 2 * np.pi
            field += np.cos(kx * x + ky * y + rng.uniform(0, 2 * np.pi))
        peak = np.abs(field).max()
        if peak > 0:
            field /= peak
        bg = rz.background * (1.0 + rz.background_variation * field)
        n_specks = int(round(rz.specks_per_mpx * h * w / 1e6))
        if n_specks and rz.speck_brightness > 0:
            sr = max(rz.speck_radius, 0.3)
            half = int(math.ceil(3 * sr))
            sx = rng.uniform(0, w, n_specks)
            sy = rng.uniform(0, h, n_specks)
            amp = rz.speck_brightness * rng.uniform(0.5, 1.0, n_specks)
            for xs, ys, a in zip(sx, sy, amp, strict=True):
                c0, c1 = max(int(xs) - half, 0), min(int(xs) + half + 1, w)
                r0, r1 = max(int(ys) - half, 0), min(int(ys) + half + 1, h)
                yy = np.arange(r0, r1)[:, None] + 0.5
                xx = np.arange(c0, c1)[None, :] + 0.5
                bg[r0:r1, c0:c1] += a * np.exp(-((xx - xs) ** 2 + (yy - ys) ** 2) / (2 * sr * sr))
        return np.clip(bg, 0.0, 1.0).astype(np.float32)

    # -- one frame ---------------------------------------------------------------------------
    def render(self, centers_px, angles=None, frame_index: int = 0) -> np.ndarray:
        """Render one frame.

        Parameters
        ----------
        centers_px : array_like of shape (N, 2), px
            Disk centres (x right, y up from the bottom edge), N = ``n_particles``.
        angles : array_like of shape (N,), rad, optional
            Orientation of each particle (turns its texture and outline); default 0.
        frame_index : int
            Index of the frame, which selects its sensor noise.

        Returns
        -------
        ndarray of shape (H, W), float32
            Intensity in [0, 1]; with the ideal realism, the disks' exact area coverage of each
            pixel (overlaps clipped at 1).
        """
        from granpiv.synth import _kernels as K

        c = _check_centers(centers_px)
        if c.shape[0] != self.n_particles:
            raise InputError(
                f"centers_px has {c.shape[0]} disks but the renderer was made for "
                f"{self.n_particles}"
            )
        h, w = self.shape
        r = self.radius_px
        rz = self.realism
        reach = r * (1.0 + self._max_outline) + 2.0
        near = (
            (c[:, 0] > -reach) & (c[:, 0] < w + reach) & (c[:, 1] > -reach) & (c[:, 1] < h + reach)
        )
        idx = np.flatnonzero(near)
        cx = np.ascontiguousarray(c[idx, 0])
        cy = np.ascontiguousarray(c[idx, 1])
        if rz.is_ideal:
            img = np.zeros((h, w), np.float32)
            K.coverage_add(img, cx, cy, r)
            K.clip_unit(img)
            return img

        if angles is None:
            theta = np.zeros(idx.size)
        else:
            theta = np.asarray(angles, dtype=np.float64)
            if theta.shape != (self.n_particles,) or not np.all(np.isfinite(theta)):
                raise InputError(f"angles must be finite with shape ({self.n_particles},)")
            theta = np.ascontiguousarray(theta[idx])
        layer = np.zeros((h, w), np.float32)
        alpha = np.zeros((h, w), np.float32)
        K.particles_add(
            layer,
            alpha,
            cx,
            cy,
            r,
            theta,
            np.ascontiguousarray(self.brightness[idx]),
            np.ascontiguousarray(self.opacity[idx]),
            np.ascontiguousarray(self.outline_amp[idx]),
            np.ascontiguousarray(self.outline_phase[idx]),
            np.ascontiguousarray(self.texture_amp[idx]),
            np.ascontiguousarray(self.texture_phase[idx]),
            float(rz.limb),
        )
        if self.background is not None:
            img = np.empty((h, w), np.float32)
            K.composite(self.background, layer, alpha, img)
        else:
            img = layer
        if rz.blur > 0:
            import cv2

            img = cv2.GaussianBlur(img, (0, 0), sigmaX=rz.blur, borderType=cv2.BORDER_REFLECT)
        if rz.noise > 0 or rz.shot_noise > 0:
            ss = np.random.SeedSequence([self.seed, _NOISE_STREAM, int(frame_index)])
            key = int(ss.generate_state(1, np.uint64)[0])
            img = np.ascontiguousarray(img, dtype=np.float32)
            K.add_noise_clip(img, float(rz.noise), float(rz.shot_noise), np.uint64(key))
            return img
        return np.clip(img, 0.0, 1.0).astype(np.float32, copy=False)


def render_disks(
    centers_px,
    radius_px: float,
    shape: tuple[int, int],
    realism: Realism | str | None = None,
    seed: int | None = None,
    *,
    angles=None,
    frame_index: int = 0,
) -> np.ndarray:
    """Render disks of one radius into a frame.

    Parameters
    ----------
    centers_px : array_like of shape (N, 2), px
        Disk centres, x to the right and y **up** from the bottom edge of the image (DESIGN §2).
    radius_px : float
        Disk radius, px.
    shape : (int, int)
        Frame (height, width), px.
    realism : Realism, str or None
        None or ``"ideal"``: exact anti-aliased area coverage.  ``"paper"`` or a
        :class:`~granpiv.synth.realism.Realism`: brightness spread, transparency, texture,
        non-circular outlines, blur, noise, background and specks.
    seed : int or None
        Seed for every random choice (same seed, same frame).
    angles : array_like of shape (N,), rad, optional
        Particle orientations (turn texture and outline).
    frame_index : int
        Selects the frame's sensor noise.

    Returns
    -------
    ndarray of shape (H, W), float32, in [0, 1]
        In the ideal case, pixel (r, c) holds the exact area of the union-by-sum (clipped at 1)
        of the disks inside that pixel, so a frame of non-overlapping disks inside the image sums
        to N π r².

    For many frames of one video use :class:`Renderer` (static properties drawn once).
    """
    c = _check_centers(centers_px)
    ren = Renderer(shape, radius_px, c.shape[0], realism=realism, seed=seed)
    return ren.render(c, angles=angles, frame_index=frame_index)

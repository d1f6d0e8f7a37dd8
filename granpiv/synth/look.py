"""Measure how a video looks, in the renderer's own terms (``[realism]`` keys).

``granpiv validate`` builds a synthetic twin of a user's video that must *look* like it: the same
disk radius, particle brightness and its spread, background level and unevenness, sensor noise,
blur and specks.  :func:`measure_look` measures those on one frame whose disk centres are known
(from :func:`granpiv.image.detect_disks`, or the truth of a synthetic video);
:func:`estimate_realism` turns the measurement into a :class:`~granpiv.synth.realism.Realism`, so
that rendering with it and measuring again closes the round trip.

How each quantity is measured (intensities are fractions of the camera's full scale):

- **background**: median of the pixels farther than ``r + BG_MARGIN_PX`` from every disk centre;
  **unevenness**: the largest relative departure of block medians of those pixels from it.
- **noise**: robust standard deviation (1.4826 MAD) of horizontal differences of neighbouring
  background pixels, divided by sqrt 2, less the camera's quantization noise (``q^2/12``).
- **brightness**: per particle, the median of its core (``rho < CORE_FRACTION r``); their mean,
  and their sd relative to the mean.  This is the *apparent* brightness: a partly transparent
  particle (opacity a over the plate) shows ``a b + (1 - a) bg``, which one frame cannot tell
  from a dimmer opaque one, so transparency is folded into the spread and the twin is
  rendered opaque with that spread.
- **radius and blur**: one fit of a blurred disk's edge, ``(I - bg)/(b_i - bg) = Phi((r - rho
  - s^2 / 2 sqrt(r rho))/s)`` (:func:`disk_edge`: the curvature term matters at small r),
  to the pooled, normalised profiles of all particles, each pixel used only when every *other*
  disk's edge is far (so touching neighbours in a dense cluster do not bias it) and, where
  enough disks show both sides, whose mirror image through the centre is too; the renderer's
  exact area coverage adds a one-pixel box to the Gaussian blur, so ``blur = sqrt(s^2 - 1/12)``.
- **specks**: isolated local maxima in the background more than ``SPECK_SIGMAS`` noise sd and
  ``SPECK_MIN`` above it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from granpiv.errors import InputError
from granpiv.synth.realism import Realism

#: background pixels lie this far beyond every disk's edge (blur and specks' halos stay inside)
BG_MARGIN_PX = 4.0
#: a particle's core: rho < CORE_FRACTION * r (away from the limb and the blurred edge)
CORE_FRACTION = 0.5
#: the edge fit uses pixels with rho in [EDGE_IN * r, r + EDGE_OUT_PX] ...
EDGE_IN = 0.6
EDGE_OUT_PX = 3.5
#: ... and only where every other disk's edge is at least this far (its blur does not reach)
NEIGHBOUR_CLEAR_PX = 3.0
#: ... and, when at least this many pixels qualify, only pixels whose mirror image through their
#: disk's centre does too (see :func:`_mirrored`)
MIRRORED_MIN = 500
#: block size (px) of the background's unevenness map
BG_BLOCK_PX = 32
#: a speck stands this many noise sd and at least SPECK_MIN (full scale) above the background
SPECK_SIGMAS = 6.0
SPECK_MIN = 0.05
_MAD = 1.4826  # MAD -> sd of a normal distribution


@dataclasses.dataclass(frozen=True)
class Look:
    """What one frame shows, in pixels and fractions of full scale.

    Attributes
    ----------
    radius_px : float
        Disk radius from the edge fit, px.
    brightness_mean : float
        Mean over particles of their core brightness (fraction of full scale).
    brightness_sd : float
        Relative robust sd of the particles' core brightness (the renderer's
        ``brightness_spread``).
    background : float
        Median background level.
    background_unevenness : float
        Largest relative departure of the background's block medians from its median.
    noise_sd : float
        Sensor noise standard deviation at the background level.
    blur_px : float
        Standard deviation of the optical blur (Gaussian), px.
    edge_sd_px : float
        Fitted edge width (pixel box and blur together), px.
    specks_per_mpx : float
        Static bright specks per megapixel of background.
    speck_brightness : float
        Median peak of the specks above the background.
    n_particles : int
        Particles used.
    """

    radius_px: float
    brightness_mean: float
    brightness_sd: float
    background: float
    background_unevenness: float
    noise_sd: float
    blur_px: float
    edge_sd_px: float
    specks_per_mpx: float
    speck_brightness: float
    n_particles: int

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _as_unit_float(frame: np.ndarray, full_scale: float | None) -> tuple[np.ndarray, float]:
    """The frame in fractions of full scale, and the quantization step (0 for float frames)."""
    f = np.asarray(frame)
    if f.ndim != 2:
        raise InputError(f"frame must be 2-D (H, W), got shape {f.shape}")
    if full_scale is None:
        full_scale = 1.0 if f.dtype.kind == "f" else float(np.iinfo(f.dtype).max)
    step = 0.0 if f.dtype.kind == "f" else 1.0 / float(full_scale)
    return f.astype(np.float64) / float(full_scale), step


def _nearest_two(centers_rc: np.ndarray, shape: tuple[int, int], reach: float):
    """Per pixel: distance to the nearest and second-nearest centre (capped at ``reach``), and
    the nearest's index (-1 where none is within ``reach``)."""
    h, w = shape
    d1 = np.full(shape, np.inf)
    d2 = np.full(shape, np.inf)
    idx = np.full(shape, -1, dtype=np.int64)
    rr = int(math.ceil(reach))
    for k, (rc, cc) in enumerate(centers_rc):
        r0, r1 = max(int(rc) - rr, 0), min(int(rc) + rr + 2, h)
        c0, c1 = max(int(cc) - rr, 0), min(int(cc) + rr + 2, w)
        if r0 >= r1 or c0 >= c1:
            continue
        yy = np.arange(r0, r1)[:, None] + 0.5 - rc
        xx = np.arange(c0, c1)[None, :] + 0.5 - cc
        d = np.hypot(yy, xx)
        a1, a2, ai = d1[r0:r1, c0:c1], d2[r0:r1, c0:c1], idx[r0:r1, c0:c1]
        closer = d < a1
        a2[...] = np.where(closer, a1, np.minimum(a2, d))
        ai[closer] = k
        a1[...] = np.where(closer, d, a1)
    return d1, d2, idx


def _robust_sd(x: np.ndarray) -> float:
    if x.size == 0:
        return 0.0
    return float(_MAD * np.median(np.abs(x - np.median(x))))


def disk_edge(rho: np.ndarray, r: float, s: float) -> np.ndarray:
    """Profile of a disk of radius ``r`` blurred by a Gaussian of sd ``s`` at distance ``rho``
    from its centre: ``Phi((r - rho - s^2 / (2 sqrt(r rho))) / s)``.  The curvature term moves
    the half-height inward by ``s^2 / 2r`` (a straight edge's ``Phi((r - rho)/s)`` would read
    the radius 2 % short at r = 7 px, s = 1.5 px); within 5e-4 of the exact profile (the
    noncentral chi-square distribution's ``chndtr(r^2/s^2, 2, rho^2/s^2)``) for s <= r / 4."""
    from scipy.special import ndtr

    return ndtr((r - rho - s * s / (2 * np.sqrt(r * np.maximum(rho, 1e-9)))) / s)


def _fit_edge(rho: np.ndarray, y: np.ndarray, r_guess: float) -> tuple[float, float]:
    """Least-squares fit of y = :func:`disk_edge` (rho, r, s); returns (r, s) in px."""
    from scipy.optimize import least_squares

    def resid(p):
        return disk_edge(rho, p[0], p[1]) - y

    sol = least_squares(resid, x0=[r_guess, 0.5], bounds=([0.3 * r_guess, 0.05], [3 * r_guess, 5]))
    return float(sol.x[0]), float(sol.x[1])


def measure_look(
    frame: np.ndarray,
    *,
    centers_px: np.ndarray,
    radius_px: float,
    full_scale: float | None = None,
) -> Look:
    """Measure a frame's look, given its disks' centres.

    Parameters
    ----------
    frame : ndarray of shape (H, W)
        One video frame (integer counts or floats in [0, 1]).
    centers_px : array_like of shape (N, 2), px
        Disk centres, x to the right and y up from the bottom edge (DESIGN §2).
    radius_px : float
        A first estimate of the disk radius (the fit refines it), px.
    full_scale : float, optional
        Count of a saturated pixel (default: the dtype's maximum; 1 for floats).

    Returns
    -------
    Look
    """
    img, q = _as_unit_float(frame, full_scale)
    h, w = img.shape
    c = np.asarray(centers_px, dtype=np.float64).reshape(-1, 2)
    if c.shape[0] < 3:
        raise InputError(f"need at least 3 disks to measure a video's look, found {c.shape[0]}")
    r0 = float(radius_px)
    if not math.isfinite(r0) or r0 <= 0:
        raise InputError(f"radius_px must be a positive number, got {radius_px!r}")
    rc = np.column_stack([h - c[:, 1], c[:, 0]])  # (row, col) of each centre, continuous
    reach = 2 * r0 + BG_MARGIN_PX + EDGE_OUT_PX + NEIGHBOUR_CLEAR_PX
    d1, d2, idx = _nearest_two(rc, (h, w), reach)

    bg_mask = d1 > r0 + BG_MARGIN_PX
    if bg_mask.sum() < 100:
        raise InputError("the frame shows too little background to measure its level and noise")
    bgv = img[bg_mask]
    background = float(np.median(bgv))

    # noise from horizontal neighbour differences inside the background, less quantization
    pair = bg_mask[:, 1:] & bg_mask[:, :-1]
    diff = (img[:, 1:] - img[:, :-1])[pair]
    sd = _robust_sd(diff) / math.sqrt(2.0)
    noise_sd = math.sqrt(max(sd * sd - q * q / 12.0, 0.0))

    # unevenness: block medians of the background
    blocks = []
    for r_ in range(0, h, BG_BLOCK_PX):
        for c_ in range(0, w, BG_BLOCK_PX):
            m = bg_mask[r_ : r_ + BG_BLOCK_PX, c_ : c_ + BG_BLOCK_PX]
            if m.sum() >= BG_BLOCK_PX * BG_BLOCK_PX // 4:
                blocks.append(np.median(img[r_ : r_ + BG_BLOCK_PX, c_ : c_ + BG_BLOCK_PX][m]))
    uneven = (
        float(np.max(np.abs(np.asarray(blocks) / background - 1)))
        if blocks and background > 0
        else 0.0
    )

    # per-particle cores
    n = c.shape[0]
    core = (d1 < CORE_FRACTION * r0) & (idx >= 0)
    lab = idx[core]
    vals = img[core]
    order = np.argsort(lab, kind="stable")
    lab, vals = lab[order], vals[order]
    starts = np.searchsorted(lab, np.arange(n))
    ends = np.searchsorted(lab, np.arange(n), side="right")
    b = np.array(
        [np.median(vals[s:e]) if e > s else np.nan for s, e in zip(starts, ends, strict=True)]
    )
    ok = np.isfinite(b)
    if ok.sum() < 3:
        raise InputError("fewer than 3 disks lie inside the frame")
    b_mean = float(np.mean(b[ok]))
    b_spread = float(np.std(b[ok]) / b_mean) if b_mean > 0 else 0.0

    # the pooled edge profile, each pixel normalised by its particle's core and the background
    band = (idx >= 0) & (d1 >= EDGE_IN * r0) & (d1 <= r0 + EDGE_OUT_PX)
    band &= d2 > r0 + NEIGHBOUR_CLEAR_PX  # every other disk's edge is far away
    band = _mirrored(band, idx, rc)
    k = idx[band]
    use = ok[k] & (b[k] - background > 0.05)
    rho = d1[band][use]
    y = (img[band][use] - background) / (b[k][use] - background)
    if rho.size < 50:
        raise InputError("too few clear disk edges to measure the radius and the blur")
    r_fit, s_fit = _fit_edge(rho, y, r0)
    blur = math.sqrt(max(s_fit * s_fit - 1.0 / 12.0, 0.0))

    # specks: bright isolated maxima of the background
    specks, peaks = _specks(img, bg_mask, background, noise_sd)
    area_mpx = bg_mask.sum() / 1e6
    return Look(
        radius_px=r_fit,
        brightness_mean=b_mean,
        brightness_sd=float(b_spread),
        background=background,
        background_unevenness=uneven,
        noise_sd=noise_sd,
        blur_px=blur,
        edge_sd_px=s_fit,
        specks_per_mpx=float(specks / area_mpx) if area_mpx > 0 else 0.0,
        speck_brightness=float(np.median(peaks)) if specks else 0.0,
        n_particles=int(ok.sum()),
    )


def _mirrored(band: np.ndarray, idx: np.ndarray, rc: np.ndarray) -> np.ndarray:
    """The pixels of ``band`` whose mirror image through their disk's centre is in ``band``
    too (of the same disk), when they are at least MIRRORED_MIN; else ``band``.

    A disk at a cluster's edge shows a clear edge on its outer side only, and a centre found
    off by d along it reads the radius off by d; with both sides of every disk, an error in
    the centre widens the pooled edge instead (by d^2 in s^2).  The detector's centres of such
    disks lie 0.3-0.8 px outward for 7-8 px disks blurred by 1.2-1.5 px (the neighbours' light
    past the bisector is lost to them): -3 to -5 % in the radius, -0.3 to +1.5 % with this."""
    rows, cols = np.nonzero(band)
    k = idx[rows, cols]
    mr = np.floor(2 * rc[k, 0] - rows - 0.5).astype(np.intp)
    mc = np.floor(2 * rc[k, 1] - cols - 0.5).astype(np.intp)
    h, w = band.shape
    inside = (mr >= 0) & (mr < h) & (mc >= 0) & (mc < w)
    both = np.zeros(rows.size, bool)
    both[inside] = band[mr[inside], mc[inside]] & (idx[mr[inside], mc[inside]] == k[inside])
    if both.sum() < MIRRORED_MIN:
        return band
    out = np.zeros_like(band)
    out[rows[both], cols[both]] = True
    return out


def _specks(img, bg_mask, background, noise_sd) -> tuple[int, np.ndarray]:
    import cv2

    level = background + max(SPECK_SIGMAS * noise_sd, SPECK_MIN)
    hot = (img > level) & bg_mask
    if not hot.any():
        return 0, np.empty(0)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(hot.astype(np.uint8), connectivity=8)
    peaks = []
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] <= 25:  # a speck is a few px; larger bright areas are not
            peaks.append(float(img[lab == i].max()) - background)
    return len(peaks), np.asarray(peaks)


def realism_from_look(look: Look) -> Realism:
    """The renderer's knobs that reproduce a measured look (the rest stay at their ideal values).

    Texture, limb darkening and outline departures are not separated from the brightness spread
    and the blur; transparency is part of the apparent brightness spread (see the module).
    """
    return Realism(
        brightness=min(max(look.brightness_mean, 1e-3), 1.0),
        brightness_spread=look.brightness_sd,
        blur=look.blur_px,
        noise=look.noise_sd,
        background=min(look.background, 1.0),
        background_variation=look.background_unevenness,
        specks_per_mpx=look.specks_per_mpx,
        speck_brightness=min(look.speck_brightness, 1.0) if look.specks_per_mpx else 0.6,
    )


def estimate_realism(
    source,
    *,
    frame: int = 0,
    centers_px: np.ndarray | None = None,
    radius_px: float | None = None,
) -> tuple[Realism, Look]:
    """Measure a video's look on one frame and return the renderer's matching knobs.

    Parameters
    ----------
    source : FrameSource or ndarray of shape (H, W)
        A video (``granpiv.open_frames``) or one frame.
    frame : int
        Which frame of ``source`` to measure (a pre-contact frame shows the most clear edges).
    centers_px : array_like of shape (N, 2), px, optional
        Disk centres (x right, y up).  Default: found by :func:`granpiv.image.detect_disks`.
    radius_px : float, optional
        First estimate of the radius, px (default: the detector's).

    Returns
    -------
    (Realism, Look)
        The ``[realism]`` settings that reproduce the look, and the measurement itself.
    """
    if isinstance(source, np.ndarray):
        img, full_scale = source, None
    else:
        if not 0 <= frame < len(source):
            raise InputError(f"frame {frame} is outside the video (0 to {len(source) - 1})")
        img = source.read(frame)
        full_scale = float(2 ** int(source.bit_depth) - 1)
    if centers_px is None:
        from granpiv.image import detect_disks

        found = detect_disks(img, radius_px=radius_px)
        centers_px = np.column_stack([found.x_px, found.y_px])
        if radius_px is None:
            radius_px = float(found.radius_px)
    if radius_px is None:
        raise InputError("radius_px is needed when centers_px is given")
    look = measure_look(img, centers_px=centers_px, radius_px=radius_px, full_scale=full_scale)
    return realism_from_look(look), look

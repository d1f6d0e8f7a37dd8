"""Frames made ready for PIV: binary mass image, soft image, blurred image, coarse image.

:func:`prepare_frame` turns one frame into a :class:`PreparedFrame`:

* the **binary** frame (particles True: the mass, as in the paper), binarized with
  :func:`granpiv.image.binarize` at one level;
* the **soft** image: the grey frame mapped so that the plate is 0, the binarization level
  1/2 and bright particles 1 (:func:`soft_image`; boolean frames are their own soft image);
* the **smooth** image: ``soft`` lightly Gaussian-blurred, read by the fine fit;
* the **coarse** image: ``soft`` reduced ``downsample`` times, read by the coarse
  correlation (made on first use).

In a video (one level and plate grey value for every frame), 8/16-bit frames are prepared
only near white pixels (:func:`_prepare_active`): on a dark plate holding two clusters that is
a few tenths of the frame.  The PIV itself is in :mod:`granpiv.piv.passes`.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from granpiv.errors import InputError

if TYPE_CHECKING:
    from granpiv.piv.energy import LatticeIntegral
    from granpiv.piv.settings import PIVSettings


def soft_floor(frame: np.ndarray, background=None) -> float:
    """The plate's grey value in a frame: its 1st percentile (every 4th pixel each way), after
    subtracting ``background`` when given."""
    arr = np.asarray(frame)
    sample = arr[::4, ::4]
    if background is None and arr.dtype in (np.uint8, np.uint16):
        hist = np.bincount(sample.ravel(), minlength=256)
        return float(np.searchsorted(np.cumsum(hist), 0.01 * sample.size))
    img = sample.astype(np.float32)
    if background is not None:
        img -= np.asarray(background, dtype=np.float32)[::4, ::4]
    return float(np.percentile(img, 1.0))


def soft_image(
    frame: np.ndarray, level: float, background=None, out=None, floor: float | None = None
) -> np.ndarray:
    """Grey frame -> float32 image with the background at 0, ``level`` at 1/2, bright at 1.

    The background grey value ``floor`` (default: :func:`soft_floor` of this frame) maps to 0;
    pixels above ``2 level - floor`` saturate at 1, so unevenly bright particles look alike
    while their anti-aliased edges keep their sub-pixel profile.  ``background`` (a frame) is
    subtracted first.  8- and 16-bit frames go through a lookup table (one pass).  ``out``
    (float32, the frame's shape), when given, receives the result.
    """
    arr = np.asarray(frame)
    out = _buffer(out, arr.shape)
    lo = soft_floor(arr, background) if floor is None else float(floor)
    span = 2.0 * (float(level) - lo)
    if background is None and arr.dtype in (np.uint8, np.uint16):
        import cv2

        lut = _soft_lut(arr.dtype, level, lo)
        if arr.dtype == np.uint8:
            return cv2.LUT(arr, lut.reshape(1, 256), dst=out)
        return np.take(lut, arr, out=out)
    img = np.subtract(arr, 0.0, out=out, dtype=np.float32, casting="unsafe")
    if background is not None:
        img -= np.asarray(background, dtype=np.float32)
    if not span > 0:  # no grey levels between the floor and the level: a step
        np.copyto(img, img > np.float32(level))
        return img
    img -= np.float32(lo)
    img *= np.float32(1.0 / span)
    np.clip(img, 0.0, 1.0, out=img)
    return img


def _buffer(out, shape) -> np.ndarray:
    """``out`` when it is a float32 array of ``shape`` to reuse, else a new one."""
    if out is not None and out.shape == tuple(shape) and out.dtype == np.float32:
        return out
    return np.empty(shape, np.float32)


@dataclass
class PreparedFrame:
    """One frame made ready for PIV (reused by both pairs a frame belongs to in a video).

    Attributes
    ----------
    binary : ndarray of shape (h, w), bool
        Particles True (mass).
    soft : ndarray of shape (h, w), float32
        Background 0, binarization level 1/2, bright particles 1 (see :func:`soft_image`).
    smooth : ndarray of shape (h, w), float32
        ``soft`` blurred (the fine fit takes its derivatives as it goes).
    downsample : int
        Reduction factor of :attr:`coarse`.

    The coarse image (``soft`` reduced ``downsample`` times by area averaging, shape
    (h // f, w // f)) is made on first use: a warm-started pair does not need it.
    """

    binary: np.ndarray
    #: ``soft`` when made (None: made from :attr:`_frame` on first use)
    _soft: np.ndarray | None
    #: ``smooth`` when made (None: made from :attr:`smooth_t` on first use)
    _smooth: np.ndarray | None
    downsample: int = 1
    _coarse: np.ndarray | None = None
    #: the regions (r0, r1, c0, c1) where ``soft`` was computed, each a rectangle of
    #: ``smooth`` plus the blur's halo (zero elsewhere), shape (m, 4); None: the whole frame
    spans: np.ndarray | None = None
    #: the integral image of ``binary`` (``cv2.integral``), when it was made on the way: whole,
    #: or at the PIV grid's block lattice only (what the window weights read)
    integral: np.ndarray | LatticeIntegral | None = None
    #: which ACTIVE_TILE px tiles hold a white pixel (active-region path only)
    tiles: np.ndarray | None = None
    _smooth_t: np.ndarray | None = None
    #: a buffer of a recycled frame for :attr:`smooth_t`, and that frame's ``spans`` (where
    #: the buffer may be non-zero; None: anywhere)
    _smooth_t_spare: np.ndarray | None = None
    _spare_spans: np.ndarray | None = None
    #: the grey frame (a private copy) and its soft map (the lookup table of
    #: :func:`soft_image`), when ``soft`` is made on first use (:func:`_prepare_active`)
    _frame: np.ndarray | None = None
    _lut: np.ndarray | None = None
    #: the map (floor, 1 / span) with which the blur read the grey frame as its soft image
    #: (:func:`_soft_map`), when it did
    _map: tuple | None = None
    #: buffers a recycled frame hands to the next (``"frame"``, ``"white"``, ``"integral"``
    #: once made)
    _buffers: dict | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.binary.shape

    @property
    def soft(self) -> np.ndarray:
        """Background 0, binarization level 1/2, bright particles 1 (:func:`soft_image`); a
        frame blurred straight from its grey values (:func:`_prepare_active`) makes it on first
        use (the coarse correlation of a cold pair): the lookup table over :attr:`spans`, zero
        elsewhere."""
        if self._soft is None:
            self._soft = _soft_in(self._frame, self._lut, self.spans)
        return self._soft

    @property
    def smooth(self) -> np.ndarray:
        """``soft`` blurred (shape (h, w)); a frame blurred straight into :attr:`smooth_t`
        (:func:`_prepare_active`) makes it from that on first use."""
        if self._smooth is None:
            self._smooth = np.ascontiguousarray(self._smooth_t.T)
        return self._smooth

    @property
    def smooth_t(self) -> np.ndarray:
        """``smooth`` transposed (C-contiguous, shape (w, h)), made on first use: the fine
        fit's block kernel reads the columns of a window as contiguous memory."""
        if self._smooth_t is None:
            self._smooth_t = _transposed(self.smooth, self.spans, self._smooth_t_spare,
                                         self._spare_spans)  # fmt: skip
            self._smooth_t_spare = self._spare_spans = None
        return self._smooth_t

    @property
    def coarse(self) -> np.ndarray:
        if self._coarse is None:
            h, w = self.shape
            if (
                self._soft is None
                and self._map is not None
                and self.downsample == 4
                and min(h, w) >= 4
            ):
                from granpiv.piv._prep_kernels import coarse_of_grey  # (no soft image made)

                self._coarse = coarse_of_grey(self._frame, self.spans, *self._map)
            else:
                self._coarse = _reduce(self.soft, self.downsample)
        return self._coarse


def _transposed(img, spans, buf, old_spans) -> np.ndarray:
    """``img`` transposed into ``buf`` (a recycled buffer, or None).  With ``spans``, the
    rectangles (r0, r1, c0, c1) outside which ``img`` is zero, only those are transposed (and
    the recycled buffer cleared only where ``old_spans`` says it may hold values)."""
    import cv2

    if buf is None or buf.shape != img.shape[::-1] or buf.dtype != img.dtype:
        if spans is None:
            return cv2.transpose(img)
        buf, old_spans = np.zeros(img.shape[::-1], img.dtype), np.zeros((0, 4), np.int64)
    if spans is None:
        return cv2.transpose(img, dst=buf)
    if old_spans is None:
        buf.fill(0.0)
    elif not np.array_equal(old_spans, spans):
        for r0, r1, c0, c1 in old_spans:
            buf[c0:c1, r0:r1] = 0.0
    for r0, r1, c0, c1 in spans:  # (overlapping rectangles get the same values)
        cv2.transpose(img[r0:r1, c0:c1], dst=buf[c0:c1, r0:r1])
    return buf


def _reduce(soft: np.ndarray, f: int) -> np.ndarray:
    """``soft`` reduced ``f`` times by area averaging (the incomplete last rows/columns cut)."""
    import cv2

    h, w = soft.shape
    hc, wc = h // f, w // f
    if f > 1 and hc > 0 and wc > 0:
        return cv2.resize(soft[: hc * f, : wc * f], (wc, hc), interpolation=cv2.INTER_AREA)
    return soft


def _soft_in(frame: np.ndarray, lut: np.ndarray, spans, soft=None, roi=None) -> np.ndarray:
    """The soft image of an 8/16-bit ``frame`` (the lookup table ``lut``) in the rectangles
    ``spans`` (r0, r1, c0, c1), written into ``soft`` (default: a new zero image: zero
    elsewhere) and multiplied by the mask ``roi`` when given (overlapping rectangles get the
    same values)."""
    import cv2

    if soft is None:
        soft = np.zeros(frame.shape, np.float32)
    for r0, r1, c0, c1 in spans:
        if frame.dtype == np.uint8:
            cv2.LUT(frame[r0:r1, c0:c1], lut.reshape(1, 256), dst=soft[r0:r1, c0:c1])
        else:
            np.take(lut, frame[r0:r1, c0:c1], out=soft[r0:r1, c0:c1])
        if roi is not None:
            soft[r0:r1, c0:c1] *= roi[r0:r1, c0:c1]
    return soft


def frame_level(frame, binarize_options: dict | None = None) -> float | None:
    """The global binarization level of a grey frame (None for boolean frames or the
    ``adaptive`` method, which has no single level)."""
    from granpiv.image import threshold_level

    arr = np.asarray(frame)
    opts = dict(binarize_options or {})
    method = opts.get("method", "otsu")
    if arr.dtype == bool or method == "adaptive":
        return None
    return float(
        threshold_level(
            arr, method, threshold=opts.get("threshold"), background=opts.get("background")
        )
    )


def prepare_frame(
    frame,
    settings: PIVSettings | None = None,
    binarize_options: dict | None = None,
    level: float | None = None,
    need_binary: bool = True,
    reuse: PreparedFrame | None = None,
    floor: float | None = None,
    near: PreparedFrame | None = None,
) -> PreparedFrame:
    """Binary, soft, coarse and smoothed images of one frame, as used by :func:`piv_pair`.

    A boolean frame is its own soft image.  A grey frame is binarized with
    :func:`granpiv.image.binarize` (``binarize_options`` passed on) at ``level`` (default: the
    method's level for this frame, :func:`frame_level`) and mapped by :func:`soft_image`
    around that level.  ``need_binary=False`` skips the binary clean-up and its integral
    image (frame b of a pair).
    ``reuse``: a prepared frame no longer needed, whose image buffers are overwritten (a video
    loop recycles them: fresh 6 MB arrays cost their page faults, ~2 ms a 1200 x 1200 frame).
    ``floor``: the plate's grey value for :func:`soft_image` (default: this frame's).

    With ``level`` and ``floor`` given (a video), an 8/16-bit frame without a background frame
    gets its soft and smoothed images only near white pixels, of this frame and of ``near``
    (frame a, when this is frame b of a pair), and zero elsewhere: :func:`_prepare_active`.
    """
    import cv2

    from granpiv.image import binarize, roi_mask

    if settings is None:
        from granpiv.piv.settings import PIVSettings

        settings = PIVSettings()
    st = settings
    arr = np.asarray(frame)
    if arr.ndim != 2:
        raise InputError(f"frames must be 2-D grey or boolean images, got shape {arr.shape}")
    opts = dict(binarize_options or {})
    roi = opts.get("roi")
    if arr.dtype == bool:
        binary = arr & roi_mask(roi, arr.shape) if roi is not None else arr
        soft = binary.astype(np.float32)
    elif opts.get("method", "otsu") == "adaptive":
        binary = binarize(arr, **opts)
        soft = binary.astype(np.float32)
    elif (
        arr.dtype in (np.uint8, np.uint16)
        and opts.get("background") is None
        and st.blur > 0
        and level is not None
        and floor is not None
    ):
        return _prepare_active(arr, st, opts, level, floor, need_binary, reuse, near)
    else:
        if level is None:
            level = frame_level(arr, opts)
        bg = opts.get("background")
        out = reuse._soft if reuse is not None else None
        soft = soft_image(arr, level, bg, out=out, floor=floor)
        if roi is not None:
            soft *= roi_mask(roi, arr.shape)
        if need_binary:
            binary = _clean(soft > 0.5, opts)
        else:
            binary = np.zeros(arr.shape, bool)
    if st.blur > 0:
        k = 2 * int(math.ceil(3 * st.blur)) + 1
        smooth = _buffer(reuse._smooth if reuse is not None else None, arr.shape)
        if smooth is soft:  # the recycled frame had no blur
            smooth = np.empty_like(soft)
        cv2.GaussianBlur(soft, (k, k), st.blur, dst=smooth, borderType=cv2.BORDER_CONSTANT)
    else:
        smooth = soft
    return _with_spare(PreparedFrame(binary, soft, smooth, st.downsample), reuse)


#: tile size (px) of the active-region bookkeeping of :func:`_prepare_active`
ACTIVE_TILE = 32


def _white_tiles(integ: np.ndarray) -> np.ndarray:
    """Which :data:`ACTIVE_TILE` px tiles hold a white pixel, from the integral image of the
    white pixels; bool, shape (ceil(h / tile), ceil(w / tile))."""
    h, w = integ.shape[0] - 1, integ.shape[1] - 1
    t = ACTIVE_TILE
    rows = np.minimum(np.arange(-(-h // t) + 1) * t, h)
    cols = np.minimum(np.arange(-(-w // t) + 1) * t, w)
    c = integ[np.ix_(rows, cols)]
    return (c[1:, 1:] - c[:-1, 1:] - c[1:, :-1] + c[:-1, :-1]) > 0


def _active_spans(tiles: np.ndarray, shape: tuple[int, int], radius: int) -> np.ndarray:
    """Columns ``[c0, c1)`` within ``radius`` px (rounded up to whole tiles) of a white tile,
    one span per row of tiles, shape (rows of tiles, 2), int64 (``c0 == c1``: nothing there)."""
    import cv2

    t = ACTIVE_TILE
    cols = np.minimum(np.arange(tiles.shape[1] + 1) * t, shape[1])
    k = -(-int(radius) // t)
    if k > 0 and tiles.any():
        kernel = np.ones((2 * k + 1, 2 * k + 1), np.uint8)
        tiles = cv2.dilate(tiles.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT) > 0
    spans = np.zeros((tiles.shape[0], 2), np.int64)
    rows = np.flatnonzero(tiles.any(axis=1))
    on = tiles[rows]
    first = np.argmax(on, axis=1)  # the first and last white tile of each such row
    last = on.shape[1] - 1 - np.argmax(on[:, ::-1], axis=1)
    spans[rows, 0] = cols[first]
    spans[rows, 1] = cols[last + 1]
    return spans


def _rectangles(spans: np.ndarray, h: int, slack: float = 1.3) -> list[tuple[int, int, int, int]]:
    """Consecutive rows of tiles merged into rectangles (r0, r1, c0, c1) spanning the union of
    their columns while that adds at most ``slack`` - 1 of area (fewer, larger filter calls).
    Every span lies inside one rectangle."""
    t = ACTIVE_TILE
    out = []
    i, n = 0, spans.shape[0]
    while i < n:
        if spans[i, 1] <= spans[i, 0]:
            i += 1
            continue
        j, c0, c1, area = i + 1, spans[i, 0], spans[i, 1], spans[i, 1] - spans[i, 0]
        while j < n and spans[j, 1] > spans[j, 0]:
            u0, u1 = min(c0, spans[j, 0]), max(c1, spans[j, 1])
            a = area + spans[j, 1] - spans[j, 0]
            if (u1 - u0) * (j + 1 - i) > slack * a:
                break
            c0, c1, area, j = u0, u1, a, j + 1
        out.append((i * t, min(j * t, h), int(c0), int(c1)))
        i = j
    return out


def _outside(old, new) -> list[tuple[int, int, int, int]]:
    """The part of rectangle ``old`` (r0, r1, c0, c1) outside rectangle ``new``, as at most
    four rectangles."""
    r0, r1, c0, c1 = (int(x) for x in old)
    n0, n1, m0, m1 = (int(x) for x in new)
    out = [(r0, min(n0, r1), c0, c1), (max(n1, r0), r1, c0, c1)]
    top, bottom = max(r0, n0), min(r1, n1)
    out += [(top, bottom, c0, min(m0, c1)), (top, bottom, max(m1, c0), c1)]
    return [b for b in out if b[0] < b[1] and b[2] < b[3]]


def _cleans(opts: dict) -> bool:
    """Whether the binarization options ask for any clean-up of the thresholded frame."""
    return bool(opts.get("opening_radius") or opts.get("fill_holes") or opts.get("min_area"))


def _clean(white: np.ndarray, opts: dict, tiles: np.ndarray | None = None) -> np.ndarray:
    """The thresholded frame ``white`` cleaned as :func:`granpiv.image.binarize` does with the
    options' opening, hole filling and minimum area (the same pixels).

    The common case, a minimum area alone, is done by :func:`granpiv.piv._prep_kernels.drop_small`
    (each search stops once a component is known to be large: ~10x faster than labelling
    every component of a 1200 x 1200 frame; with ``tiles``, the :data:`ACTIVE_TILE` px tiles
    holding every white pixel, only those are scanned); the returned array is ``white`` itself
    when nothing was dropped (so its integral image still holds)."""
    from granpiv.image import binarize

    min_area = opts.get("min_area", 0)
    whole = isinstance(min_area, int | np.integer) and not isinstance(min_area, bool)
    if whole and min_area >= 0 and not opts.get("opening_radius") and not opts.get("fill_holes"):
        if min_area <= 1:
            return white
        from granpiv.piv import _prep_kernels

        white = np.ascontiguousarray(white, dtype=bool)
        out = white.copy()
        if tiles is None:
            removed = _prep_kernels.drop_small(white, int(min_area), out)
        else:
            removed = _prep_kernels.drop_small_runs(white, int(min_area), out, tiles, ACTIVE_TILE)
        return out if removed else white
    keys = ("opening_radius", "fill_holes", "max_hole_area", "min_area")
    return binarize(white, **{k: opts[k] for k in keys if k in opts})


_SCRATCH = threading.local()


def _scratch(shape: tuple[int, int]) -> np.ndarray:
    """A float32 work image of ``shape`` for this thread (kept between calls)."""
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or buf.shape != shape:
        buf = _SCRATCH.buf = np.empty(shape, np.float32)
    return buf


@functools.lru_cache(maxsize=16)
def _soft_lut(dtype, level: float, floor: float) -> np.ndarray:
    """The lookup table of :func:`soft_image` for 8- or 16-bit frames (float32, read-only:
    one table per level and floor, made once)."""
    levels = np.arange(256 if dtype == np.uint8 else 65536, dtype=np.float32)
    span = 2.0 * (float(level) - float(floor))
    if span > 0:
        lut = np.clip((levels - np.float32(floor)) * np.float32(1.0 / span), 0.0, 1.0)
    else:
        lut = (levels > level).astype(np.float32)
    lut.setflags(write=False)
    return lut


def _prepare_active(arr, st, opts, level, floor, need_binary, reuse, near) -> PreparedFrame:
    """:func:`prepare_frame` for 8/16-bit frames at a known level and floor, computing the soft
    and smoothed images only near white pixels of this frame and of ``near`` (zero elsewhere):
    in a frame of two clusters on a dark plate that is a few tenths of it.

    The radius covers everything a fit of a window with mass reads: the window, the largest
    displacement, the blur and the derivative; with frame a's particles in frame b's region
    too, the fields equal those of full frames even where a particle dims below the level in
    frame b.  (The coarse correlation, run only on cold pairs, also sees zeros far from any
    particle, where full frames have the plate's noise: ``peak_ratio`` may differ there.)

    Where the fit reads the transposed image and the blur is the 7-tap kernel, the frame is
    blurred straight from its grey values (:func:`_blur_t`): the soft image is made only if
    a cold pair's coarse correlation asks for it.  The frame's copy and binary image reuse
    the buffers of the recycled frame ``reuse``; the integral image is made only at the
    points the window weights read (:func:`_integral`).
    """
    from granpiv.image import roi_mask
    from granpiv.piv import _prep_kernels

    h, w = arr.shape
    bufs = _buffers(reuse, arr)
    grey = bufs["frame"]  # a private copy (bottom-up .cine frames are views of the file)
    white = bufs["white"]
    roi = opts.get("roi")
    if roi is not None:
        roi = roi_mask(roi, arr.shape)
    tiles = _threshold(arr, level, grey, white, roi)
    # the binary frame's white runs, found while it is in the cache: the minimum area is
    # dropped on them and the integral image made from them (below)
    runs = _prep_kernels.runs_in_tiles(white, tiles, ACTIVE_TILE) if need_binary else None
    binary, exact = white, need_binary  # exact: the runs are binary's (frame b: no integral)
    if need_binary and _cleans(opts):
        min_area = _min_area_alone(opts)
        if min_area is None:  # other clean-up options: a cleaned copy
            binary = _clean(white, opts, tiles)
            exact = binary is white
        elif min_area > 1:  # in place: the same pixels (drop_runs)
            _prep_kernels.drop_runs(*runs, min_area, white)
    kr = int(math.ceil(3 * st.blur))
    radius = st.window + 2 * int(math.ceil(st.max_displacement)) + kr + 4
    near_tiles = tiles
    if near is not None and near.tiles is not None and near.tiles.shape == tiles.shape:
        near_tiles = tiles | near.tiles  # frame b of a pair is read around frame a's particles
    # the rectangles of _rectangles(_active_spans(...)), each with a halo of the blur's
    # radius: the soft image is computed there
    k = -(-int(radius) // ACTIVE_TILE)
    rects, halo = _prep_kernels.active_regions(near_tiles, h, w, ACTIVE_TILE, k, kr, 1.3)
    lut = _soft_lut(arr.dtype, level, floor)
    soft = smooth = smooth_t = None
    if kr == 3 and _fit_reads_transposed(st) and _opencv_blurs_avx2():  # blur into smooth_t
        smooth_t = _t_buffer(reuse, halo if len(rects) == 1 else rects, (w, h))
        # the map with which the blur reads the grey frame as its soft image (None: it cannot)
        mapping = _soft_map(arr.dtype, level, floor) if roi is None else None
        direct = mapping is not None
        if not direct:
            soft = _soft_only(reuse, halo, (h, w))
    else:
        mapping, direct = None, False
        soft, smooth = _soft_and_smooth(reuse, halo, (h, w))
    if not direct:
        _soft_in(grey, lut, halo, soft, roi)
    if smooth_t is not None:
        _blur_t(grey if direct else soft, rects, halo, st.blur, smooth_t, mapping)
    else:
        _blur(soft, rects, halo, st.blur, smooth)
    # (after the blur, which reads the grey frame while it is still in the cache)
    integ = _integral(runs, st, bufs, (h, w)) if exact else None
    frame = PreparedFrame(
        binary,
        soft,
        smooth,
        st.downsample,
        spans=halo,
        integral=integ,
        tiles=tiles,
        _frame=grey if soft is None else None,
        _lut=lut,
        _map=mapping,
        _buffers=bufs,
    )
    if smooth_t is not None:
        frame._smooth_t = smooth_t
        return frame
    return _with_spare(frame, reuse)


def _integral(runs, st, bufs, shape):
    """The integral image of the binary frame whose white runs are ``runs``, as far as the
    PIV's window weights read it (:func:`granpiv.piv.energy.mass_and_weights`): at the
    points of its grid's block lattice (:func:`_grid_lattice`), else whole (written into the
    recycled buffer ``bufs["integral"]``)."""
    from granpiv.piv import _prep_kernels
    from granpiv.piv.energy import LatticeIntegral

    lattice = _grid_lattice(shape, int(st.window), int(st.step))
    if lattice is None:
        h, w = shape
        buf = bufs.get("integral")
        if buf is None:
            buf = bufs["integral"] = np.empty((h + 1, w + 1), np.int32)
        return _prep_kernels.integral_of_runs(*runs, buf)
    r0, c0, g, m, n = lattice
    values = _prep_kernels.lattice_of_runs(*runs, r0, c0, g, np.empty((m, n), np.int32))
    return LatticeIntegral(values, r0, c0, g)


@functools.lru_cache(maxsize=16)
def _grid_lattice(shape, window: int, step: int):
    """:func:`granpiv.piv.energy.block_lattice` of the PIV grid of a frame of ``shape`` (None
    also when the frame holds no window)."""
    from granpiv.piv.energy import block_lattice
    from granpiv.piv.grid import make_grid

    if min(shape) < window or window < 4 or step < 1:
        return None
    return block_lattice(make_grid(shape, window, step))


def _threshold(arr, level, grey, white, roi) -> np.ndarray:
    """``grey[:] = arr`` and ``white = arr > level`` (OpenCV's and numpy's comparison: for
    integer grey values, ``> floor(level)``) within the mask ``roi`` (None: everywhere), and
    which :data:`ACTIVE_TILE` px tiles hold a white pixel (the tiles :func:`_white_tiles`
    finds from the integral image)."""
    import cv2

    from granpiv.piv import _prep_kernels

    top = np.iinfo(grey.dtype).max
    if roi is None and math.isfinite(level) and level >= 0:  # one pass
        thr = grey.dtype.type(min(math.floor(level), top))
        src, flipped = arr, False  # (C-contiguous rows: the kernel's vectorized loop)
        if not arr.flags.c_contiguous:
            src, flipped = arr[::-1], True
            if not src.flags.c_contiguous:
                np.copyto(grey, arr)
                src, flipped = grey, False
        return _prep_kernels.threshold_tiles(src, flipped, thr, grey, white, ACTIVE_TILE)
    np.copyto(grey, arr)
    if grey.dtype == np.uint8:  # x > level; OpenCV compares with floor(level) for 8-bit data
        cv2.threshold(grey, float(level), 1, cv2.THRESH_BINARY, dst=white.view(np.uint8))
    else:
        np.greater(grey, level, out=white)
    if roi is not None:
        white &= roi
    return _prep_kernels.tiles_of(white, ACTIVE_TILE)


def _min_area_alone(opts: dict) -> int | None:
    """The minimum area when it is the only clean-up the options ask for (a whole number
    >= 0; no opening, no hole filling), else None."""
    min_area = opts.get("min_area", 0)
    whole = isinstance(min_area, int | np.integer) and not isinstance(min_area, bool)
    if not whole or min_area < 0 or opts.get("opening_radius") or opts.get("fill_holes"):
        return None
    return int(min_area)


def _buffers(reuse, arr) -> dict:
    """The copy and binary buffers for frame ``arr`` (and the whole integral image's, once
    made): the recycled frame's (which gives them up), else new ones."""
    h, w = arr.shape
    bufs = reuse._buffers if reuse is not None else None
    if reuse is not None:
        reuse._buffers = None
    if bufs is None or bufs["frame"].shape != (h, w) or bufs["frame"].dtype != arr.dtype:
        bufs = {
            "frame": np.empty((h, w), arr.dtype),
            "white": np.empty((h, w), bool),
        }
    return bufs


def _drop_small_in_place(
    white: np.ndarray, opts: dict, tiles: np.ndarray, tile: int = ACTIVE_TILE
) -> int | None:
    """:func:`_clean` of the common case, a minimum area alone, done in ``white`` itself
    (which must be C-contiguous; its white pixels all in the ``tile`` px tiles marked in
    ``tiles``): the number of pixels cleared; None for other options.

    In place is the same result: every white run is found before any is cleared
    (:func:`granpiv.piv._prep_kernels.drop_runs`)."""
    min_area = _min_area_alone(opts)
    if min_area is None:
        return None
    if min_area <= 1:
        return 0
    from granpiv.piv import _prep_kernels

    return int(_prep_kernels.drop_small_runs(white, min_area, white, tiles, tile))


def binary_frame(frame, level: float, opts: dict) -> np.ndarray | None:
    """``binarize(frame, method="fixed", threshold=level, **opts)`` (the same pixels) for an
    8/16-bit frame whose options ask for a minimum area at most: the threshold, then the PIV's
    small-component kernel (:func:`_drop_small_in_place`: ~10x faster than labelling every
    component, and free of the GIL), then the region of interest; None for other options
    (a background frame, an opening, hole filling)."""
    from granpiv.image import roi_mask

    arr = np.asarray(frame)
    if arr.ndim != 2 or arr.dtype not in (np.uint8, np.uint16) or not math.isfinite(level):
        return None
    if opts.get("background") is not None:
        return None
    white = np.greater(arr, level, out=np.empty(arr.shape, bool))  # (C order: the kernel's)
    if (
        _cleans(opts)
        and _drop_small_in_place(white, opts, np.ones((1, 1), bool), max(arr.shape)) is None
    ):
        return None
    if opts.get("roi") is not None:
        white &= roi_mask(opts["roi"], white.shape)
    return white


@functools.lru_cache(maxsize=16)
def _soft_map(dtype, level: float, floor: float) -> tuple[np.float32, np.float32] | None:
    """``(floor, 1 / span)`` (float32) with which :func:`granpiv.piv._prep_kernels.gauss7_t`
    maps grey values to the soft image, when that gives every value of the lookup table
    (:func:`_soft_lut`) bit for bit; None when it does not (a step: no grey levels between the
    floor and the level)."""
    from granpiv.piv import _prep_kernels

    span = 2.0 * (float(level) - float(floor))
    if not span > 0:
        return None
    f, inv = np.float32(floor), np.float32(1.0 / span)
    levels = np.arange(256 if dtype == np.uint8 else 65536).astype(dtype)
    got = _prep_kernels.soft_values(levels, f, inv)
    want = _soft_lut(dtype, level, floor)
    if not np.array_equal(got.view(np.uint32), want.view(np.uint32)):
        return None
    return f, inv


@functools.cache
def _opencv_blurs_avx2() -> bool:
    """Whether this machine's OpenCV blurs with its AVX2 code, whose float arithmetic
    :func:`granpiv.piv._prep_kernels.gauss7_t` reproduces (OpenCV dispatches its smoothing
    for SSE2, SSE4.1 and AVX2 only, so also on AVX-512 machines); elsewhere the video path
    keeps ``cv2.GaussianBlur`` and a transpose, so both paths give the same numbers."""
    import cv2

    return "*AVX2" in cv2.getCPUFeaturesLine().split()


def _fit_reads_transposed(st) -> bool:
    """Whether the fine fit of these settings reads the transposed smoothed image (blocks of
    gcd(window, step) in 8..16 px: :func:`granpiv.piv.passes._lk`); else it reads ``smooth``."""
    return 8 <= math.gcd(int(st.window), int(st.step)) <= 16


def _cleared(bufs, old, halo, shape) -> None:
    """Zero the buffers ``bufs`` (recycled, of ``shape``) where their frame wrote (its regions
    ``old``; None: anywhere) and the new ``halo`` will not overwrite."""
    if old is None:
        for b in bufs:
            b.fill(0.0)
    elif len(halo) == 1 and len(old) == 1:
        for r0, r1, c0, c1 in _outside(old[0], halo[0]):
            for b in bufs:
                b[r0:r1, c0:c1] = 0.0
    elif not np.array_equal(old, halo):
        for r0, r1, c0, c1 in old:
            for b in bufs:
                b[r0:r1, c0:c1] = 0.0


def _soft_and_smooth(reuse, halo, shape):
    """The soft and smooth buffers of a new frame: the recycled frame's, cleared where the new
    halo does not overwrite them, else new zero images."""
    soft = reuse._soft if reuse is not None else None
    if soft is not None and soft.shape == shape and reuse._smooth is not None:
        if reuse._smooth is not soft:  # (a frame without blur has smooth = soft)
            _cleared((soft, reuse._smooth), reuse.spans, halo, shape)
            return soft, reuse._smooth
    return np.zeros(shape, np.float32), np.zeros(shape, np.float32)


def _soft_only(reuse, halo, shape):
    """The soft buffer of a new frame (as :func:`_soft_and_smooth`, without ``smooth``)."""
    soft = reuse._soft if reuse is not None else None
    if soft is not None and soft.shape == shape and soft is not reuse._smooth:
        _cleared((soft,), reuse.spans, halo, shape)
        return soft
    return np.zeros(shape, np.float32)


def _t_buffer(reuse, written, shape):
    """The transposed smoothed image's buffer of a new frame: the recycled frame's (its own or
    the spare it held), cleared where that frame wrote (its spans) and the new frame will not
    overwrite (``written``: the rectangles (r0, r1, c0, c1) it will write in full, which
    :func:`_blur_t` fills: one rectangle's whole halo, or several rectangles without their
    halos, which stay zero as in :func:`_blur`'s ``smooth``); else a new zero image."""
    buf = old = None
    if reuse is not None:
        if reuse._smooth_t is not None:
            buf, old = reuse._smooth_t, reuse.spans
        elif reuse._smooth_t_spare is not None:
            buf, old = reuse._smooth_t_spare, reuse._spare_spans
        reuse._smooth_t = reuse._smooth_t_spare = reuse._spare_spans = None
    if buf is None or buf.shape != shape or buf.dtype != np.float32:
        return np.zeros(shape, np.float32)
    if old is None:
        buf.fill(0.0)
        return buf
    for r0, r1, c0, c1 in _outside_all(old, written):  # (transposed: columns are rows)
        buf[c0:c1, r0:r1] = 0.0
    return buf


def _outside_all(old, new) -> list[tuple[int, int, int, int]]:
    """The part of the rectangles ``old`` (r0, r1, c0, c1) outside every rectangle ``new``, as
    rectangles (:func:`_outside`, one new rectangle after the other)."""
    pieces = [tuple(int(x) for x in b) for b in old]
    for n in new:
        pieces = [q for p in pieces for q in _outside(p, n)]
    return pieces


def _blur(soft, rects, halo, blur, smooth) -> None:
    """``soft`` blurred into ``smooth`` (cv2.GaussianBlur, zero beyond each halo): one
    rectangle over its whole halo (inexact in its outer ring, which no fit reads: the
    rectangle covers them all), several rectangle by rectangle through a scratch image."""
    import cv2

    k = 2 * int(math.ceil(3 * blur)) + 1
    if len(rects) == 1:
        hr0, hr1, hc0, hc1 = halo[0]
        cv2.GaussianBlur(soft[hr0:hr1, hc0:hc1], (k, k), blur, dst=smooth[hr0:hr1, hc0:hc1],
                         borderType=cv2.BORDER_CONSTANT)  # fmt: skip
        return
    scratch = _scratch(soft.shape)
    for (r0, r1, c0, c1), (hr0, hr1, hc0, hc1) in zip(rects, halo, strict=True):
        # blurred with zeros beyond the halo (as beyond the image): exact inside the rectangle
        tmp = scratch[: hr1 - hr0, : hc1 - hc0]
        cv2.GaussianBlur(soft[hr0:hr1, hc0:hc1], (k, k), blur, dst=tmp,
                         borderType=cv2.BORDER_CONSTANT)  # fmt: skip
        smooth[r0:r1, c0:c1] = tmp[r0 - hr0 : r1 - hr0, c0 - hc0 : c1 - hc0]


def _blur_t(soft, rects, halo, blur, smooth_t, mapping=None) -> None:
    """:func:`_blur` written transposed, straight into ``smooth_t`` (shape (w, h)): the same
    values bit for bit (:func:`granpiv.piv._prep_kernels.gauss7_t`, 7-tap kernels only).
    With ``mapping`` (:func:`_soft_map`), ``soft`` is the grey frame, read as its soft image."""
    import cv2

    from granpiv.piv._prep_kernels import gauss7_t

    kern = cv2.getGaussianKernel(7, blur, cv2.CV_32F).ravel()
    single = len(rects) == 1
    f, inv = mapping if mapping is not None else (0.0, 1.0)
    for (r0, r1, c0, c1), (hr0, hr1, hc0, hc1) in zip(rects, halo, strict=True):
        out = (hr0, hr1, hc0, hc1) if single else (r0, r1, c0, c1)
        gauss7_t(soft, hr0, hr1, hc0, hc1, *out, kern, smooth_t, f, inv)


def _with_spare(frame: PreparedFrame, reuse: PreparedFrame | None) -> PreparedFrame:
    """``frame`` given the transposed-image buffer of the recycled frame ``reuse``."""
    if reuse is not None and reuse is not frame:
        if reuse._smooth_t is not None:
            frame._smooth_t_spare, frame._spare_spans = reuse._smooth_t, reuse.spans
        else:
            frame._smooth_t_spare, frame._spare_spans = reuse._smooth_t_spare, reuse._spare_spans
        reuse._smooth_t = reuse._smooth_t_spare = reuse._spare_spans = None
    return frame

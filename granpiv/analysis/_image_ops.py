"""The image operations of the contact scan and the geometry, without scipy (issue 17).

Each function gives bit for bit what the ``scipy.ndimage`` call it replaced gave (named in
its docstring; the tests compare them on random and edge-case inputs), from OpenCV and NumPy:
importing ``scipy.ndimage`` (and with it ``scipy.special``) cost ~0.1-0.3 s of start-up, held
under the GIL while the PIV threads load their kernels.  Private: called through
:mod:`granpiv.analysis.geometry`.
"""

from __future__ import annotations

import numpy as np

#: at most this many (pixel, pixel) distances at a time in :func:`nearest_pair`
_PAIR_CHUNK = 1 << 20


def _u8(mask) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(mask, dtype=bool)).view(np.uint8)


def label8(mask, stats: bool = False):
    """White 8-connected components numbered 1..n in raster order of their first pixel.

    ``scipy.ndimage.label(mask, structure=np.ones((3, 3)))``: OpenCV's pixel-wise Wu
    (SAUF) labelling numbers components in that order too (its block-wise algorithms, the
    default, do not), with one thread or several.

    Returns
    -------
    labels : ndarray of shape (h, w), int32
    n : int
    stats : ndarray of shape (n + 1, 5), int32 (only with ``stats``)
        OpenCV's left, top, width, height and area of each label (row 0: the background).
    """
    import cv2

    m = _u8(mask)
    if m.size == 0:
        lab = np.zeros(m.shape, np.int32)
        return (lab, 0, np.zeros((1, 5), np.int32)) if stats else (lab, 0)
    if stats:
        n, lab, st, _ = cv2.connectedComponentsWithStatsWithAlgorithm(m, 8, cv2.CV_32S, cv2.CCL_WU)
        return lab, int(n) - 1, st
    n, lab = cv2.connectedComponentsWithAlgorithm(m, 8, cv2.CV_32S, cv2.CCL_WU)
    return lab, int(n) - 1


def box_fraction(mask, size: int) -> np.ndarray:
    """Local white fraction of a binary image in ``size`` x ``size`` boxes (zero outside).

    ``scipy.ndimage.uniform_filter(mask.astype(np.float32), size, mode="constant")``, to
    the bit: scipy filters along the rows' axis, stores ``count / size`` as float32, then
    filters those along the columns' axis, each pass a running sum in float64 divided by
    ``size`` at the end.  For 0/1 input every such sum is exact in float64 (the values are
    float32 multiples of ``2**-24 / size``, at most ``size`` or the width of them), so
    OpenCV's box sums (float64 for float input; windows placed as scipy's, ``size // 2``
    before) round the same.
    """
    import cv2

    m = _u8(mask)
    size = int(size)
    if m.size == 0:
        return np.zeros(m.shape, np.float32)
    box = {"normalize": False, "borderType": cv2.BORDER_CONSTANT}
    count = cv2.boxFilter(m, cv2.CV_32S, (1, size), **box)
    first = (count / size).astype(np.float32)
    total = cv2.boxFilter(first, cv2.CV_64F, (size, 1), **box)
    return np.divide(total, size, out=total).astype(np.float32)


def _edge_pixels(mask: np.ndarray) -> np.ndarray:
    """White pixels with a black 4-neighbour (outside the array counts as black)."""
    p = np.pad(mask, 1)
    inner = p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
    return mask & ~inner


def nearest_pair(a: np.ndarray, b: np.ndarray) -> tuple[int, tuple[int, int], tuple[int, int]]:
    """The closest (white of ``b``, white of ``a``) pair of pixels, as scipy's EDT finds it.

    What ``dist, ind = scipy.ndimage.distance_transform_edt(~a, return_indices=True)``,
    then the first pixel of ``b`` in raster order with the smallest ``dist`` and its ``ind``
    gave: scipy's feature transform (Maurer et al. 2003) passes along the columns, then the
    rows, and on a tie keeps the earlier candidate, so of the pixels of ``a`` equally near it
    returns the one of the smallest column, then of the smallest row.  Only pixels on the
    edge of each mask can be nearest (an inner pixel has a neighbour closer to anything
    outside it), so only those are compared, pairwise, a bounded chunk at a time.

    Returns
    -------
    d2 : int
        Squared distance (px^2) of the pair; -1 when either mask is empty.
    pb, pa : (row, col) of the pixel of ``b`` and of ``a``.
    """
    ac, ar = np.nonzero(_edge_pixels(np.asarray(a, dtype=bool)).T)  # by column, then row
    br, bc = np.nonzero(_edge_pixels(np.asarray(b, dtype=bool)))  # raster order
    if ar.size == 0 or br.size == 0:
        return -1, (), ()
    ar, ac = ar.astype(np.int64), ac.astype(np.int64)
    best, kb, ka = None, -1, -1
    step = max(1, _PAIR_CHUNK // ar.size)
    for s in range(0, br.size, step):
        rb, cb = br[s : s + step, None], bc[s : s + step, None]
        d2 = (rb - ar[None, :]) ** 2 + (cb - ac[None, :]) ** 2
        near = d2.argmin(axis=1)
        dmin = d2[np.arange(near.size), near]
        j = int(dmin.argmin())
        if best is None or dmin[j] < best:
            best, kb, ka = int(dmin[j]), s + j, int(near[j])
    return best, (int(br[kb]), int(bc[kb])), (int(ar[ka]), int(ac[ka]))


def disk(radius: float) -> np.ndarray:
    """Offsets within ``radius`` (px) of the centre, as scipy's EDT measures them: a pixel
    is in when ``sqrt(dy**2 + dx**2) <= radius`` in float64."""
    r = int(np.floor(max(float(radius), 0.0)))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.sqrt((yy * yy + xx * xx).astype(np.float64)) <= radius


def grow(mask, radius: float) -> np.ndarray:
    """Pixels within ``radius`` px of a white pixel of ``mask``.

    ``scipy.ndimage.distance_transform_edt(~mask) <= radius``: a pixel's distance to the
    nearest white pixel is at most ``radius`` exactly when some white pixel lies within the
    :func:`disk` around it (``sqrt`` is monotonic), so a dilation by that disk.  An empty
    mask grows to nothing (scipy's transform of an all-background image is not defined).
    """
    import cv2

    m = _u8(mask)
    if not m.any():
        return np.zeros(m.shape, dtype=bool)
    k = disk(radius).view(np.uint8)
    return cv2.dilate(m, k, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def close_and_fill(mask, structure: np.ndarray) -> np.ndarray:
    """Closing by a symmetric ``structure`` (black outside the image), then the holes
    (background not 4-connected to the border) filled.

    ``scipy.ndimage.binary_fill_holes(scipy.ndimage.binary_closing(mask, structure))``.
    """
    import cv2

    from granpiv.image.morphology import fill_holes

    m = _u8(mask)
    k = np.ascontiguousarray(structure, dtype=bool).view(np.uint8)
    closed = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return fill_holes(closed)

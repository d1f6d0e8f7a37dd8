"""Windows of several separate bodies: fitted body by body, mass-weighted (issue 17).

One displacement cannot match a window that holds several separate bodies moving
differently (gas disks with independent motions, a disk passing a cluster's edge).  A
window's velocity in the kinetic energy ``E_T = sum 1/2 m_w |v_w|^2`` is its momentum over its
mass, i.e. the mean of its bodies' displacements weighted by their white pixels in the
window.  So where the window's fit matches badly (its match residual, the mismatch the fit
leaves per unit of gradient energy, is above :data:`MATCH_GOOD`), every body (8-connected
white component of frame a) with pixels in the window is fitted alone, on its own zone of
pixels (those within :func:`zone_radius` of it and nearer to it than to any other white
pixel), from the best of a few starts (the window's fit, its predictor, its neighbours' good
fits), and the window gets ``sum m_i d_i / sum m_i`` when the bodies match well (their
mass-weighted residual at most :data:`MATCH_GOOD`) and better than its own fit.  A window of
one body moving rigidly (inside a cluster whose disks touch, or a lone disk) matches well and
is left as it was.

The kernels are in :mod:`granpiv.piv._body_kernels`.
"""

from __future__ import annotations

import math
import threading

import numpy as np

#: match residual (px^2; :func:`granpiv.piv._kernels._match_residual`) up to which a window's
#: fit explains its images: a clean rigid match leaves ~1e-3 (95 % of the correct fits of
#: the benchmark's cluster and lone-disk windows below 0.008), a window of two bodies whose
#: displacements differ by 1 px ~0.1 or more (docs/measurements.md, issue 17)
MATCH_GOOD = 0.02

#: a pair's match threshold is at least this many times the median match residual of its
#: windows with mass (:func:`match_good`): sensor noise adds ~2 sigma^2 N / sum|g|^2 to every
#: window's residual, so on noisy frames a correct fit leaves ~10x a clean one's and the
#: fixed :data:`MATCH_GOOD` would call most of them bad (docs/measurements.md, issue 17)
MATCH_NOISE = 8.0

#: the largest threshold :func:`match_good` gives: wrong fits leave 0.14 or more even on
#: clean frames, so a pair whose windows mostly match badly (bodies passing through each
#: other) does not call them good
MATCH_MAX = 0.1


def match_good(q: np.ndarray) -> float:
    """The match residual (px^2) up to which a fit of this pair explains its images:
    :data:`MATCH_GOOD`, or :data:`MATCH_NOISE` times the median residual ``q`` of the pair's
    fitted windows when that is larger (the residual a correct fit leaves at this pair's noise
    level: most windows with mass are rigid matches), at most :data:`MATCH_MAX`.  On clean
    frames the median is 0.001-0.002 and the threshold stays :data:`MATCH_GOOD`."""
    q = q[np.isfinite(q)]
    if q.size == 0:
        return MATCH_GOOD
    # MATCH_NOISE * x is monotone in x, so when more than half the residuals give at most
    # MATCH_GOOD, so does the median (either middle value, or their mean): the threshold is
    # MATCH_GOOD without sorting (the common case on clean frames)
    if np.count_nonzero(np.multiply(q, MATCH_NOISE, dtype=np.float64) <= MATCH_GOOD) > q.size // 2:
        return MATCH_GOOD
    return min(max(MATCH_GOOD, MATCH_NOISE * float(np.median(q))), MATCH_MAX)


def zone_radius(blur: float) -> int:
    """How far (px) a body's zone reaches beyond its white pixels: the blurred edge's
    gradient (3 blur widths and the 2-px derivative stencil's reach) plus half a pixel of
    residual displacement."""
    return int(math.ceil(3.0 * float(blur))) + 1


def body_fit(
    pa, pb, st, r0, c0, mass, idx, fit, good, predictor, margin, q_good=MATCH_GOOD, q_fit=None
):
    """Per-body displacements of the windows with top-left corners (r0, c0), white pixels
    ``mass`` and flat grid indices ``idx`` (each (n,)).

    The starts of a window's bodies: its fit (``fit``: (u, v) fields of the grid, u right,
    v up), its predictor (the same) and the fits of its neighbours that match well
    (``good``); ``q_good``: the pair's match threshold (:func:`match_good`); ``q_fit``: the
    match residuals of the windows' own fits, (n,), if known.  Returns (dr, dc, q), each (n,):
    the windows' mass-weighted displacement of their bodies and its match residual, NaN
    where not measured, and where the result would not be taken (``q`` above ``q_good`` or
    ``q_fit``: such a window is not fitted further once that is certain; see
    :func:`granpiv.piv._body_kernels.body_fit`).
    """
    from granpiv.piv import _body_kernels
    from granpiv.piv.prepare import _fit_reads_transposed

    n = len(r0)
    out = np.full((n, 5), np.nan)
    if n:
        lab = getattr(_LABELS, "buffer", None)
        if lab is None or lab.shape != pa.binary.shape:
            lab = _LABELS.buffer = np.zeros(pa.binary.shape, np.int32)
        window = int(st.window)
        # the images the fine fit read: transposed ones on 8-16 px blocks (a video frame may
        # have only those, and making the row-major image costs a frame's transpose)
        tr = _fit_reads_transposed(st)
        _body_kernels.body_fit(
            np.ascontiguousarray(pa.binary),
            pa.smooth_t if tr else pa.smooth,
            pb.smooth_t if tr else pb.smooth,
            tr,
            lab,
            np.ascontiguousarray(r0, np.int64),
            np.ascontiguousarray(c0, np.int64),
            window,
            np.ascontiguousarray(mass, np.float64),
            np.full(n, np.nan) if q_fit is None else np.ascontiguousarray(q_fit, np.float64),
            (
                np.ascontiguousarray(idx, np.int64),
                int(good.shape[1]),
                *(np.ascontiguousarray(f, np.float64) for f in fit),
                np.ascontiguousarray(good, np.bool_),
                *(np.ascontiguousarray(f, np.float64) for f in predictor),
            ),
            zone_radius(st.blur),
            max(4 * window * window, 2048),
            int(st.n_iter),
            int(margin),
            float(q_good),
            out,
        )
    return out[:, 0], out[:, 1], out[:, 2]


#: this thread's label buffer of :func:`body_fit` (zeros between calls: the kernel clears
#: what it labels): a fresh frame-sized array costs a page fault on every row it labels
#: (~1 ms a pair with a few hundred bodies)
_LABELS = threading.local()

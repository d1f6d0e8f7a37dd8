"""Windows of several separate bodies are measured body by body (granpiv/piv/bodies.py).

Against ground truth: the coverage-weighted mean displacement of each window
(tests.helpers.scenes.window_truth), i.e. its momentum over its mass.

* Two disks in one window moving apart: the single fit matches neither (errors up to ~1.5 px
  here); the per-body result is the mass-weighted mean of the two motions.
* A large body (more white pixels than a small body may have) beside a disk: the large body's
  part of the window is fitted on its own, the disk on its own.
* A lone disk moving unlike all its neighbours (gas) is a measurement: its fit matches, so it
  is kept, not replaced by its neighbours' median.
* A window of one rigidly moving body matches well and is left exactly as it was: a rigid
  translation gives the same field bit for bit with and without the per-body fit.
* The match residual tells the two apart: small for a rigid match, large for two motions.
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.piv import piv_pair
from granpiv.piv.bodies import MATCH_GOOD
from tests.helpers import scenes as S

R = S.RADIUS
#: windows scored: at least this much coverage (px), as in benchmarks/bench_piv.py
MIN_COVERAGE = 10.0
#: the per-body result against the truth (the brief's 0.1 px; the measured worst is ~0.01)
TRUTH_TOL_PX = 0.1


def _scene(centers, disp, shape, extra=None):
    """Coverage frames (8 bits) and truth of disks (and an optional extra coverage image
    ``extra = (a, b, ux, uy)`` added: a large body)."""
    centers = np.asarray(centers, float)
    disp = np.asarray(disp, float)
    a, ux, uy = S.render(centers, R, shape, disp)
    b = S.render(centers + disp, R, shape)
    if extra is not None:
        a, b = np.clip(a + extra[0], 0, 1), np.clip(b + extra[1], 0, 1)
        ux, uy = ux + extra[2], uy + extra[3]
    # the truth's weights: every disk's own coverage (overlapping disks both count: the
    # clipped image would undercount their moving mass)
    cov = S.render(centers, R, shape, np.c_[np.ones(len(centers)), np.zeros(len(centers))])[1]
    if extra is not None:
        cov = cov + extra[0]
    scene = S.Scene(a, b, cov, ux, uy, centers, disp)
    return scene, *(np.round(f * 255).astype(np.uint8) for f in (a, b))


def _errors(field, scene, mask=None):
    tu, tv, cov = S.window_truth(scene, field.x, field.y, 32, return_coverage=True)
    m = cov >= MIN_COVERAGE
    if mask is not None:
        m &= mask
    return np.hypot(field.u - tu, field.v - tv)[m], field.valid[m]


def _holding(field, scene, sel, shape):
    """Windows where the disks ``sel`` cover at least MIN_COVERAGE px."""
    part = S.render(scene.centers[sel], R, shape).astype(np.float64)
    one = S.Scene(part, part, part, part, part, scene.centers[sel], scene.disp[sel])
    return S.window_truth(one, field.x, field.y, 32, return_coverage=True)[2] >= MIN_COVERAGE


def test_two_disks_moving_apart_get_the_mass_weighted_mean():
    scene, a, b = _scene([[100, 100], [123, 102]], [[-2.1, 0.7], [2.4, -1.3]], (200, 200))
    single, _ = _errors(piv_pair(a, b, window=32, step=16, body_fit=False), scene)
    err, valid = _errors(piv_pair(a, b, window=32, step=16), scene)
    assert single.max() > 0.5  # the case is real: one displacement fits neither disk
    assert err.max() < TRUTH_TOL_PX
    assert valid.all()


def test_a_large_body_and_a_disk_are_fitted_apart():
    """A raft of 30 overlapping disks (one connected body of ~7000 white px: larger than a
    small body's 4096 at 32-px windows, so fitted window by window) moving (1.6, -0.8),
    and a disk 4 px above it moving (-2.2, 1.9)."""
    raft = np.array(
        [(60 + 19 * i + 9.5 * (j % 2), 60 + 16.5 * j) for j in range(5) for i in range(6)]
    )
    top = raft[:, 1].max() + R
    disk = np.array([[raft[-3, 0], top + 4 + R]])
    disp = np.vstack([np.tile([1.6, -0.8], (len(raft), 1)), [[-2.2, 1.9]]])
    shape = (220, 240)
    scene, a, b = _scene(np.vstack([raft, disk]), disp, shape)
    off = piv_pair(a, b, window=32, step=16, body_fit=False)
    on = piv_pair(a, b, window=32, step=16)
    both = _holding(on, scene, slice(0, len(raft)), shape)
    both &= _holding(on, scene, slice(len(raft), None), shape)
    assert both.sum() >= 2
    single, _ = _errors(off, scene, both)
    err, valid = _errors(on, scene, both)
    assert single.max() > 0.5
    assert err.max() < TRUTH_TOL_PX
    assert valid.all()
    # and no window got worse
    assert np.max(_errors(on, scene)[0] - _errors(off, scene)[0]) < 1e-6


def test_a_lone_disk_moving_unlike_its_neighbours_is_kept():
    """Disks on a loose lattice drift (1.0, 0.3); the one in the middle moves (-3.1, 2.6)."""
    xs = np.arange(32, 300, 48.0)
    centers = np.array([(x, y) for y in xs for x in xs])
    disp = np.tile([1.0, 0.3], (len(centers), 1))
    mid = 2 * len(xs) + 2  # (128, 128): on the windows' grid
    disp[mid] = (-3.1, 2.6)
    scene, a, b = _scene(centers, disp, (320, 320))
    f = piv_pair(a, b, window=32, step=16)
    err, valid = _errors(f, scene)
    assert err.max() < TRUTH_TOL_PX
    assert valid.all()
    # the windows that hold the odd disk measured its motion
    near = np.hypot(f.x[None, :] - centers[mid, 0], f.y[:, None] - centers[mid, 1]) < 1
    assert near.any() and np.allclose(f.u[near], -3.1, atol=TRUTH_TOL_PX)


def test_a_rigid_translation_is_left_bit_for_bit():
    """Disks that stay inside the frame (none enters or leaves it)."""
    shape = (160, 192)
    pts = S.random_disks(np.random.default_rng(4), 40, shape, R, margin=R + 8)
    a, b = (S.render(pts + d, R, shape) for d in (0.0, np.array([2.7, -1.2])))
    a8, b8 = (np.round(f * 255).astype(np.uint8) for f in (a, b))
    for window, step in ((32, 16), (16, 8)):
        on = piv_pair(a8, b8, window=window, step=step)
        off = piv_pair(a8, b8, window=window, step=step, body_fit=False)
        for name in ("u", "v", "valid", "mass", "weight"):
            assert np.array_equal(getattr(on, name), getattr(off, name), equal_nan=True), name


@pytest.mark.parametrize("two_motions", [False, True])
def test_the_match_residual_tells_one_motion_from_two(two_motions):
    from granpiv.piv import passes
    from granpiv.piv.prepare import frame_level, prepare_frame

    d2 = [2.4, -1.3] if two_motions else [-2.1, 0.7]
    scene, a, b = _scene([[100, 100], [123, 102]], [[-2.1, 0.7], d2], (200, 200))
    st = passes.PIVSettings(window=32, step=16, body_fit=False)
    level = frame_level(a)
    pa, pb = prepare_frame(a, st, None, level), prepare_frame(b, st, None, level, False)
    # the window holding both disks (centres at rows ~99, columns ~100 and ~123), started
    # from the first disk's displacement (dr, dc) = (-0.7, -2.1)
    dr, dc, lam, conv, q = passes._lk(
        pa,
        pb,
        np.array([83]),
        np.array([96]),
        32,
        np.array([-0.7]),
        np.array([-2.1]),
        st.n_iter,
        5,
    )
    assert (q[0] > MATCH_GOOD) == two_motions


@pytest.mark.parametrize("window, step", [(32, 16), (16, 8), (32, 32)])
def test_the_body_pass_reads_transposed_images_as_row_major_ones(window, step, monkeypatch):
    """The body kernels read the images the fine fit read: transposed ones on 8-16 px blocks
    (steps 1, h), row-major ones otherwise (w, 1).  Both give the same numbers bit for bit,
    on a gas of 40 disks with independent motions (many windows of two bodies, several
    starts each)."""
    from granpiv.piv import prepare

    rng = np.random.default_rng(17)
    centers = S.random_disks(rng, 40, (260, 300), R, gap=3.0, margin=14.0)
    disp = rng.uniform(-3.5, 3.5, (len(centers), 2))
    _, a, b = _scene(centers, disp, (260, 300))
    here = piv_pair(a, b, window=window, step=step)
    flipped = not prepare._fit_reads_transposed(type("S", (), {"window": window, "step": step}))
    monkeypatch.setattr(prepare, "_fit_reads_transposed", lambda st: flipped)
    there = piv_pair(a, b, window=window, step=step)
    off = piv_pair(a, b, window=window, step=step, body_fit=False)
    assert not np.array_equal(here.u, off.u, equal_nan=True)  # the body pass changed windows
    np.testing.assert_array_equal(here.u, there.u)
    np.testing.assert_array_equal(here.v, there.v)


def _noisy(frames, sigma, seed=1):
    """8-bit frames with additive Gaussian sensor noise of ``sigma`` (fraction of full
    scale) added to the coverage images."""
    rng = np.random.default_rng(seed)
    return [
        np.round(np.clip(f + rng.normal(0.0, sigma, f.shape), 0, 1) * 255).astype(np.uint8)
        for f in frames
    ]


def _match_residuals(a, b, shift, window):
    """Match residual and displacement error of every window with mass of a pair whose truth
    is one translation ``shift`` (dx, dy), fitted from the truth."""
    from granpiv.piv import passes
    from granpiv.piv.energy import mass_and_weights
    from granpiv.piv.grid import make_grid
    from granpiv.piv.prepare import frame_level, prepare_frame

    st = passes.PIVSettings(window=window, step=window // 2)
    level = frame_level(a)
    pa, pb = prepare_frame(a, st, None, level), prepare_frame(b, st, None, level, False)
    grid = make_grid(a.shape, window, window // 2)
    has = mass_and_weights(pa.binary, grid, pa.integral)[0].ravel() > 0
    r0, c0 = np.repeat(grid.r0, grid.n[1])[has], np.tile(grid.c0, grid.n[0])[has]
    n = r0.size
    dr, dc, _, _, q = passes._lk(
        pa, pb, r0, c0, window, np.full(n, -shift[1]), np.full(n, shift[0]), st.n_iter, 5
    )
    return q, np.hypot(dc - shift[0], -dr - shift[1])


@pytest.mark.parametrize("window", [32, 16])
def test_the_match_threshold_follows_the_noise(window):
    """A rigid translation: every correct fit matches.  On clean frames the pair's threshold
    is MATCH_GOOD itself; with 3x the paper preset's read noise the fixed MATCH_GOOD calls
    many correct fits bad (they would be re-fitted body by body for nothing), the pair's
    threshold (:func:`match_good`, from its own residuals) almost none, and still calls a
    window of two motions under the same noise bad."""
    from granpiv.piv.bodies import match_good

    shift = (2.3, -1.4)
    clean = S.translation_pair(np.random.default_rng(5), (320, 320), shift)
    q, err = _match_residuals(*_noisy(clean, 0.0), shift, window)
    assert match_good(q) == MATCH_GOOD
    q, err = _match_residuals(*_noisy(clean, 0.045), shift, window)
    correct = err < 0.1
    assert correct.mean() > 0.8  # windows at the frame edge see disks enter and leave
    thr = match_good(q)
    fixed_bad, bad = np.mean(q[correct] > MATCH_GOOD), np.mean(q[correct] > thr)
    assert fixed_bad > 0.03  # the case is real
    assert bad < 0.5 * fixed_bad
    assert bad < 0.02
    # two disks moving 4.5 px apart in one window, the same noise
    scene, *_ = _scene([[100, 100], [123, 102]], [[-2.1, 0.7], [2.4, -1.3]], (200, 200))
    a, b = _noisy((scene.a, scene.b), 0.045)
    q2, _ = _match_residuals(a, b, (-2.1, 0.7), 32)
    assert np.nanmax(q2) > thr


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_match_threshold_is_the_median_rule_bit_for_bit(dtype):
    """:func:`match_good` skips the median when most residuals are small; the threshold is
    still the rule's own (MATCH_NOISE times the median, within [MATCH_GOOD, MATCH_MAX]) on
    residuals around the point where the median starts to count, of odd and even counts,
    with NaN and infinities among them."""
    from granpiv.piv.bodies import MATCH_MAX, MATCH_NOISE, match_good

    def rule(q):
        q = q[np.isfinite(q)]
        if q.size == 0:
            return MATCH_GOOD
        return min(max(MATCH_GOOD, MATCH_NOISE * float(np.median(q))), MATCH_MAX)

    edge = MATCH_GOOD / MATCH_NOISE
    near = np.array([np.nextafter(edge, 0), edge, np.nextafter(edge, 1)], dtype)
    rng = np.random.default_rng(3)
    above = 0
    for n in range(1, 40):
        for _ in range(30):
            q = rng.choice(near, n) if rng.random() < 0.5 else rng.uniform(0, 2 * edge, n)
            q = q.astype(dtype)
            q[rng.random(n) < 0.1] = rng.choice([np.nan, np.inf])
            want = rule(q)
            assert match_good(q) == want, q
            above += want > MATCH_GOOD
    assert above > 100  # the median counts in many of the cases


@pytest.mark.parametrize("window, step", [(16, 8), (32, 16)])
def test_a_window_already_rejected_is_not_fitted_further(window, step, monkeypatch):
    """A window takes its bodies' result only when their mass-weighted match residual is
    within the pair's threshold and below its own fit's, so once its small bodies' share of
    that sum passes either bound the large body's part (fitted for that window alone) is not
    fitted: the window's result is NaN instead of a value that would be refused.  Every
    result that would be taken is the same bit for bit (and so is the field), and the rule
    does skip windows here: a raft of overlapping disks (one large body) ringed by 16 disks
    2 px from its edge, each moving at random (many windows hold the raft's edge and a disk
    whose own fit fails)."""
    from granpiv.piv import bodies

    rng = np.random.default_rng(8)
    shape = (240, 280)
    raft = np.array(
        [(70 + 19 * i + 9.5 * (j % 2), 70 + 16.5 * j) for j in range(5) for i in range(6)]
    )
    ring = []
    for angle in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        out = np.array([np.cos(angle), np.sin(angle)])
        t = 0.0
        while np.min(np.hypot(*(raft - raft.mean(0) - t * out).T)) < 2 * R + 2:
            t += 0.5
        ring.append(raft.mean(0) + t * out)
    centers = np.vstack([raft, ring])
    disp = np.vstack([np.tile([1.6, -0.8], (len(raft), 1)), rng.uniform(-4, 4, (16, 2))])
    _, a, b = _scene(centers, disp, shape)
    real = bodies.body_fit
    calls = []

    def both(*args):
        *head, q_good, q_fit = args
        got = np.array(real(*head, q_good, q_fit))
        full = np.array(real(*head, np.inf, None))  # no bound: every unit fitted
        calls.append((got, full, q_good, q_fit))
        return tuple(got)

    monkeypatch.setattr(bodies, "body_fit", both)
    on = piv_pair(a, b, window=window, step=step)
    skipped = 0
    for got, full, q_good, q_fit in calls:
        taken = (full[2] <= q_good) & ~(q_fit <= full[2])
        np.testing.assert_array_equal(got[:, taken], full[:, taken])
        np.testing.assert_array_equal(np.where(np.isnan(got), full, got), full)
        skipped += int(np.sum(np.isnan(got[2]) & np.isfinite(full[2])))
    assert skipped > 0
    # the field is the one from the results with nothing skipped
    monkeypatch.setattr(bodies, "body_fit", lambda *args: real(*args[:-2], np.inf, None))
    full = piv_pair(a, b, window=window, step=step)
    for name in ("u", "v", "valid"):
        np.testing.assert_array_equal(getattr(on, name), getattr(full, name))

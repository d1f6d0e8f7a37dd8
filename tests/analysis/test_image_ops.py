"""The scipy-free image operations of the contact scan give scipy's results to the bit.

Issue 17 took ``scipy.ndimage`` off ``granpiv analyze``'s path; every replacement in
:mod:`granpiv.analysis._image_ops` is compared here with the scipy call it replaced, on random
masks and on the edge cases (empty, all white, white touching the border, components joined
only diagonally, ties), and the geometry built on them with the former scipy implementation.
"""

import numpy as np
import pytest

from granpiv.analysis import _image_ops as ops
from granpiv.analysis import geometry

ndimage = pytest.importorskip("scipy.ndimage")
EIGHT = np.ones((3, 3), dtype=bool)


def _masks(rng, n, max_side=90):
    """``n`` random masks of random shape and density, plus the edge cases."""
    out = [
        np.zeros((7, 9), bool),
        np.ones((7, 9), bool),
        np.ones((1, 1), bool),
        np.zeros((1, 5), bool),
        np.indices((11, 13)).sum(axis=0) % 2 == 0,  # a checkerboard: joined only diagonally
        np.eye(12, dtype=bool)[::-1],  # an anti-diagonal line touching two corners
    ]
    frame = np.zeros((20, 30), bool)
    frame[0, :] = frame[-1, :] = frame[:, 0] = frame[:, -1] = True  # white along the border
    frame[5:9, 5:12] = True
    out.append(frame)
    for _ in range(n):
        h, w = rng.integers(1, max_side, 2)
        out.append(rng.random((h, w)) < rng.uniform(0.02, 0.9))
    return out


def _disk(img, cy, cx, r):
    """Paint the disk of radius ``r`` centred at (row ``cy``, column ``cx``) white."""
    r0, c0 = max(int(cy - r), 0), max(int(cx - r), 0)
    r1, c1 = min(int(cy + r) + 2, img.shape[0]), min(int(cx + r) + 2, img.shape[1])
    if r1 > r0 and c1 > c0:
        yy, xx = np.mgrid[r0:r1, c0:c1]
        img[r0:r1, c0:c1] |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r


def _blobs(rng, shape, n, r_max=6):
    """Random disks (cluster-like frames with touching particles and gas)."""
    img = np.zeros(shape, bool)
    ys, xs, rs = rng.uniform(0, shape[0], n), rng.uniform(0, shape[1], n), rng.uniform(1, r_max, n)
    for cy, cx, r in zip(ys, xs, rs, strict=True):
        _disk(img, cy, cx, r)
    return img


# ------------------------------------------------------------------------- labelling


@pytest.mark.parametrize("threads", [1, 2])
def test_label8_is_scipys_8_connected_labelling_in_the_same_order(rng, threads):
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        masks = _masks(rng, 60) + [_blobs(rng, (600, 700), 900)]  # a large one: OpenCV's
        for m in masks:  # parallel labelling splits it in stripes
            want, n = ndimage.label(m, structure=EIGHT)
            got, k, stats = ops.label8(m, stats=True)
            assert k == n
            assert np.array_equal(got, want)
            assert np.array_equal(stats[1:, 4], np.bincount(want.ravel(), minlength=n + 1)[1:])
            for j, box in enumerate(ndimage.find_objects(want), start=1):
                left, top, width, height = stats[j, :4]
                assert (top, top + height, left, left + width) == (
                    box[0].start,
                    box[0].stop,
                    box[1].start,
                    box[1].stop,
                )
            lab, k = ops.label8(m)
            assert np.array_equal(lab, want) and k == n
    finally:
        cv2.setNumThreads(before)


def test_label8_of_an_empty_image():
    lab, n = ops.label8(np.zeros((0, 4), bool))
    assert n == 0 and lab.shape == (0, 4)


# ------------------------------------------------------------------------- box filter


def test_box_fraction_is_scipys_uniform_filter_to_the_bit(rng):
    sizes = [1, 2, 3, 4, 7, 10, 41, 64, 150]
    for i, m in enumerate(_masks(rng, 60) + [_blobs(rng, (300, 400), 300)]):
        for size in (sizes[i % len(sizes)], int(rng.integers(1, 60))):
            want = ndimage.uniform_filter(m.astype(np.float32), size=size, mode="constant")
            got = ops.box_fraction(m, size)
            assert got.dtype == np.float32
            assert np.array_equal(got, want), (m.shape, size)


def test_box_fraction_thresholds_as_scipys_at_the_thresholds_used():
    """Exactly on a fraction k / size**2 the comparison must fall the same way."""
    m = np.zeros((60, 60), bool)
    m[10:50:2, 5:55] = True
    m[20:40, 20:40] = True
    for size in (5, 9, 21):
        want = ndimage.uniform_filter(m.astype(np.float32), size=size, mode="constant")
        got = ops.box_fraction(m, size)
        for thr in (0.3, 0.5, 12 / size**2, 0.2 + 1e-7):
            assert np.array_equal(got > thr, want > thr)


# ------------------------------------------------------------------------- nearest pair


def _edt_pair(a, b):
    """The former white_gap's core: scipy's EDT of ~a with indices, first nearest b pixel."""
    dist, ind = ndimage.distance_transform_edt(~a, return_indices=True)
    d = np.where(b, dist, np.inf)
    k = int(np.argmin(d))
    rb, cb = np.unravel_index(k, d.shape)
    return d.flat[k], (int(rb), int(cb)), (int(ind[0][rb, cb]), int(ind[1][rb, cb]))


def _check_pair(a, b):
    d2, pb, pa = ops.nearest_pair(a, b)
    dist, wb, wa = _edt_pair(a, b)
    assert np.sqrt(np.float64(d2)) == dist
    assert (pb, pa) == (wb, wa)


def test_nearest_pair_is_the_pair_scipys_edt_finds(rng):
    for m in _masks(rng, 80):
        a = m & (rng.random(m.shape) < rng.uniform(0.05, 1.0))
        b = ~m & (rng.random(m.shape) < rng.uniform(0.001, 0.5))
        if a.any() and b.any():
            _check_pair(a, b)
    a, b = _blobs(rng, (200, 260), 60), _blobs(rng, (200, 260), 60)
    _check_pair(a, b & ~a)


def test_nearest_pair_breaks_ties_as_scipy_smallest_column_then_row(rng):
    """Pixels of ``a`` on a lattice: many equally near ones, scipy keeps a definite one."""
    ties = 0
    for _ in range(400):
        h, w = rng.integers(5, 40, 2)
        s = int(rng.integers(2, 7))
        a = np.zeros((h, w), bool)
        a[rng.integers(0, s) :: s, rng.integers(0, s) :: s] = True
        a &= rng.random((h, w)) < 0.8
        b = np.zeros((h, w), bool)
        b[rng.integers(0, h, 2), rng.integers(0, w, 2)] = True
        b &= ~a
        if not (a.any() and b.any()):
            continue
        _check_pair(a, b)
        d2, (rb, cb), _ = ops.nearest_pair(a, b)
        ar, ac = np.nonzero(a)
        ties += int(np.sum((ar - rb) ** 2 + (ac - cb) ** 2 == d2)) > 1
    assert ties > 50  # the lattice did make ties


def test_nearest_pair_of_masks_touching_side_by_side_and_diagonally():
    a = np.zeros((6, 6), bool)
    b = np.zeros_like(a)
    a[0, 0] = b[1, 1] = True  # diagonal neighbours at the corner
    _check_pair(a, b)
    a[:] = b[:] = False
    a[:, :3] = True
    b[:, 3:] = True  # side by side over the whole height: distance 1
    _check_pair(a, b)
    assert ops.nearest_pair(a, np.zeros_like(b))[0] == -1


def test_nearest_pair_compares_in_bounded_chunks(monkeypatch, rng):
    monkeypatch.setattr(ops, "_PAIR_CHUNK", 7)
    for m in _masks(rng, 20):
        a, b = m, ~m & (rng.random(m.shape) < 0.3)
        if a.any() and b.any():
            _check_pair(a, b)


# ------------------------------------------------------------------------- dilation, closing


def test_grow_is_scipys_distance_threshold(rng):
    radii = [0.0, 0.5, 1.0, np.sqrt(2.0), 2.0, 2.5, 5.0, 8.0, 8.5, 12.0]
    for i, m in enumerate(_masks(rng, 50)):
        if not m.any():
            assert not ops.grow(m, 3.0).any()
            continue
        for r in (radii[i % len(radii)], float(rng.uniform(0, 15))):
            want = ndimage.distance_transform_edt(~m) <= r
            assert np.array_equal(ops.grow(m, r), want), (m.shape, r)


def test_close_and_fill_is_scipys_closing_then_hole_filling(rng):
    for i, m in enumerate(_masks(rng, 60) + [_blobs(rng, (150, 180), 120)]):
        r = 1 + i % 7
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
        disk = xx * xx + yy * yy <= r * r
        want = ndimage.binary_fill_holes(ndimage.binary_closing(m, structure=disk))
        assert np.array_equal(ops.close_and_fill(m, disk), want), (m.shape, r)


def test_close_and_fill_fills_a_ring_and_keeps_an_open_cup():
    m = np.zeros((30, 30), bool)
    m[5:15, 5:15] = True
    m[7:13, 7:13] = False  # a ring: its inside is a hole
    m[18:28, 18:28] = True
    m[18:25, 21:25] = False  # a cup open to the top: not a hole, and wider than the closing
    one = np.ones((3, 3), bool)
    got = ops.close_and_fill(m, one)
    want = ndimage.binary_fill_holes(ndimage.binary_closing(m, structure=one))
    assert np.array_equal(got, want)
    assert got[10, 10] and not got[19, 23]


# ------------------------------------------------------------------------- the geometry


def _regions_scipy(binary, smooth_px, thr):
    """The former ``_cluster_regions`` (scipy): left and right region masks."""
    b = np.asarray(binary, dtype=np.float32)
    dens = ndimage.uniform_filter(b, size=max(3, int(smooth_px)), mode="constant")
    lab, n = ndimage.label(dens > thr, structure=EIGHT)
    mass = ndimage.sum_labels(b, lab, index=np.arange(1, n + 1))
    order = np.argsort(mass)[::-1]
    first, second = order[0] + 1, order[1] + 1
    cols = np.arange(b.shape[1])
    cx = [
        float(ndimage.sum_labels(b * cols[None, :], lab, index=k) / mass[k - 1])
        for k in (first, second)
    ]
    left, right = (first, second) if cx[0] <= cx[1] else (second, first)
    return lab == left, lab == right


def _two_clusters(rng, shape=(160, 300), gas=40):
    """Gas and two clusters of touching disks, apart, at random."""
    img = _blobs(rng, shape, gas, r_max=4)
    for cx in (0.27 * shape[1], 0.73 * shape[1]):
        cy = shape[0] / 2 + rng.uniform(-10, 10)
        for py, px in zip(cy + rng.normal(0, 18, 60), cx + rng.normal(0, 22, 60), strict=True):
            _disk(img, py, px, 4.5)
    return img


def test_cluster_regions_are_the_former_scipy_regions(rng):
    for _ in range(6):
        frame = _two_clusters(rng)
        for smooth in (9, 17, 24):
            want = _regions_scipy(frame, smooth, 0.3)
            got = geometry._cluster_regions(frame, smooth, 0.3, 0.2)
            for ((r0, r1, c0, c1), inside), region in zip(got, want, strict=True):
                full = np.zeros(frame.shape, bool)
                full[r0:r1, c0:c1] = inside
                assert np.array_equal(full, region)


def test_centroid_and_moments_on_crops_are_nonzeros_means(rng):
    for m in _masks(rng, 40):
        box = geometry._bbox(m)
        got = geometry._centroid(m, box, 3, 5)
        if box is None:
            assert np.isnan(got[0])
            continue
        r, c = np.nonzero(m)
        assert got == (float(r.mean()) + 3, float(c.mean()) + 5)
        rr, cc = geometry._nonzero(m[box[0] :, box[2] :], box[0], box[2])
        assert np.array_equal(rr, r) and np.array_equal(cc, c)


def _filled_outline_scipy(mask, radius_px):
    """The former ``filled_outline`` (scipy)."""
    r = max(1, int(np.ceil(radius_px)))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = xx * xx + yy * yy <= r * r
    bb = geometry._bbox(mask)
    pad = r + 2
    r0, c0 = max(bb[0] - pad, 0), max(bb[2] - pad, 0)
    r1, c1 = min(bb[1] + pad + 1, mask.shape[0]), min(bb[3] + pad + 1, mask.shape[1])
    crop = np.pad(mask[r0:r1, c0:c1], pad)
    closed = ndimage.binary_closing(crop, structure=disk)
    out = np.zeros(mask.shape, dtype=bool)
    out[r0:r1, c0:c1] = ndimage.binary_fill_holes(closed)[pad:-pad, pad:-pad]
    return out


def test_cluster_geometry_and_window_labels_are_the_former_scipy_ones(rng):
    for _ in range(5):
        frame = _two_clusters(rng)
        left, right = _regions_scipy(frame, 17, 0.3)
        masks = [frame & left, frame & right]
        outlines = []
        for side, m in zip(("left", "right"), masks, strict=True):
            for radius in (2.0, 4.5):
                want_ol = _filled_outline_scipy(m, radius)
                g, ol = geometry.cluster_geometry(
                    m, side=side, px_per_cm=12.5, fill_radius_px=radius
                )
                assert np.array_equal(ol, want_ol)
                assert np.array_equal(geometry.filled_outline(m, radius), want_ol)
                h = m.shape[0]
                r, c = np.nonzero(want_ol)
                wr, wc = np.nonzero(m)
                assert g.a_cm == 2.0 * float(np.sqrt((c + 0.5).var() + 1.0 / 12.0)) / 12.5
                assert g.b_cm == 2.0 * float(np.sqrt((h - r - 0.5).var() + 1.0 / 12.0)) / 12.5
                assert g.phi0 == float(m.sum() / want_ol.sum())
                assert g.x_cm == float((wc + 0.5).mean()) / 12.5
                assert g.y_cm == float((h - wr - 0.5).mean()) / 12.5
            outlines.append(want_ol)
        x_px, y_px = np.arange(4.0, 300, 8.0), np.arange(4.0, 160, 8.0)
        for margin in (8.0, 12.5):
            got = geometry.window_cluster_labels(outlines, x_px, y_px, margin)
            h, w = outlines[0].shape
            cols = np.clip(np.floor(x_px).astype(int), 0, w - 1)
            rows = np.clip(np.floor(h - y_px).astype(int), 0, h - 1)
            want = np.zeros_like(got)
            for k, ol in enumerate(outlines, start=1):
                sel = (ndimage.distance_transform_edt(~ol) <= margin)[np.ix_(rows, cols)]
                want[sel & (want == 0)] = k
            assert np.array_equal(got, want)


def test_white_gap_is_the_former_edt_gap(rng):
    for _ in range(12):
        frame = _two_clusters(rng)
        left, right = _regions_scipy(frame, 13, 0.3)
        a, b = frame & left, frame & right
        if not (a.any() and b.any()):
            continue
        gap, where = geometry.white_gap(a, b, max_px=400.0)
        dist, (rb, cb), (ra, ca) = _edt_pair(a, b)
        assert gap == float(dist) - 1.0
        assert where == ((ra + rb) / 2.0, (ca + cb) / 2.0)


def test_cluster_regions_rank_by_white_pixels_not_by_area(rng):
    """Three dense regions: the largest in area holds the fewest white pixels."""
    frame = np.zeros((120, 300), bool)
    frame[10:110, 10:110] = rng.random((100, 100)) < 0.45  # large, sparse: ~4500 white
    frame[25:95, 125:195] = True  # smaller, solid: 4900 white
    frame[25:95, 215:285] = True
    want = _regions_scipy(frame, 9, 0.3)
    got = geometry._cluster_regions(frame, 9, 0.3, 0.2)
    assert all(box[2] > 110 for box, _ in got)
    for ((r0, r1, c0, c1), inside), region in zip(got, want, strict=True):
        assert np.array_equal(inside, region[r0:r1, c0:c1]) and region.sum() == inside.sum()


def _tracker_masks_scipy(frame, smooth, thr):
    """The former ContactTracker's first masks: each blob to the region it overlaps most."""
    left, right = _regions_scipy(frame, smooth, thr)
    lab, n = ndimage.label(frame, structure=EIGHT)
    cnt1 = np.bincount(lab[left], minlength=n + 1)
    cnt2 = np.bincount(lab[right], minlength=n + 1)
    comp = np.zeros(n + 1, np.int8)
    comp[(cnt1 > cnt2) & (cnt1 > 0)] = 1
    comp[(cnt2 >= cnt1) & (cnt2 > 0)] = 2
    comp[0] = 0
    return comp[lab] == 1, comp[lab] == 2


def test_tracker_first_masks_are_the_former_scipy_ones_with_clusters_at_the_border(rng):
    """Blobs of the clusters cut by the image's edges, the top-left one labelled first."""
    first_blobs = 0
    for k in range(6):
        frame = _two_clusters(rng, gas=0)
        frame = frame[70:, 55:] if k % 2 else frame[:90, :245]  # clusters cut by the border
        tracker = geometry.ContactTracker(frame, smooth_px=13, density_threshold=0.3)
        want = _tracker_masks_scipy(frame, 13, 0.3)
        for got, w in zip(tracker.masks, want, strict=True):
            assert np.array_equal(got, w)
        lab, _ = ndimage.label(frame, structure=EIGHT)
        first_blobs += lab[want[0] | want[1]].min() == 1
    assert first_blobs >= 2  # the blob labelled first was a cluster's, at the border

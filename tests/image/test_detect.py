"""granpiv.image.detect_disks against ground truth: rendered frames with known centres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.image import detect_disks, match_disks
from granpiv.synth import render_disks
from tests.helpers.disk_scenes import RADIUS_PX, render_scene, touching_chains

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_frames"

# the accuracy targets (issue 14), on paper-realism frames with sensor noise
RECALL_MIN = 0.99
PRECISION_MIN = 0.99
CENTRE_MEDIAN_MAX_PX = 0.1
RADIUS_REL_TOL = 0.03
MATCH_PX = 0.5 * RADIUS_PX  # a detection farther than half a radius is not that disk
# an exactly rendered (ideal) isolated disk: the soft-coverage centroid is exact up to the
# clipping of coverage in [0, 1] and the brightness fit on pixelated edges
IDEAL_ISOLATED_MAX_PX = 0.05
# dim disks: contrast against the plate as a fraction of the others'; their centres are
# measured to ~0.1-0.15 px (half the signal, twice the relative noise)
DIM_CONTRAST = 0.45
DIM_CENTRE_MAX_PX = 0.25


def _score(found, truth_xy):
    ia, ib = match_disks(found.xy_px, truth_xy, MATCH_PX)
    err = np.hypot(*(found.xy_px[ia] - truth_xy[ib]).T)
    return {
        "recall": ia.size / len(truth_xy),
        "precision": ia.size / max(len(found), 1),
        "median": float(np.median(err)),
        "radius_rel": np.abs(found.r_px[ia] / RADIUS_PX - 1.0),
    }


@pytest.mark.parametrize("seed", [0, 1])
def test_touching_clusters_at_phi_07(seed):
    x = touching_chains(seed=seed)
    frame, truth = render_scene(x, realism="paper", seed=seed)
    # the scene is what it claims: along every row the disks touch with no gap in the
    # binary image (the midpoint between row neighbours is as bright as a disk)
    from granpiv.image import binarize

    b = binarize(frame)
    h = frame.shape[0]
    pairs = [(i, i + 1) for i in range(len(x) - 1) if abs(np.hypot(*(x[i + 1] - x[i])) - 2) < 1e-9]
    assert len(pairs) >= 100
    mid = np.array([0.5 * (truth[i] + truth[j]) for i, j in pairs])
    assert b[(h - mid[:, 1]).astype(int), mid[:, 0].astype(int)].mean() > 0.95
    found = detect_disks(frame, radius_px=RADIUS_PX)
    s = _score(found, truth)
    assert s["recall"] >= RECALL_MIN
    assert s["precision"] >= PRECISION_MIN
    assert s["median"] <= CENTRE_MEDIAN_MAX_PX
    assert np.all(s["radius_rel"] <= RADIUS_REL_TOL)


@pytest.mark.parametrize(("seed", "radius"), [(2, 7.0), (3, 13.5)])
def test_touching_clusters_other_scales(seed, radius):
    """Other disk sizes (and seeds) than the scenes the detector was built on; the radius is
    estimated from the frame."""
    frame, truth = render_scene(
        touching_chains(seed=seed), size=(int(36 * radius), int(64 * radius)),
        realism="paper", seed=seed, radius_px=radius,
    )  # fmt: skip
    found = detect_disks(frame)
    assert found.radius_px == pytest.approx(radius, rel=RADIUS_REL_TOL)
    ia, ib = match_disks(found.xy_px, truth, 0.5 * radius)
    err = np.hypot(*(found.xy_px[ia] - truth[ib]).T)
    assert ia.size / len(truth) >= RECALL_MIN and ia.size / len(found) >= PRECISION_MIN
    assert np.median(err) <= CENTRE_MEDIAN_MAX_PX
    assert np.all(np.abs(found.r_px[ia] / radius - 1) <= RADIUS_REL_TOL)


def test_dim_disks_inside_touching_clusters_are_found():
    """Particles of uneven brightness (the paper's partly transparent ice): four disks at 45 %
    of the others' contrast, below Otsu's level, are found and measured."""
    frame, truth = render_scene(touching_chains(seed=7), realism="paper", seed=7)
    h, w = frame.shape
    f = frame.astype(np.float64)
    plate = np.median(f[f < 60])
    rows, cols = np.mgrid[0:h, 0:w]
    dim = [20, 45, 70, 100]
    for j in dim:
        near = np.hypot(cols + 0.5 - truth[j, 0], h - rows - 0.5 - truth[j, 1]) < RADIUS_PX + 2.5
        f[near] = plate + DIM_CONTRAST * (f[near] - plate)
    found = detect_disks(np.clip(np.round(f), 0, 255).astype(np.uint8), radius_px=RADIUS_PX)
    ia, ib = match_disks(found.xy_px, truth, MATCH_PX)
    assert ia.size == len(truth) == len(found)
    k = np.isin(ib, dim)
    assert np.all(np.hypot(*(found.xy_px[ia[k]] - truth[ib[k]]).T) < DIM_CENTRE_MAX_PX)
    assert np.all(np.abs(found.r_px[ia[k]] / RADIUS_PX - 1) <= RADIUS_REL_TOL)


def test_disordered_lattice_and_estimated_radius():
    """Another geometry (a disordered hexagonal lattice of two clusters, φ0 = 0.7) and the
    radius estimated from the frame, not given."""
    from granpiv.md.clusters import two_cluster_collision

    st = two_cluster_collision(60, 0.7, 1e-4, gap=0.3, disorder=0.8, rng=np.random.default_rng(5))
    x = st.positions - st.positions.mean(axis=0)
    frame, truth = render_scene(x, size=(400, 600), realism="paper", seed=11)
    found = detect_disks(frame)
    assert found.radius_estimated
    assert found.radius_px == pytest.approx(RADIUS_PX, rel=RADIUS_REL_TOL)
    s = _score(found, truth)
    assert s["recall"] >= RECALL_MIN and s["precision"] >= PRECISION_MIN
    assert s["median"] <= CENTRE_MEDIAN_MAX_PX
    assert np.all(s["radius_rel"] <= RADIUS_REL_TOL)


@pytest.mark.parametrize("k", [0, 6, 20, 33])
def test_sample_video_frames(k):
    """sample_frames/: 110 disks at φ0 = 0.75, before contact (0, 6) and jammed after (20,
    33: triangles of mutually touching disks, whose gap a lower level would close)."""
    if not (SAMPLE / "truth.h5").exists():
        pytest.skip("sample_frames/ is absent")
    import cv2
    import h5py

    with h5py.File(SAMPLE / "truth.h5", "r") as f:
        truth = f["positions_px"][k]
    frame = cv2.imread(str(SAMPLE / f"frame_{k:06d}.png"), cv2.IMREAD_UNCHANGED)
    s = _score(detect_disks(frame), truth)
    assert s["recall"] >= RECALL_MIN and s["precision"] >= PRECISION_MIN
    assert s["median"] <= CENTRE_MEDIAN_MAX_PX
    assert np.all(s["radius_rel"] <= RADIUS_REL_TOL)


def test_isolated_ideal_disks_are_exact_and_y_is_up():
    rng = np.random.default_rng(3)
    pts = np.array([[40.0, 30.0], [120.0, 150.0], [200.0, 60.0]]) + rng.uniform(0, 1, (3, 2))
    frame = render_disks(pts, 9.3, (180, 240))
    found = detect_disks(frame)
    ia, ib = match_disks(found.xy_px, pts, 3.0)
    assert ia.size == 3 == len(found)
    assert np.max(np.abs(found.xy_px[ia] - pts[ib])) < IDEAL_ISOLATED_MAX_PX
    # y up: the disk drawn at y = 150 px (near the top) is reported near y = 150
    top = int(np.argmax(found.y_px))
    assert found.y_px[top] == pytest.approx(pts[1, 1] + 0.0, abs=0.05)
    assert found.r_px == pytest.approx(np.full(3, 9.3), rel=0.01)


def test_polydisperse_disks_are_found_and_measured():
    """Radii uniform in ±15 % of radius_px: each disk's radius is measured from its own area."""
    rng = np.random.default_rng(8)
    pts, radii = [], []
    while len(pts) < 40:
        p = rng.uniform(20, 380, 2)
        r = rng.uniform(8.5, 11.5)
        if all(np.hypot(*(p - q)) > r + s + 1.0 for q, s in zip(pts, radii, strict=True)):
            pts.append(p)
            radii.append(r)
    frame = np.zeros((400, 400), np.float32)
    for p, r in zip(pts, radii, strict=True):
        frame = np.maximum(frame, render_disks([p], r, (400, 400), realism="ideal"))
    found = detect_disks(frame, radius_px=10.0)
    ia, ib = match_disks(found.xy_px, np.array(pts), 5.0)
    assert ia.size == 40 == len(found)
    assert np.all(np.abs(found.r_px[ia] / np.array(radii)[ib] - 1) < RADIUS_REL_TOL)


def test_noise_only_frame_finds_nothing_and_bad_input_is_refused():
    rng = np.random.default_rng(0)
    noise = (rng.normal(20, 3, (200, 200))).clip(0, 255).astype(np.uint8)
    assert len(detect_disks(noise, radius_px=10)) == 0
    with pytest.raises(InputError):
        detect_disks(np.zeros((10, 10, 3)))
    with pytest.raises(InputError):
        detect_disks(noise, radius_px=-1)
    with pytest.raises(InputError):
        detect_disks(np.zeros((50, 50)))  # nothing to estimate a radius from

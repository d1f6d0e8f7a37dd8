"""What the analysis stages compute from the PIV stream, pinned against hand computations on the
kinematic toy (tests/helpers/toy.py) made lopsided: the right cluster loses its three rear
columns (8 against 5 columns, so the centre of mass moves and mass weights matter) and the
scene is raised off the frame's middle (so y measured from the top differs from y measured
from the bottom).  Every particle keeps the toy's exact kinematics, so the truth is known.

Each check below is one definition of DESIGN sections 2-8 that a plausible one-line slip in
granpiv/analysis/stages/ would break (scripts/mutate.py plants those slips).
"""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

from granpiv.pipeline import analyze_video, load_config
from tests.helpers.toy import ArraySource, make_toy

#: PIV speed accuracy on the toy's pre-contact translation (as tests/analysis/test_pipeline.py)
SPEED_TOL = 0.03
#: fixed binarization level between the toy's background (20) and particle (220) grey levels
LEVEL = 120.5
#: columns of the toy's clusters, and the right cluster's rear columns removed
COLS = 8
DROPPED_COLS = 3
#: the scene is raised by this much (px) above the frame's middle
RAISE_PX = 50.0
#: the binary mask's centroid against the disks' centres: the anti-aliased rim of a disk is
#: thresholded symmetrically, so well under a pixel (the clusters move 5 px per frame)
CENTROID_TOL_PX = 0.5
#: jammed share of a pair before contact: a little mass of the windows straddling a cluster's
#: edge, where the PIV sees particle edges and the plate; well below one 16-px window's share
#: of this toy's mass (~2.5 %), while a cluster wrongly taken for jammed is >= 40 %
PRE_CONTACT_SHARE_MAX = 0.01
#: the analysis starts at this frame (so stage code that forgets the range's start is seen)
FIRST = 2
#: t_jam (either definition) against the toy's truth, in frames (as the pipeline tests: under
#: half a frame, the resolution of a pair time)
T_JAM_TOL_FRAMES = 0.45


def _lopsided():
    toy = make_toy(cols=COLS, front_speed=60.0, n_frames=36)
    from granpiv.synth import render_disks

    n = toy.side.size // 2  # make_toy lists each cluster row by row, COLS particles a row
    column = np.arange(toy.side.size) % n % COLS  # 0 at the facing edge
    keep = ~((toy.side > 0) & (column >= COLS - DROPPED_COLS))
    pos = toy.positions[:, keep] + np.array([0.0, RAISE_PX])
    h, w = toy.frames.shape[1:]
    frames = np.empty_like(toy.frames)
    for k in range(len(frames)):
        frames[k] = np.round(20 + 200 * render_disks(pos[k], toy.radius_px, (h, w)))
    return dataclasses.replace(
        toy, frames=frames, positions=pos, velocities=toy.velocities[:, keep], side=toy.side[keep]
    )


def _config(**over):
    base = {
        "pipeline": {"chunk_pairs": 4},
        "binarize": {"method": "fixed", "threshold": LEVEL},
    }
    base.update(over)
    cfg, _ = load_config(overrides=base)
    return cfg


@pytest.fixture(scope="module")
def lopsided():
    return _lopsided()


@pytest.fixture(scope="module")
def run(lopsided, tmp_path_factory):
    """The lopsided toy analysed from frame FIRST on: (result path, summary)."""
    out = tmp_path_factory.mktemp("lopsided") / "r.h5"
    src = ArraySource(lopsided.frames, lopsided.times, {"px_per_cm": lopsided.px_per_cm})
    summary = analyze_video(src, out=out, config=_config(), frames=(FIRST, len(src)))
    return out, summary


def _group(path, name):
    with h5py.File(path) as f:
        g = f[name]
        return {k: g[k][()] for k in g}, dict(g.attrs)


def test_the_fixture_is_lopsided(lopsided):
    n_left = int(np.sum(lopsided.side < 0))
    n_right = int(np.sum(lopsided.side > 0))
    assert (n_left, n_right) == (7 * COLS, 7 * (COLS - DROPPED_COLS))


def test_centre_of_mass_velocity_weights_each_cluster_by_its_mass(lopsided, run):
    """u_cm = sum(m u) / sum(m) over both clusters before contact: the mean of the two
    clusters' velocities would be 0 here; v0_com is the mean speed relative to it."""
    out, _ = run
    _, jam = _group(out, "jamming")
    k = lopsided.contact_frame - 1  # the last pre-contact frame
    white = lopsided.frames[k] > LEVEL
    mid = lopsided.frames.shape[2] // 2  # the clusters lie on either side of the contact plane
    m_left, m_right = white[:, :mid].sum(), white[:, mid:].sum()
    v0 = 40.0  # the toy's approach speed, cm/s (left moves +x, right -x)
    u_cm = (m_left * v0 - m_right * v0) / (m_left + m_right)
    assert u_cm > 0.15 * v0  # the fixture can tell a mass-weighted mean from a plain one
    assert jam["u_cm"] == pytest.approx(u_cm, abs=SPEED_TOL * v0)
    v0_com = (m_left * abs(v0 - u_cm) + m_right * abs(-v0 - u_cm)) / (m_left + m_right)
    assert jam["v0_com"] == pytest.approx(v0_com, rel=SPEED_TOL)
    assert jam["v0"] == pytest.approx(v0, rel=SPEED_TOL)  # the lab-frame mean speed


def test_contact_point_is_between_the_facing_particles_y_up(lopsided, run):
    out, _ = run
    _, geo = _group(out, "geometry")
    s, r = lopsided.px_per_cm, lopsided.radius_px
    p = lopsided.positions[lopsided.contact_frame]
    x_left_front = p[lopsided.side < 0, 0].max()
    facing = (lopsided.side < 0) & (p[:, 0] > x_left_front - 0.5 * r)
    y = p[facing, 1]
    assert y.min() - r <= geo["y_contact"] * s <= y.max() + r
    # y measured from the top would lie below the frame's middle: the scene is raised above it
    assert y.min() - r > lopsided.frames.shape[1] / 2


def test_cluster_geometry_is_that_of_the_last_frame_before_contact(lopsided, run):
    out, _ = run
    data, _ = _group(out, "geometry")
    s = lopsided.px_per_cm
    p = lopsided.positions[lopsided.contact_frame - 1]
    sides = [v.decode() for v in data["side"]]
    for name, sel in (("left", lopsided.side < 0), ("right", lopsided.side > 0)):
        i = sides.index(name)
        x, y = p[sel].mean(axis=0)
        assert data["x_cm"][i] * s == pytest.approx(x, abs=CENTROID_TOL_PX), name
        assert data["y_cm"][i] * s == pytest.approx(y, abs=CENTROID_TOL_PX), name


def test_every_pair_has_a_jamming_state_none_jammed_before_contact(lopsided, run):
    """The pairs streamed before v0 was known are read back from the file for their state."""
    out, _ = run
    data, _ = _group(out, "jamming")
    share = data["jammed_share"]
    assert np.all(np.isfinite(share))
    # the pairs whose both frames come before the contact: nothing stopped (both clusters
    # approach the centre of mass at about v0_com, twice the jamming threshold)
    before = np.arange(share.size) + FIRST + 1 <= lopsided.contact_frame - 1
    assert before.sum() >= 4 and np.all(share[before] < PRE_CONTACT_SHARE_MAX)
    assert share[-1] > 0.95  # all stopped at the end


def test_sigma_predictions_use_v0_com_and_the_mass_weighted_shape(run):
    """DESIGN section 6: Sigma(t) predicted from v0 relative to the centre of mass, the
    semi-axis a along the collision and phi0, both clusters' averaged by mass."""
    from granpiv.analysis.jamming import sigma_prediction

    out, _ = run
    data, jam = _group(out, "jamming")
    geo, _ = _group(out, "geometry")
    w = geo["mass_px"]
    a, b = np.average(geo["a_cm"], weights=w), np.average(geo["b_cm"], weights=w)
    phi0 = np.average(geo["phi0"], weights=w)
    assert abs(a - b) > 0.05 * a  # the lopsided clusters are not round: a and b differ
    assert (jam["a"], jam["b"], jam["phi0"]) == pytest.approx((a, b, phi0), rel=1e-12)
    for p in jam["density_exponents"]:
        want = sigma_prediction(data["time"], v0=jam["v0_com"], a=a, phi0=phi0, density_exponent=p)
        np.testing.assert_allclose(data[f"prediction_p{p:g}"], want, rtol=1e-12)


def test_velocity_histograms_are_mass_weighted_in_units_of_v0(run):
    """DESIGN section 8 by hand: P(v_x / v0) weights each window by its mass share."""
    out, _ = run
    dist, attrs = _group(out, "distributions")
    _, jam = _group(out, "jamming")
    with h5py.File(out) as f:
        u, v, weight = (f["piv"][k][()] for k in ("u", "v", "weight"))
    assert attrs["v0"] == pytest.approx(jam["v0"], rel=1e-12)
    edges = dist["edges_vx"]
    for row, k in enumerate(dist["pair_index"]):
        for comp, name in ((u[k], "P_vx"), (v[k], "P_vy")):
            vals, w = comp.astype(np.float64).ravel() / attrs["v0"], weight[k].ravel()
            ok = np.isfinite(vals) & (w > 0)
            want, _ = np.histogram(vals[ok], edges, weights=w[ok], density=True)
            np.testing.assert_allclose(dist[name][row], want, rtol=1e-9, atol=1e-12)
    # the fixture tells weighted from unweighted: the windows' weights differ
    k = dist["pair_index"][-1]
    w = weight[k][np.isfinite(u[k])]
    assert w.max() > 1.5 * w.min()


def test_montage_frames_are_the_binarized_frames_of_its_pairs(lopsided, run):
    out, _ = run
    from granpiv.analysis.stages import MontageResult

    with h5py.File(out) as f:
        m = MontageResult.read(f)
    assert len(m.pair_index) > 1
    for img, k in zip(m.frames(), m.pair_index, strict=True):
        np.testing.assert_array_equal(img, lopsided.frames[FIRST + k] > LEVEL)


@pytest.mark.parametrize("definition", ["share", "front"])
def test_t_jam_follows_its_definition_and_the_toys_truth(definition, tmp_path):
    """On the symmetric toy: t_jam is the share's or the fronts' time as configured, and both
    are the truth (the last particle stops as the fronts reach the clusters' rear edges)."""
    toy = make_toy(cols=COLS, front_speed=60.0, n_frames=36)
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    cfg = _config(jamming={"t_jam": definition})
    summary = analyze_video(src, out=tmp_path / "r.h5", config=cfg)
    _, jam = _group(tmp_path / "r.h5", "jamming")
    assert jam["t_jam_definition"] == definition
    assert summary["t_jam"] == jam[f"t_jam_{definition}"]
    dt = toy.times[1] - toy.times[0]
    truth = toy.t_contact + toy.t_jam - summary["t0"]
    assert abs(jam[f"t_jam_{definition}"] - truth) < T_JAM_TOL_FRAMES * dt


#: the clusters' pre-contact velocities (cm/s) for the jamming stage on hand-made fields: the
#: centre of mass moves faster than the clusters approach it (u_cm = 60, v0_com = 40 while the
#: lab-frame mean speed v0 = 60), so the lab-frame v0 and the centre-of-mass v0 differ
MEAN_U = (100.0, 20.0)
#: each cluster's speed towards the other relative to the centre of mass in the "moving" pairs:
#: above velocity_fraction * v0_com (20) and below velocity_fraction * v0 (30)
REL_SPEED = 25.0


def _jamming_stage_on(fields_at):
    """The jamming stage fed one block of hand-made pairs; ``fields_at(t, x, x_contact)``
    gives a pair's u (cm/s, one row of windows) at time t (s from contact)."""
    from types import SimpleNamespace

    from granpiv.analysis.settings import AnalysisSettings
    from granpiv.analysis.stages import ClusterSpeeds, JammingStage, PairBlock, RunContext

    settings = AnalysisSettings.from_config(_config())
    times = np.arange(5) * 0.1  # frames; t0 = 0: pairs at 0.05 .. 0.35 s
    x = np.arange(-10.0, 40.0, 1.0)  # window centres, cm (px_per_cm = 1)
    sums = np.array([[1.0, MEAN_U[0], abs(MEAN_U[0])], [1.0, MEAN_U[1], abs(MEAN_U[1])]])
    speeds = ClusterSpeeds.from_sums(sums)
    assert (speeds.u_cm, speeds.v0_com, speeds.v0) == pytest.approx((60.0, 40.0, 60.0))
    ctx = RunContext(
        source=None, first=0, times=times, t0=0.0, t0_frame=0,
        contact=SimpleNamespace(x_contact_px=0.0), px_per_cm=1.0, settings=settings,
        binarize=None, read_pairs=lambda lo, hi, names: {},
    )  # fmt: skip
    ctx.shared["cluster_speeds"] = speeds
    stage = JammingStage()
    stage.prepare(ctx)
    t = ctx.pair_time
    x_contact = speeds.u_cm * t  # the contact plane moves with the centre of mass
    u = np.stack([fields_at(tk, x, xc)[None, :] for tk, xc in zip(t, x_contact, strict=True)])
    block = PairBlock(0, t, np.zeros(t.size), u, u * 0, np.ones_like(u), x, np.zeros(1))
    stage.add_pairs(block)
    return stage, speeds


def test_jamming_threshold_is_half_of_v0_relative_to_the_moving_centre_of_mass():
    """Both clusters still approach the centre of mass at REL_SPEED: nothing is jammed, on
    either side of the contact plane, which has moved with the centre of mass."""
    u_cm = 60.0
    stage, _ = _jamming_stage_on(
        lambda t, x, xc: np.where(x < xc, u_cm + REL_SPEED, u_cm - REL_SPEED)
    )
    np.testing.assert_array_equal(stage.share, 0.0)
    # and once both move with the centre of mass, everything is jammed
    stage, _ = _jamming_stage_on(lambda t, x, xc: np.full(x.shape, u_cm))
    np.testing.assert_array_equal(stage.share, 1.0)


def test_v0_counts_the_windows_straddling_a_clusters_edge():
    """A cluster's v0 is the mass-weighted mean over all its mass, so the windows whose centre
    lies just outside its outline (within half a window: they hold its edge particles) count.
    Hand-made fields: the left cluster's inner windows move at 10 cm/s, the ring around them
    at 30 cm/s, every window with the same weight."""
    from types import SimpleNamespace

    from granpiv.analysis.settings import AnalysisSettings
    from granpiv.analysis.stages import GeometryStage, PairBlock, RunContext

    settings = AnalysisSettings.from_config(_config(piv={"window": 32, "step": 16}))
    h, w = 64, 128
    left, right = np.zeros((h, w), bool), np.zeros((h, w), bool)
    left[16:48, 16:48] = True
    right[16:48, 100:124] = True
    x = np.arange(8.0, w, 16.0)  # window centres, px = cm (px_per_cm = 1), y up
    y = np.arange(8.0, h, 16.0)[::-1]
    xx, yy = np.meshgrid(x, y)
    inner = (xx > 16) & (xx < 48) & (yy > 16) & (yy < 48)
    ring = ~inner & (xx < 64)
    near_right = xx > 80
    u = np.where(inner, 10.0, np.where(ring, 30.0, np.where(near_right, -10.0, np.nan)))
    weight = np.where(np.isfinite(u), 1.0, 0.0)
    assert inner.sum() == 4 and ring.sum() == 12
    ctx = RunContext(
        source=None, first=0, times=np.array([0.0, 0.1, 0.2]), t0=1.0, t0_frame=3,
        contact=SimpleNamespace(outlines=(left, right)), px_per_cm=1.0, settings=settings,
        binarize=None, read_pairs=lambda lo, hi, names: {},
    )  # fmt: skip
    stage = GeometryStage()
    stage.prepare(ctx)
    u2, w2 = np.stack([u, u]), np.stack([weight, weight])
    stage.add_pairs(PairBlock(0, ctx.pair_time, np.zeros(2), u2, u2 * 0, w2, x, y))
    speeds = ctx.shared["cluster_speeds"]
    assert speeds.v0_each[0] == pytest.approx((4 * 10.0 + 12 * 30.0) / 16)
    assert speeds.v0_each[1] == pytest.approx(10.0)


def test_t_jam_front_is_when_the_longer_clusters_front_reaches_its_rear(lopsided, run):
    """The paper's t_jam: each front reaches its cluster's rear edge; the left cluster is the
    longer one here (8 columns against 5), so its rear edge sets t_jam."""
    out, summary = run
    _, jam = _group(out, "jamming")
    dt = lopsided.times[1] - lopsided.times[0]
    truth = lopsided.t_contact + lopsided.t_jam - summary["t0"]  # the left rear stops last
    assert abs(jam["t_jam_front"] - truth) < T_JAM_TOL_FRAMES * dt

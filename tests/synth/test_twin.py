"""The experiment's twin (granpiv.synth.twin) against the MD run it was filmed from.

A two-cluster collision is simulated by granpiv.md, rendered with the paper's realism
(sensor noise included) at the paper's camera scale, and its twin is built from the video
alone: detected disks, linked velocities, σ from the measured radius, the image bounds as
walls (the truth's box is the image, so the walls agree).  Same engine and model: the twin
differs from the truth only through the measured positions, velocities and radius.
"""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io.base import FrameSource
from granpiv.md import Box, ContactModel, State, Units, simulate
from granpiv.md.clusters import two_cluster_collision
from granpiv.piv.grid import make_grid
from granpiv.synth import Camera, Renderer
from granpiv.synth.twin import (
    Measured,
    TwinRun,
    link_velocities,
    measure_particles,
    run_twin,
    separate_overlaps,
    twin_jamming,
    twin_setup,
    velocities_from_piv,
)

PX_PER_CM = 12.5
FPS = 100.0
V0_CM_S = 50.0
# the target: |E_T/E0 (twin) - E_T/E0 (truth)| up to 2 t_jam after contact
ENERGY_TOL = 0.05
# velocities by linking 4 frames of ~0.05 px centres: ~0.1 cm/s (0.2 % of v0) measured;
# the bound leaves a factor 5
LINK_VELOCITY_TOL = 0.01 * V0_CM_S
# [jamming] defaults of analyze
VELOCITY_FRACTION, JAMMED_FRACTION = 0.5, 0.95
WINDOW_PX, STEP_PX = 16, 8
# particles' own velocities (rms, fraction of v0) in the linking-vs-PIV test
JITTER = 0.1


class _Memory(FrameSource):
    def __init__(self, frames, times):
        self.frames = frames
        self.shape = frames.shape[1:]
        self.dtype = frames.dtype
        self.bit_depth = 8
        self.times = np.asarray(times, dtype=np.float64)
        self.fps = FPS
        self.meta = {}

    def __len__(self):
        return len(self.frames)

    def _read(self, i):
        return self.frames[i]


def _collision(seed, n=40, width=48.0, height=30.0, t_end_s=0.3, jitter=0.0):
    """MD truth, its rendered frames, the first touching frame, camera and units.

    ``jitter``: each particle's velocity gets a random part of this rms (a fraction of v0)
    on top of its cluster's (otherwise the clusters translate rigidly)."""
    units = Units()
    rng = np.random.default_rng(seed)
    st = two_cluster_collision(
        n, 0.7, V0_CM_S / units.c_cm_per_s, gap=4.0, disorder=0.5,
        rng=rng, center=(width / 2, height / 2),
    )  # fmt: skip
    if jitter:
        v = st.velocities + rng.normal(0, jitter * V0_CM_S / units.c_cm_per_s, st.velocities.shape)
        st = State(st.positions, v)
    cam = Camera(width=int(width * 10), height=int(height * 10), px_per_cm=PX_PER_CM, fps=FPS)
    nf = int(round(t_end_s * FPS)) + 1
    traj = simulate(st, box=Box(width, height), model=ContactModel(),
                    snapshot_times=cam.md_snapshot_times(nf, units))  # fmt: skip
    ren = Renderer(cam.shape, cam.radius_px, st.n, realism="paper", seed=seed)
    pos_px = cam.to_px(traj.positions)
    frames = np.stack([cam.to_counts(ren.render(pos_px[k], frame_index=k)) for k in range(nf)])
    gap = np.array([np.min(np.linalg.norm(p[:n, None] - p[None, n:], axis=2)) for p in pos_px])
    k0 = int(np.flatnonzero(gap - 2 * cam.radius_px <= 0.5)[0])
    return {"traj": traj, "frames": frames, "times": np.arange(nf) / FPS, "k0": k0,
            "cam": cam, "units": units, "pos_px": pos_px, "n": n}  # fmt: skip


@pytest.fixture(scope="module")
def collision():
    return _collision(seed=0)


def _truth_run(c, t0):
    u = c["units"]
    tr = c["traj"]
    return TwinRun(time=c["times"] - t0, positions_cm=c["pos_px"] / PX_PER_CM,
                   velocities_cm_s=tr.velocities * u.c_cm_per_s, omega_rad_s=tr.omega,
                   E_T=tr.E_T, E_R=tr.E_R, E0=float(tr.E_T[0]), trajectory=tr,
                   seconds=0.0)  # fmt: skip


def _jamming(run, c, definition="share"):
    grid = make_grid(c["cam"].shape, WINDOW_PX, STEP_PX)
    n = c["n"]
    p = c["pos_px"][0]
    x_contact = 0.5 * (p[:n, 0].max() + p[n:, 0].min()) / PX_PER_CM
    return twin_jamming(run, x_contact_cm=x_contact, velocity_fraction=VELOCITY_FRACTION,
                        jammed_fraction=JAMMED_FRACTION, grid_x_cm=grid.x / PX_PER_CM,
                        grid_y_cm=grid.y / PX_PER_CM, window_cm=WINDOW_PX / PX_PER_CM,
                        definition=definition,
                        radius_cm=c["cam"].radius_px / PX_PER_CM)  # fmt: skip


def _twin_error(c, velocities="link"):
    src = _Memory(c["frames"], c["times"])
    k0 = c["k0"]
    ref = k0 - 2  # the twin CLI's default frame: the latest at least two before t0
    m = measure_particles(src, ref, px_per_cm=PX_PER_CM, last_frame=k0 - 1)
    t0 = c["times"][k0]
    setup = twin_setup(m, t0_s=t0, fps=FPS)
    tw = run_twin(setup, t_end_s=c["times"][-1] - t0)
    truth = _truth_run(c, t0)
    t_jam = _jamming(truth, c).t_jam
    e_truth = truth.E_T[ref:] / truth.E_T[ref]
    win = (tw.time >= 0) & (tw.time <= 2 * t_jam)
    return m, setup, tw, np.max(np.abs(tw.E_T_norm - e_truth)[win]), t_jam


def test_twin_t_jam_by_both_of_analyzes_definitions(collision):
    """t_jam of the twin by the jammed share and by the front reaching the rear edges
    (analyze's [jamming] t_jam = "share" | "front"): each within one frame of the truth's."""
    c = collision
    _, _, tw, _, _ = _twin_error(c)
    truth = _truth_run(c, c["times"][c["k0"]])
    jt, jw = _jamming(truth, c, "front"), _jamming(tw, c, "front")
    assert jw.t_jam == jw.t_jam_front and jw.definition == "front"
    assert _jamming(tw, c).t_jam == jw.t_jam_share
    for a, b in ((jw.t_jam_share, jt.t_jam_share), (jw.t_jam_front, jt.t_jam_front)):
        assert np.isfinite(a) and abs(a - b) <= 1 / FPS
    # the front has swept the clusters before the share of jammed mass reaches 95 %
    assert jw.t_jam_front < jw.t_jam_share
    with pytest.raises(InputError):
        _jamming(tw, c, "half")


def test_twin_follows_the_truth_energy(collision):
    c = collision
    m, setup, tw, err, t_jam = _twin_error(c)
    assert len(m) == 2 * c["n"]
    assert np.isfinite(t_jam) and 2 * t_jam < tw.time[-1]
    assert err < ENERGY_TOL
    # the clock: the twin starts at its frame's time from t0, one sample per frame
    assert tw.time[0] == pytest.approx(c["times"][c["k0"] - 2] - c["times"][c["k0"]])
    assert np.allclose(np.diff(tw.time), 1 / FPS)
    assert tw.E_T_norm[0] == pytest.approx(1.0)
    # sigma is the measured radius (10 px = 0.8 cm) within 1 %
    assert setup.units.sigma_cm == pytest.approx(0.8, rel=0.01)
    # the energy really drops (a twin that never collided would fail above only by luck)
    assert tw.E_T_norm[-1] < 0.2


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_twin_follows_the_truth_energy_other_seeds(seed):
    assert _twin_error(_collision(seed))[3] < ENERGY_TOL


def _velocity_errors(c):
    """|v measured - v true| (cm/s) of each disk of the twin's start frame: linked, and the
    PIV field of the frame's pair at the particle."""
    from granpiv.image import match_disks
    from granpiv.piv import piv_pair

    src = _Memory(c["frames"], c["times"])
    ref = c["k0"] - 2
    m = measure_particles(src, ref, px_per_cm=PX_PER_CM, last_frame=c["k0"] - 1)
    true_v = c["traj"].velocities[ref] * c["units"].c_cm_per_s
    ia, ib = match_disks(np.column_stack([m.x_px, m.y_px]), c["pos_px"][ref], 5.0)
    err_link = np.hypot(m.vx_cm_s[ia] - true_v[ib, 0], m.vy_cm_s[ia] - true_v[ib, 1])
    f = piv_pair(c["frames"][ref], c["frames"][ref + 1], window=WINDOW_PX, step=STEP_PX)
    conv = FPS / PX_PER_CM
    vx, vy = velocities_from_piv(m.x_cm, m.y_cm, f.x / PX_PER_CM, f.y / PX_PER_CM,
                                 f.u * conv, f.v * conv)  # fmt: skip
    err_piv = np.hypot(vx[ia] - true_v[ib, 0], vy[ia] - true_v[ib, 1])
    return err_link, err_piv


def test_linked_and_piv_velocities_of_rigid_clusters(collision):
    """Clusters translating rigidly (the paper's pre-contact state): both ways measure every
    particle's velocity to well under 1 % of v0 (they agree within ~10 % of each other:
    ~0.12 cm/s each at 50 cm/s, docs/twin.md)."""
    err_link, err_piv = _velocity_errors(collision)
    assert np.median(err_link) < LINK_VELOCITY_TOL
    assert np.median(err_piv) < LINK_VELOCITY_TOL


@pytest.mark.slow
def test_linking_resolves_particle_velocities_piv_averages():
    """Particles with their own velocities (rms 10 % of v0 on top of the clusters'): linking
    still measures each one, the PIV field (16 px windows, about a particle) averages
    neighbours and is several times worse."""
    err_link, err_piv = _velocity_errors(_collision(seed=4, t_end_s=0.1, jitter=JITTER))
    assert np.median(err_link) < LINK_VELOCITY_TOL
    assert np.median(err_piv) > 2 * np.median(err_link)


def test_link_velocities_straight_tracks():
    rng = np.random.default_rng(2)
    p0 = rng.uniform(0, 500, (30, 2))
    p0 = p0[np.all(np.linalg.norm(p0[:, None] - p0[None], axis=2) + np.eye(30) * 99 > 25, 1)]
    v = np.clip(rng.normal(0, 300, p0.shape), -350, 350)  # px/s: at most 5 px per frame
    t = np.array([0.0, 0.01, 0.02, 0.03])
    dets = [rng.permutation(p0 + v * tk) for tk in t]
    dets[1] = dets[1][:-2]  # two disks missed in one frame
    pos, vel, n_linked = link_velocities(dets, t, 2, max_step_px=8.0)
    order = np.argsort(pos[:, 0])
    true_pos = p0 + v * t[2]
    j = np.argsort(true_pos[:, 0])
    assert np.allclose(pos[order], true_pos[j], atol=1e-9)
    assert np.allclose(vel[order], v[j], atol=1e-6)
    assert np.all(n_linked >= 2)


def test_separate_overlaps_moves_only_what_overlaps():
    x = np.array([[0.0, 0.0], [1.99, 0.0], [10.0, 0.0], [12.5, 0.0]])
    y, moved = separate_overlaps(x)
    assert np.hypot(*(y[1] - y[0])) >= 2.0
    assert moved == pytest.approx(0.005, rel=1e-3)
    assert np.array_equal(y[2:], x[2:])


def test_setup_refuses_nothing_and_fills_missing_velocities():
    n = 4
    xy = np.array([[50.0, 50], [70, 50], [150, 50], [170, 50]])
    vx = np.array([10.0, np.nan, -10, -10])
    m = Measured(0, 0.0, xy[:, 0], xy[:, 1], np.full(n, 10.0), np.ones(n), vx, np.zeros(n),
                 np.ones(n, int), PX_PER_CM, "link", (100, 220))  # fmt: skip
    s = twin_setup(m, t0_s=0.05, fps=FPS)
    assert s.filled_velocities == 1
    assert np.all(np.isfinite(s.state.velocities))
    assert s.t_start_s == pytest.approx(-0.05)
    with pytest.raises(InputError):
        run_twin(s, t_end_s=-0.1)

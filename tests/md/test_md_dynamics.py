"""Conservation laws, walls, ramps, tilt, oblique friction and determinism of simulate()."""

from __future__ import annotations

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.md import Box, ContactModel, State, contact_time, elastic_energy, simulate
from granpiv.md.clusters import two_cluster_collision

MOMENTUM_TOL = 1e-13  # relative to Σ|p|: round-off only
ANGULAR_MOMENTUM_TOL = 1e-11  # relative to Σ|x||p|
DENSE_ENERGY_TOL = 1e-4  # issue 3: 200-disk elastic cluster collision with walls
SPEED_TOL = 1e-12  # a lone disk between specular walls
RAMP_TOL = 1e-3  # relative speed error after a ramp reflection (O(dt) at the zone edge)
FRICTION_SLACK = 0.02  # the contact normal turns by ~ g t_c during a contact
GRAZING_SLACK = 0.05  # ... and more in a grazing contact


def _cluster_pair(n, v0, gap, seed=3, offset=0.0):
    st = two_cluster_collision(n, 0.71, v0, gap=gap, disorder=0.6, rng=np.random.default_rng(seed))
    x = st.positions.copy()
    x[n:, 1] += offset  # off-axis: the collision makes spin and orbital angular momentum
    return State(x, st.velocities)


def test_free_cluster_collision_conserves_momentum_and_angular_momentum():
    st = _cluster_pair(60, 1e-2, gap=0.5, offset=4.0)
    traj = simulate(st, model=ContactModel(), t_end=3000.0, snapshot_times=np.linspace(0, 3e3, 7))
    assert traj.contacts.max() > 20 and traj.E_R.max() > 0  # friction did act
    p = traj.velocities.sum(axis=1)
    scale = np.abs(traj.velocities).sum(axis=(1, 2)).max()
    assert np.abs(p - p[0]).max() <= MOMENTUM_TOL * scale
    x, v = traj.positions, traj.velocities
    L = np.sum(x[..., 0] * v[..., 1] - x[..., 1] * v[..., 0], axis=1) + 0.5 * traj.omega.sum(1)
    Lscale = np.sum(np.hypot(x[..., 0], x[..., 1]) * np.hypot(v[..., 0], v[..., 1]), axis=1).max()
    assert np.abs(L - L[0]).max() <= ANGULAR_MOMENTUM_TOL * Lscale
    assert traj.E_T[-1] < 0.9 * traj.E_T[0]  # and the collision was inelastic


def test_dense_elastic_cluster_collision_with_walls_conserves_energy():
    st = _cluster_pair(100, 1e-2, gap=1.0)
    x = st.positions - st.positions.min(axis=0) + 6.0
    box = Box(float(x[:, 0].max() + 6.0), float(x[:, 1].max() + 6.0))
    st = State(x, st.velocities)
    model = ContactModel(A=0.0, mu=0.0)
    g = 2e-2
    times = np.linspace(0.0, 1500.0, 31)  # collide, bounce back, meet the walls
    traj = simulate(st, box=box, model=model, t_end=times[-1], dt=contact_time(g) / 300,
                    snapshot_times=times)  # fmt: skip
    assert traj.contacts.max() > 30  # many simultaneous contacts
    hit_walls = (traj.positions[..., 0] < 1.5).any() or (
        traj.positions[..., 0] > box.width - 1.5
    ).any()
    assert hit_walls
    E = traj.E_T + traj.E_R + np.array([elastic_energy(p) for p in traj.positions])
    assert np.abs(E - E[0]).max() / E[0] <= DENSE_ENERGY_TOL


def test_lone_disk_between_walls_keeps_its_speed():
    st = State([[3.0, 4.0]], [[0.31, -0.17]], [0.0])
    box = Box(10.0, 8.0)
    traj = simulate(st, box=box, t_end=500.0, dt=0.05, snapshot_times=np.linspace(0, 500, 51))
    speed = np.hypot(traj.velocities[..., 0], traj.velocities[..., 1])[:, 0]
    np.testing.assert_allclose(speed, speed[0], rtol=SPEED_TOL)
    assert traj.positions[..., 0].min() >= 1 and traj.positions[..., 0].max() <= 9
    assert traj.positions[..., 1].min() >= 1 and traj.positions[..., 1].max() <= 7
    assert len(np.unique(np.sign(traj.velocities[:, 0, 0]))) == 2  # it did bounce


def test_ramp_turns_a_disk_back_before_the_wall_at_the_same_speed():
    v = 0.05
    box = Box(40.0, 10.0, ramp_width=5.0, ramp_accel=1e-3)  # stopping distance v²/2a = 1.25
    st = State([[20.0, 5.0]], [[v, 0.0]])
    traj = simulate(st, box=box, t_end=1400.0, dt=0.01, snapshot_times=np.linspace(0, 1400, 141))
    x = traj.positions[:, 0, 0]
    assert x.max() < box.width - 1 - 5.0 + v**2 / (2e-3) + 0.01  # never reached the wall
    k = np.flatnonzero(traj.velocities[:, 0, 0] < 0)[0] + 10
    assert abs(abs(traj.velocities[k, 0, 0]) - v) / v < RAMP_TOL


def test_tilt_gives_uniform_acceleration():
    g = (2e-5, -1e-5)
    box = Box(1000.0, 1000.0, tilt=g)
    st = State([[500.0, 500.0]], [[1e-3, 2e-3]])
    t = np.linspace(0, 800, 9)
    traj = simulate(st, box=box, t_end=800.0, dt=0.5, snapshot_times=t)
    expect = st.positions[0] + np.outer(t, st.velocities[0]) + 0.5 * np.outer(t**2, g)
    np.testing.assert_allclose(traj.positions[:, 0], expect, rtol=1e-12)


@pytest.mark.parametrize("b", [0.3, 1.0, 1.8])
def test_oblique_collision_friction_impulse_and_spins(b):
    g = 1e-2
    d = np.sqrt(4.0 - b * b)
    st = State([[0.0, 0.0], [d, b]], [[g / 2, 0.0], [-g / 2, 0.0]])
    model = ContactModel(clip_attractive=True)  # F_n ≥ 0: ∫|F_n| dt is the normal impulse
    t_end = 10 * contact_time(g)
    traj = simulate(st, model=model, t_end=t_end, dt=contact_time(g) / 200,
                    snapshot_times=[0.0, t_end])  # fmt: skip
    assert traj.contacts[-1] == 0
    n0 = np.array([d, b]) / 2.0  # from disk 0 to disk 1 at first contact
    t0 = np.array([-n0[1], n0[0]])
    dv = traj.velocities[-1, 0] - traj.velocities[0, 0]  # impulse on disk 0 (m = 1)
    j_n = -dv @ n0
    j_t = abs(dv @ t0)
    assert j_n > 0
    assert j_t <= 0.5 * j_n * (1 + FRICTION_SLACK)
    if b == 1.8:  # grazing: sliding all along, so the Coulomb limit is reached
        assert j_t >= 0.5 * j_n * (1 - GRAZING_SLACK)
    w = traj.omega[-1]
    assert w[0] == w[1]  # equal torques on both disks, exactly
    assert w[0] > 0  # counter-clockwise for a partner hitting from the upper right

    # friction only slows the contact points' relative sliding, never reverses it (beyond
    # the slack of measuring in the frame of the first-contact normal)
    def vt(k):
        v = traj.velocities[k]
        return (v[0] - v[1]) @ t0 + (traj.omega[k, 0] + traj.omega[k, 1])  # u0 - u1 along t0

    assert vt(0) * vt(-1) >= -FRICTION_SLACK * vt(0) ** 2 and abs(vt(-1)) < abs(vt(0))
    # mirrored impact: opposite spins
    st2 = State([[0.0, 0.0], [d, -b]], st.velocities)
    traj2 = simulate(st2, model=model, t_end=t_end, dt=contact_time(g) / 200,
                     snapshot_times=[0.0, t_end])  # fmt: skip
    np.testing.assert_allclose(traj2.omega[-1], -w, rtol=1e-9)


def test_same_input_gives_identical_bytes_whatever_threads_and_snapshots():
    st = _cluster_pair(80, 1e-2, gap=0.2, offset=2.0)
    box = Box(float(st.positions[:, 0].max() + 200), float(st.positions[:, 1].max() + 200))
    x = st.positions + 100.0
    st = State(x, st.velocities)
    kw = dict(box=box, model=ContactModel(), t_end=2000.0, dt=0.3)
    a = simulate(st, snapshot_times=[2000.0], threads=1, **kw)
    b = simulate(st, snapshot_times=[2000.0], threads=1, **kw)
    c = simulate(st, snapshot_times=[2000.0], threads=2, **kw)
    d = simulate(st, snapshot_times=np.linspace(0, 2000.0, 37), threads=2, **kw)
    assert a.contacts[-1] > 0
    for other in (b, c):
        assert a.positions.tobytes() == other.positions.tobytes()
        assert a.velocities.tobytes() == other.velocities.tobytes()
        assert a.omega.tobytes() == other.omega.tobytes()
    assert a.positions[-1].tobytes() == d.positions[-1].tobytes()


def test_snapshots_land_exactly_and_match_a_run_that_ends_there():
    st = _cluster_pair(40, 1e-2, gap=0.2)
    kw = dict(model=ContactModel(), dt=0.3)
    t_s = 1000.1234  # not on the step grid
    a = simulate(st, t_end=1500.0, snapshot_times=[t_s], **kw)
    b = simulate(st, t_end=t_s, snapshot_times=[t_s], **kw)
    assert a.time[0] == t_s
    e = simulate(st, snapshot_times=[t_s], **kw)  # t_end defaults to the last snapshot
    np.testing.assert_array_equal(e.positions[0], b.positions[0])
    np.testing.assert_array_equal(a.positions[0], b.positions[0])
    # and it lies between the grid states around it, consistently with the velocities
    c = simulate(st, t_end=1500.0, snapshot_times=[999.9, 1000.2], **kw)
    moved = a.positions[0] - c.positions[0]
    np.testing.assert_allclose(moved, c.velocities[0] * (t_s - 999.9), rtol=0, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs",
    [dict(t_end=-1.0), dict(t_end=10.0, dt=0.0), dict(t_end=10.0, snapshot_times=[5.0, 1.0]),
     dict(t_end=10.0, snapshot_times=[20.0]), dict(t_end=10.0, threads=0), dict()],
)  # fmt: skip
def test_bad_arguments_raise_input_error(kwargs):
    st = State([[5.0, 5.0]], [[0.1, 0.0]])
    with pytest.raises(InputError):
        simulate(st, **kwargs)


def test_disk_outside_the_box_is_refused():
    with pytest.raises(InputError, match="outside the box"):
        simulate(State([[0.5, 5.0]], [[0.0, 0.0]]), box=Box(10.0, 10.0), t_end=1.0)
    with pytest.raises(InputError, match="NaN"):
        State([[np.nan, 1.0]], [[0.0, 0.0]])

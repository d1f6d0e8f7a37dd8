"""analyze_video on the kinematic toy collision: truth, signs, resume, bad input."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from granpiv.errors import GranpivError, InputError
from granpiv.pipeline import analyze_video, load_config
from tests.helpers.toy import ArraySource, make_toy

# The toy stops particles dead in one frame, a harsher velocity step than any real collision;
# 32-px windows straddling the front blur it, so the energy tolerance is looser than on MD.
TOY_ENERGY_TOL = 0.08
T_JAM_TOL_FRAMES = 2
SPEED_TOL = 0.03


@pytest.fixture(scope="module")
def toy():
    return make_toy(cols=8, front_speed=60.0, n_frames=36, vy_all=8.0)


def _source(toy):
    return ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})


@pytest.fixture(scope="module")
def result(toy, tmp_path_factory):
    out = tmp_path_factory.mktemp("toy") / "toy.h5"
    cfg, _ = load_config(overrides={"pipeline": {"chunk_pairs": 5}})
    summary = analyze_video(_source(toy), out=out, config=cfg)
    return out, summary, cfg


def test_t0_energy_and_t_jam_match_the_toys_truth(toy, result):
    out, summary, _ = result
    dt = toy.times[1] - toy.times[0]
    assert summary["t0"] == pytest.approx(toy.times[toy.contact_frame])
    m = np.pi * toy.radius_px**2
    disp = np.diff(toy.positions, axis=0) / dt / toy.px_per_cm
    e_true = 0.5 * m * np.sum(disp**2, axis=(1, 2))
    with h5py.File(out) as f:
        t = f["energy/time"][:]
        e = f["energy/E_T_norm"][:]
    e_true /= e_true[t < 0][-10:].mean()
    assert np.max(np.abs(e - e_true)) < TOY_ENERGY_TOL
    # the last particle stops at t_contact + t_jam; measured from the contact frame
    t_jam_truth = toy.t_contact + toy.t_jam - summary["t0"]
    assert abs(summary["t_jam"] - t_jam_truth) <= T_JAM_TOL_FRAMES * dt


def test_units_and_signs_cm_s_and_y_up(toy, result):
    out, summary, _ = result
    with h5py.File(out) as f:
        u, v, x = f["piv/u"][0], f["piv/v"][0], f["piv/x"][:]
        assert f["piv/u"].attrs["units"] == "cm/s" and f["piv/x"].attrs["units"] == "cm"
        for name in ("energy", "jamming", "distributions", "geometry", "piv"):
            for key, d in f[name].items():
                assert "units" in d.attrs, f"{name}/{key} has no units"
    ok = np.isfinite(u)
    left = ok & (x[None, :] < np.median(x[np.nonzero(ok)[1]]))
    assert np.median(u[left]) == pytest.approx(40.0, rel=SPEED_TOL)  # left moves right
    assert np.median(u[ok & ~left]) == pytest.approx(-40.0, rel=SPEED_TOL)
    assert np.median(v[ok]) == pytest.approx(8.0, rel=0.1)  # up is positive
    assert summary["v0_cm_s"] == pytest.approx(np.hypot(40.0, 0.0), rel=SPEED_TOL)


def test_distributions_integrate_to_one(result):
    out, _, _ = result
    with h5py.File(out) as f:
        edges = f["distributions/edges_vx"][:]
        for name in ("P_vx", "P_vy"):
            P = f[f"distributions/{name}"][:]
            assert np.allclose(np.sum(P * np.diff(edges), axis=1), 1.0)


class _Kill(Exception):
    pass


def test_interrupted_then_resumed_run_equals_an_uninterrupted_one(toy, result, tmp_path):
    ref, _, cfg = result
    out = tmp_path / "r.h5"
    out.write_bytes(b"an older result that must survive the failed run")

    def stop_half_way(done, total):
        if done >= total // 2:
            raise _Kill

    with pytest.raises(_Kill):
        analyze_video(_source(toy), out=out, config=cfg, progress=stop_half_way)
    assert out.read_bytes().startswith(b"an older result")
    seen = []
    analyze_video(
        _source(toy), out=out, config=cfg, resume=True, progress=lambda d, t: seen.append(d)
    )
    assert seen[0] >= (len(toy.times) - 1) // 2  # it did continue, not restart
    with h5py.File(ref) as a, h5py.File(out) as b:
        names = []
        a.visit(names.append)
        for name in names:
            if isinstance(a[name], h5py.Dataset):
                x, y = a[name][()], b[name][()]
                nan_ok = np.issubdtype(np.asarray(x).dtype, np.floating)
                assert np.array_equal(x, y, equal_nan=nan_ok), name
        for grp in ("energy", "jamming", "decay"):
            for k, v in a[grp].attrs.items():
                x, y = np.asarray(v), np.asarray(b[grp].attrs[k])
                nan_ok = np.issubdtype(x.dtype, np.floating)
                assert np.array_equal(x, y, equal_nan=nan_ok), (grp, k)


def test_resume_refuses_a_partial_from_other_settings(toy, tmp_path):
    out = tmp_path / "r.h5"
    cfg, _ = load_config(overrides={"pipeline": {"chunk_pairs": 5}})
    with pytest.raises(_Kill):
        analyze_video(
            _source(toy),
            out=out,
            config=cfg,
            progress=lambda d, t: (_ for _ in ()).throw(_Kill) if d else None,
        )
    other, _ = load_config(overrides={"jamming": {"velocity_fraction": 0.4}})
    with pytest.raises(InputError, match="cannot resume"):
        analyze_video(_source(toy), out=out, config=other, resume=True)


def test_missing_scale_and_clusters_already_touching_are_clear_errors(toy, tmp_path):
    src = ArraySource(toy.frames, toy.times)
    with pytest.raises(InputError, match="scale is unknown"):
        analyze_video(src, out=tmp_path / "a.h5")
    with pytest.raises(InputError, match="before the collision"):
        analyze_video(_source(toy), out=tmp_path / "a.h5", frames=(toy.contact_frame + 2, 30))
    with pytest.raises(GranpivError, match="never touch"):
        analyze_video(_source(toy), out=tmp_path / "a.h5", frames="0:5")
    assert not (tmp_path / "a.h5").exists()


def test_a_scan_error_after_the_piv_started_leaves_no_file_and_no_thread(toy, tmp_path):
    """The PIV starts before the contact scan (issue 17): when the scan refuses the video,
    its threads are stopped and nothing is written."""
    import threading

    with pytest.raises(GranpivError, match="never touch"):
        analyze_video(_source(toy), out=tmp_path / "a.h5", frames="0:8", jobs=2)
    assert not list(tmp_path.iterdir()) or all(p.name.endswith(".lock") for p in tmp_path.iterdir())
    assert not [t for t in threading.enumerate() if t.name.startswith("granpiv-piv")]


def test_two_worker_processes_give_the_same_result_as_one(toy, result, tmp_path):
    from granpiv.io.cine_writer import write_cine

    _, _, cfg = result
    cine = write_cine(tmp_path / "toy.cine", toy.frames, fps=100.0)
    outs = []
    for jobs in (1, 2):
        outs.append(tmp_path / f"j{jobs}.h5")
        analyze_video(cine, out=outs[-1], config=cfg, jobs=jobs, px_per_cm=toy.px_per_cm)
    with h5py.File(outs[0]) as a, h5py.File(outs[1]) as b:
        for name in ("piv/u", "piv/v", "piv/weight", "energy/E_T_norm", "jamming/jammed_share"):
            assert np.array_equal(a[name][()], b[name][()], equal_nan=True), name


def test_roi_masks_the_frames_before_cluster_finding(toy, tmp_path):
    h, w = toy.frames.shape[1:]
    cfg, _ = load_config(overrides={"roi": {"rectangle": [0, 0, w / 2, h]}})  # left half only
    with pytest.raises(InputError, match="cluster"):
        analyze_video(_source(toy), out=tmp_path / "a.h5", config=cfg)


def test_a_new_runs_result_holds_its_inputs_sha256(toy, tmp_path):
    """The input is hashed while the pairs are stored (issue 17): the finished result holds
    SHA-256 of the file's bytes."""
    import hashlib

    from granpiv.io.cine_writer import write_cine

    video = write_cine(tmp_path / "toy.cine", toy.frames, times=toy.times)
    cfg, _ = load_config(overrides={"pipeline": {"chunk_pairs": 5}})
    out = tmp_path / "toy.h5"
    analyze_video(str(video), out=out, config=cfg, px_per_cm=toy.px_per_cm)
    with h5py.File(out, "r") as f:
        assert f.attrs["input_sha256"] == hashlib.sha256(video.read_bytes()).hexdigest()

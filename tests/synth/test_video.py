"""Camera, ground truth and video files: units, round trips through every format, streaming."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io import open_frames
from granpiv.io.truth import FrameStackSource, read_truth
from granpiv.synth import Camera, Renderer, frame_truth, make_video
from granpiv.synth.video import SyntheticVideo
from tests.helpers.synth import UNITS, straight_line_trajectory

ENERGY_RTOL = 1e-12  # truth energies are the engine's, rescaled: only rounding differs
CENTROID_TOL_PX = 0.05
CINE_TIME_TOL_S = 1e-9  # .cine timestamps are 32.32 fixed point (2**-32 s)


def test_camera_paper_geometry():
    cam = Camera()
    assert cam.shape == (1200, 1200)
    assert cam.radius_px == pytest.approx(10.0)  # σ = 0.8 cm at 12.5 px/cm (issue 4)
    boxed = Camera.centered_on(76.25, 50.0)  # the 61 cm plate is 76.25 σ wide
    centre = boxed.to_px([76.25 / 2, 25.0])
    assert centre == pytest.approx([600.0, 600.0])
    assert boxed.to_px([0.0, 0.0]) == pytest.approx(boxed.origin_px)
    # 50 cm/s is v0/c = 1.6e-4 (DESIGN §5); one frame at 100 fps is 0.01 s = 3750 σ/c
    t = cam.md_snapshot_times(3, UNITS)
    assert np.diff(t) * UNITS.time_s == pytest.approx([0.01, 0.01])
    assert t[1] == pytest.approx(3750.0)


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_to_counts_rounds_and_clips_at_full_scale(bits):
    cam = Camera(bit_depth=bits)
    full = 2**bits - 1
    c = cam.to_counts(np.array([-0.1, 0.0, 0.5, 1.0, 1.7], np.float32))
    assert c.dtype == (np.uint8 if bits == 8 else np.uint16)
    assert list(c) == [0, 0, round(0.5 * full), full, full]


@pytest.mark.parametrize(
    "kw", [{"px_per_cm": 0}, {"width": 0}, {"bit_depth": 7}, {"fps": float("nan")}]
)
def test_bad_camera_raises_input_error(kw):
    with pytest.raises(InputError):
        Camera(**kw)


def test_truth_energies_are_the_engines_in_px_mass_units(small_camera, line_traj):
    tr = frame_truth(line_traj, small_camera, units=UNITS)
    m_px = math.pi * small_camera.radius_px**2
    c2 = UNITS.c_cm_per_s**2
    # E_T = Σ ½ (π r_px²) |v_cm/s|²  and  E_R = Σ ½ (½ m R_cm²) ω_rad/s², both white px (cm/s)²
    np.testing.assert_allclose(tr.E_T, line_traj.E_T * m_px * c2, rtol=ENERGY_RTOL)
    np.testing.assert_allclose(tr.E_R, line_traj.E_R * m_px * c2, rtol=ENERGY_RTOL)
    # velocities in cm/s are the displacement of the px positions per frame, over px_per_cm
    dpos_cm = np.diff(tr.positions_px, axis=0) / small_camera.px_per_cm
    np.testing.assert_allclose(dpos_cm * small_camera.fps, tr.velocities[1:], rtol=1e-9)
    assert np.allclose(tr.positions_cm * small_camera.px_per_cm, tr.positions_px)
    # ω integrates to the orientation
    np.testing.assert_allclose(tr.angle[-1], tr.omega[0] * (tr.time[-1] - tr.time[0]))


def test_truth_positions_are_where_the_disks_are_in_the_frames(tmp_path, small_camera, line_traj):
    tr = frame_truth(line_traj, small_camera, units=UNITS)
    d = tr.positions_px[:, :, None, :] - tr.positions_px[:, None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1]) + 1e9 * np.eye(tr.positions_px.shape[1])
    assert dist.min() > 2 * small_camera.radius_px + 2  # the fixture's disks never touch
    make_video(line_traj, small_camera, tmp_path / "v.h5", units=UNITS)
    h, w = small_camera.shape
    rows, cols = np.mgrid[:h, :w]
    xc, yc = cols + 0.5, h - rows - 0.5
    r = small_camera.radius_px
    with FrameStackSource(tmp_path / "v.h5") as src:
        for k in (0, len(src) - 1):
            img = src.read(k).astype(np.float64)
            for x, y in tr.positions_px[k]:
                near = (xc - x) ** 2 + (yc - y) ** 2 < (r + 1) ** 2
                m = img[near].sum()
                assert abs((img[near] * xc[near]).sum() / m - x) < CENTROID_TOL_PX
                assert abs((img[near] * yc[near]).sum() / m - y) < CENTROID_TOL_PX


def _expected_frames(camera, traj, realism, seed):
    tr = frame_truth(traj, camera, units=UNITS)
    ren = Renderer(camera.shape, camera.radius_px, tr.positions_px.shape[1], realism, seed=seed)
    return [
        camera.to_counts(ren.render(tr.positions_px[k], angles=tr.angle[k], frame_index=k))
        for k in range(len(tr))
    ], tr


@pytest.mark.parametrize(
    "fmt,name,bits",
    [
        ("cine", "v.cine", 8),
        ("cine", "v12.cine", 12),
        ("png", "png_frames", 8),
        ("png", "png16", 16),
        ("tiff", "tif_frames", 8),
        ("hdf5", "v.h5", 12),
    ],
)
def test_writer_reader_round_trip(tmp_path, small_camera, line_traj, fmt, name, bits):
    cam = Camera(**{**small_camera.__dict__, "bit_depth": bits})
    out = tmp_path / name
    res = make_video(
        line_traj, cam, out, fmt=fmt, realism="paper", truth_path=tmp_path / "t.h5",
        units=UNITS, seed=11, chunk=3,
    )  # fmt: skip
    assert res.n_frames == len(line_traj.time) and res.fmt == fmt
    expected, tr = _expected_frames(cam, line_traj, "paper", 11)
    src = open_frames(out)
    with src:
        assert len(src) == len(expected) and src.shape == cam.shape
        assert src.bit_depth == bits
        for k, want in enumerate(expected):
            got = src.read(k)
            assert got.dtype == want.dtype
            assert np.array_equal(got, want), f"frame {k} differs"
        if fmt == "cine":
            np.testing.assert_allclose(src.times - src.times[0], tr.time, atol=CINE_TIME_TOL_S)
        else:
            np.testing.assert_allclose(src.times, tr.time, rtol=1e-12, atol=1e-12)
        if fmt in ("png", "tiff", "hdf5"):
            assert src.meta.get("px_per_cm") == pytest.approx(cam.px_per_cm)
    truth = read_truth(tmp_path / "t.h5")
    for name_ in ("positions_px", "velocities", "omega", "angle", "E_T", "E_R", "time"):
        np.testing.assert_allclose(truth[name_], getattr(tr, name_), rtol=1e-12, atol=0)
    assert truth["attrs"]["mass_px"] == pytest.approx(math.pi * cam.radius_px**2)


def test_chunking_and_snapshot_streaming_do_not_change_the_video(tmp_path, small_camera):
    traj = straight_line_trajectory(small_camera, n_frames=7, seed=2)
    make_video(traj, small_camera, tmp_path / "a.h5", realism="paper", seed=4, chunk=100,
               truth_path=tmp_path / "a.t.h5", units=UNITS)  # fmt: skip
    # one snapshot at a time, as granpiv.md.simulate's on_snapshot callback delivers them
    with SyntheticVideo(small_camera, tmp_path / "b.h5", traj.positions.shape[1],
                        realism="paper", seed=4, chunk=2, truth_path=tmp_path / "b.t.h5",
                        units=UNITS) as video:  # fmt: skip
        for k in range(len(traj.time)):
            snap = type("Snap", (), {})()
            snap.time, snap.positions = traj.time[k], traj.positions[k]
            snap.velocities, snap.omega = traj.velocities[k], traj.omega[k]
            video.add_snapshot(snap)
    with FrameStackSource(tmp_path / "a.h5") as a, FrameStackSource(tmp_path / "b.h5") as b:
        assert np.array_equal(a.read_range(0, len(a)), b.read_range(0, len(b)))
    ta, tb = read_truth(tmp_path / "a.t.h5"), read_truth(tmp_path / "b.t.h5")
    np.testing.assert_allclose(ta["angle"], tb["angle"], rtol=1e-12, atol=1e-15)


def test_snapshots_not_at_the_frame_rate_are_refused(tmp_path, small_camera, line_traj):
    line_traj.time = line_traj.time * 1.5
    with pytest.raises(InputError, match="snapshot_times"):
        make_video(line_traj, small_camera, tmp_path / "v.h5", units=UNITS)
    assert not any(tmp_path.iterdir())


def test_a_failed_run_leaves_no_files(tmp_path, small_camera, line_traj):
    line_traj.positions[5, 0, 0] = np.nan
    for name in ("v.cine", "v.h5", "seq"):
        with pytest.raises(InputError, match="NaN"):
            make_video(line_traj, small_camera, tmp_path / name, truth_path=tmp_path / "t.h5",
                       units=UNITS, chunk=2)  # fmt: skip
    left = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert left == []


def test_existing_image_sequence_is_not_overwritten_silently(tmp_path, small_camera, line_traj):
    make_video(line_traj, small_camera, tmp_path / "seq", units=UNITS)
    with pytest.raises(InputError, match="overwrite"):
        make_video(line_traj, small_camera, tmp_path / "seq", units=UNITS)
    make_video(line_traj, small_camera, tmp_path / "seq", units=UNITS, overwrite=True)


def test_memory_stays_bounded_by_the_chunk_not_the_video(tmp_path, small_camera):
    import tracemalloc

    traj = straight_line_trajectory(small_camera, n_frames=120, seed=1, speed_cm_s=2.0)
    frame_bytes = small_camera.width * small_camera.height * 4  # one float32 render
    make_video(traj, small_camera, tmp_path / "warm.h5", realism="paper", units=UNITS, chunk=4)
    tracemalloc.start()
    try:
        make_video(traj, small_camera, tmp_path / "v.h5", realism="paper", units=UNITS, chunk=4,
                   truth_path=tmp_path / "t.h5")  # fmt: skip
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # a whole video would be 120 frames; the renderer holds a few float32 frames at a time
    assert peak < 16 * frame_bytes


def test_foreign_files_are_refused_with_format_errors(tmp_path, small_camera, line_traj):
    from granpiv.errors import FormatError
    from granpiv.io.truth import is_frame_stack

    make_video(line_traj, small_camera, tmp_path / "v.h5", truth_path=tmp_path / "t.h5",
               units=UNITS)  # fmt: skip
    assert is_frame_stack(tmp_path / "v.h5") and not is_frame_stack(tmp_path / "t.h5")
    with pytest.raises(FormatError, match="not a granpiv HDF5 frame stack"):
        FrameStackSource(tmp_path / "t.h5")
    with pytest.raises(FormatError, match="not a granpiv truth file"):
        read_truth(tmp_path / "v.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(FormatError):
        read_truth(tmp_path / "junk.h5")
    with pytest.raises(FormatError):
        FrameStackSource(tmp_path / "junk.h5")
    with pytest.raises(InputError):
        read_truth(tmp_path / "missing.h5")

"""``granpiv piv VIDEO --out FIELDS``: fields of any video to .h5, .nc and .mat (issue 10)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from granpiv.cli import main

REPO = Path(__file__).resolve().parents[1]
PX_PER_CM = 12.5
#: the fields of `piv` and analyze's /piv come from the same PIV on the same frames with the
#: same level and chunking: equal to float32 rounding
SAME_FIELDS_RTOL = 1e-6
#: analyze's v0 (mass-weighted |u| of the windows labelled as a cluster) against the same mean
#: over every window with mass in the fields: they differ only by windows outside the two
#: clusters' outlines (none in the toy), so a tenth of a percent
V0_RTOL = 0.02
#: the toy's clusters approach at 40 cm/s each; 32-px windows straddling a cluster's edge
#: see both the cluster and the empty plate, but mass-weighting keeps the mean within 5 %
TRUTH_V0_RTOL = 0.05


@pytest.fixture(scope="module")
def toy_video(tmp_path_factory):
    from granpiv.io.cine_writer import write_cine
    from tests.helpers.toy import make_toy

    toy = make_toy(cols=6, front_speed=60.0, n_frames=24)
    d = tmp_path_factory.mktemp("pivcli")
    path = d / "toy.cine"
    write_cine(path, toy.frames, fps=100.0)
    cfg = d / "c.toml"
    cfg.write_text("[pipeline]\nchunk_pairs = 4\njobs = 1\n")
    return toy, path, cfg, d


@pytest.fixture(scope="module")
def analysed(toy_video):
    _, path, cfg, d = toy_video
    out = d / "toy.result.h5"
    args = ["analyze", str(path), "-c", str(cfg), "--px-per-cm", "12.5", "-q"]
    assert main([*args, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def fields(toy_video):
    _, path, cfg, d = toy_video
    out = {}
    for fmt in ("h5", "nc", "mat"):
        out[fmt] = d / f"fields.{fmt}"
        args = ["piv", str(path), "-c", str(cfg), "--px-per-cm", "12.5", "-q"]
        assert main([*args, "--out", str(out[fmt])]) == 0
    return out


def test_h5_fields_are_analyzes_piv_and_give_its_v0(analysed, fields, toy_video):
    toy = toy_video[0]
    with h5py.File(analysed) as a, h5py.File(fields["h5"]) as b:
        for name in ("u", "v", "mass", "valid"):
            np.testing.assert_allclose(
                b["piv"][name][()], a["piv"][name][()], rtol=SAME_FIELDS_RTOL, equal_nan=True
            )
        assert b["piv/u"].attrs["units"] == "cm/s" and b["piv/x"].attrs["units"] == "cm"
        assert b.attrs["input_sha256"] and b.attrs["granpiv_version"]
        t0 = a["energy"].attrs["t0"]
        v0 = a["jamming"].attrs["v0"]
        n_pre = 3  # [geometry] v0_pairs's default: the last pairs before contact
        t = b["piv/time"][:]
        pre = np.flatnonzero(t < t0)[-n_pre:]
        u = b["piv/u"][pre].astype(float)
        w = b["piv/weight"][pre].astype(float)
    ok = np.isfinite(u) & (w > 0)
    v_fields = float(np.sum(w[ok] * np.abs(u[ok])) / np.sum(w[ok]))
    assert v_fields == pytest.approx(v0, rel=V0_RTOL)
    assert v_fields == pytest.approx(np.abs(toy.velocities[0, :, 0]).mean(), rel=TRUTH_V0_RTOL)


def test_netcdf_opens_in_xarray_with_named_dims_and_cm_s(fields):
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(fields["nc"]) as ds, h5py.File(fields["h5"]) as h:
        assert ds["u"].dims == ("time", "y", "x")
        assert ds["u"].attrs["units"] == "cm/s" and ds["x"].attrs["units"] == "cm"
        assert ds["time"].attrs["units"] == "s"
        for name in ("u", "v", "mass", "valid"):
            assert "long_name" in ds[name].attrs
        np.testing.assert_array_equal(ds["u"].values, h["piv/u"][()])
        np.testing.assert_array_equal(ds["valid"].values.astype(bool), h["piv/valid"][()])
        np.testing.assert_allclose(ds["time"].values, h["piv/time"][:])


def test_mat_has_pivlab_style_fields(fields):
    from scipy.io import loadmat

    m = loadmat(fields["mat"])
    with h5py.File(fields["h5"]) as h:
        u, valid = h["piv/u"][()], h["piv/valid"][()]
        x = h["piv/x"][:]
    assert m["x"].shape == u.shape[1:] and m["u"].shape == (u.shape[0], 1)
    np.testing.assert_allclose(m["x"][0], x)
    np.testing.assert_allclose(m["u"][3, 0], u[3], equal_nan=True)
    np.testing.assert_array_equal(m["typevector"][3, 0] == 1, valid[3])
    assert m["time"].shape == (u.shape[0], 1)
    assert str(m["units"]["u"][0, 0][0]) == "cm/s"


def test_analyze_result_piv_group_has_named_dims_in_xarray(analysed):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with xr.open_dataset(analysed, engine="h5netcdf", group="piv") as ds:
        assert ds["u"].dims == ("time", "y", "x")
        assert ds["E_T"].dims == ("time",)
        assert ds.sizes["x"] == ds["x"].size


def test_without_a_scale_fields_are_px_per_s(toy_video, fields, tmp_path):
    _, path, cfg, _ = toy_video
    out = tmp_path / "px.h5"
    assert main(["piv", str(path), "-c", str(cfg), "--out", str(out), "-q"]) == 0
    with h5py.File(out) as a, h5py.File(fields["h5"]) as b:
        assert a["piv/u"].attrs["units"] == "px/s" and a["piv/x"].attrs["units"] == "px"
        assert a.attrs["velocity_units"] == "px/s"
        np.testing.assert_allclose(
            a["piv/u"][()], b["piv/u"][()] * PX_PER_CM, rtol=1e-5, equal_nan=True
        )


def test_frames_range_and_existing_output(toy_video, tmp_path, capsys):
    _, path, cfg, _ = toy_video
    out = tmp_path / "f.nc"
    out.write_bytes(b"keep me")
    assert main(["piv", str(path), "-c", str(cfg), "--out", str(out), "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--overwrite" in err[0]
    assert out.read_bytes() == b"keep me"
    args = ["piv", str(path), "-c", str(cfg), "--out", str(out), "--frames", "2:9", "-q"]
    assert main([*args, "--overwrite"]) == 0
    xr = pytest.importorskip("xarray")
    with xr.open_dataset(out) as ds:
        assert ds.sizes["time"] == 6
        np.testing.assert_allclose(ds["time"].values[0], 0.025)
    bad = tmp_path / "f.csv"
    assert main(["piv", str(path), "--out", str(bad), "-q"]) == 1
    assert ".h5, .nc or .mat" in capsys.readouterr().err


def test_invert_gives_the_same_fields_as_bright_particles(toy_video, tmp_path):
    toy, _, cfg, _ = toy_video
    from granpiv.io.cine_writer import write_cine

    dark = tmp_path / "dark.cine"
    write_cine(dark, 255 - toy.frames[:10], fps=100.0)
    bright = tmp_path / "bright.cine"
    write_cine(bright, toy.frames[:10], fps=100.0)
    outs = []
    for src, extra in ((bright, []), (dark, ["--invert"])):
        outs.append(tmp_path / f"{src.stem}.h5")
        assert main(["piv", str(src), "-c", str(cfg), "--out", str(outs[-1]), "-q", *extra]) == 0
    with h5py.File(outs[0]) as a, h5py.File(outs[1]) as b:
        np.testing.assert_array_equal(a["piv/mass"][()], b["piv/mass"][()])
        np.testing.assert_allclose(a["piv/u"][()], b["piv/u"][()], equal_nan=True)
        assert b.attrs["inverted"]


@pytest.mark.realdata
def test_invert_gives_finite_fields_on_a_dark_on_bright_real_cine(shared_cine, tmp_path):
    """pims_cine_781.cine: dark grains on a bright plate, which analyze refuses."""
    path = shared_cine / "pims_cine_781.cine"
    if not path.exists():
        pytest.skip("pims_cine_781.cine is absent")
    shares = {}
    for flag in ("--invert", None):
        out = tmp_path / f"f{bool(flag)}.h5"
        args = ["piv", str(path), "--out", str(out), "-q", "--jobs", "1"]
        assert main(args + ([flag] if flag else [])) == 0
        with h5py.File(out) as f:
            u, v, mass = f["piv/u"][()], f["piv/v"][()], f["piv/mass"][()]
            valid = f["piv/valid"][()]
            shares[flag] = float(mass.sum() / (mass.size * 16 * 16))
            if flag:
                has = mass > 0
                assert has.any() and np.isfinite(u[has]).mean() > 0.9
                # most windows holding grains pass validation (86 % measured)
                assert np.isfinite(v[valid]).all() and valid[has].mean() > 0.5
    # inverted, the grains are the white mass, a minority of the frame; not inverted, the
    # bright plate is
    assert shares["--invert"] < 0.5 < shares[None]

"""granpiv.analysis.results.read_result: a written result reads back as exactly what the
stages concluded; results of older versions (attributes added since) read as before."""

from __future__ import annotations

import dataclasses
import shutil

import h5py
import numpy as np
import pytest

from granpiv.analysis.results import STAGE_RESULTS, read_result, summary
from granpiv.analysis.stages import StageResult
from granpiv.pipeline import analyze_video, load_config
from tests.helpers.toy import ArraySource, make_toy


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The toy analysed; ``(result path, {group: the StageResult the stage concluded},
    analyze_video's summary)``."""
    toy = make_toy(cols=6, front_speed=60.0, n_frames=24, vy_all=8.0)
    out = tmp_path_factory.mktemp("read") / "r.h5"
    concluded = {}
    original = StageResult.write

    def keep(self, writer):
        concluded[self.GROUP] = self
        original(self, writer)

    cfg, _ = load_config(overrides={"pipeline": {"chunk_pairs": 5}})
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(StageResult, "write", keep)
        s = analyze_video(src, out=out, config=cfg)
    return out, concluded, s


def _same(read, wrote, where):
    """Equal as stored: tuples come back as arrays, NaN equals NaN, strings as str."""
    if isinstance(wrote, dict):
        assert {f"{k:g}" for k in read} == {f"{k:g}" for k in wrote}, where
        by = {f"{k:g}": v for k, v in read.items()}
        for k, v in wrote.items():
            _same(by[f"{k:g}"], v, f"{where}[{k:g}]")
    elif isinstance(wrote, str):
        assert read == wrote, where
    elif wrote is None:
        assert read == "none", where  # the writer stores None as "none"
    else:
        a, b = np.asarray(read), np.asarray(wrote)
        assert a.shape == b.shape, where
        if b.dtype.kind in "fc":
            np.testing.assert_array_equal(a, b, err_msg=where)  # NaN == NaN here
        else:
            assert np.array_equal(a, b), where


def test_every_stage_result_reads_back_as_concluded(run):
    out, concluded, _ = run
    res = read_result(out)
    assert set(concluded) == {cls.GROUP for cls in STAGE_RESULTS.values()}
    for name, cls in STAGE_RESULTS.items():
        got = getattr(res, name)
        assert type(got) is cls
        for f in dataclasses.fields(cls):
            _same(getattr(got, f.name), getattr(concluded[cls.GROUP], f.name), f"{name}.{f.name}")


def test_the_rest_of_the_file_reads_back_and_the_summary_is_analyzes(run):
    out, concluded, s = run
    res = read_result(out)
    with h5py.File(out) as f:
        np.testing.assert_array_equal(res.piv.E_T, f["piv/E_T"][:])
        idx = concluded["montage"].pair_index
        np.testing.assert_array_equal(res.montage_u, f["piv/u"][:][idx])
        assert res.frames.height == f["frames"].attrs["height"]
        assert res.run.frame_range == tuple(int(v) for v in f.attrs["frame_range"])
    assert res.piv.n_pairs == len(concluded["energy"].time)
    assert res.config["pipeline"]["chunk_pairs"] == 5  # the effective settings
    assert res.px_per_cm > 0 and res.run.warnings == s["warnings"]
    assert summary(res) == summary(out) == s  # one summary, whatever it is given


def test_fields_are_read_only_when_asked_and_in_the_order_asked(run):
    """A summary reads no PIV field (the montage's fields are read on first use); pairs
    come back in the order asked, repeats included."""
    from granpiv.io.results import open_result, read_piv_fields

    out, _, _ = run
    res = read_result(out)
    summary(res)
    assert "_montage_fields" not in res.__dict__
    assert res.montage_v.shape == (len(res.montage.pair_index), res.piv.y.size, res.piv.x.size)
    with open_result(out) as f, h5py.File(out) as raw:
        n = raw["piv/u"].shape[0]
        order = [n - 1, 0, n - 1, n // 2]
        got = read_piv_fields(f, order, ("u", "weight"))
        for k in ("u", "weight"):
            np.testing.assert_array_equal(got[k], np.stack([raw["piv"][k][i] for i in order]))
        assert read_piv_fields(f, [], ("v",))["v"].shape == (0, *raw["piv/v"].shape[1:])


def test_a_result_of_an_older_version_reads_as_before(run, tmp_path):
    """Results written before 2026-12-20 lack t_jam_definition, t_jam_share, t_jam_front
    (their t_jam is the share's crossing); before issue 10, the root's warnings."""
    out, concluded, s = run
    old = tmp_path / "old.h5"
    shutil.copy(out, old)
    with h5py.File(old, "r+") as f:
        for key in ("t_jam_definition", "t_jam_share", "t_jam_front"):
            del f["jamming"].attrs[key]
        del f.attrs["warnings"]
        del f.attrs["config_effective"]
    res = read_result(old)
    jm = concluded["jamming"]
    assert res.jamming.t_jam_definition == "share"
    assert res.jamming.t_jam_share == jm.t_jam
    assert res.jamming.t_jam_front is None  # not recorded (figures.measures computes it)
    assert res.run.warnings == [] and res.config is None
    old_s = summary(res)
    assert old_s["t_jam_front"] is None and old_s["t_jam_definition"] == "share"
    assert {k: v for k, v in old_s.items() if k not in ("t_jam_front", "warnings")} == {
        k: v for k, v in s.items() if k not in ("t_jam_front", "warnings")
    }


def test_a_missing_required_attribute_is_an_error(run, tmp_path):
    out, _, _ = run
    bad = tmp_path / "bad.h5"
    shutil.copy(out, bad)
    with h5py.File(bad, "r+") as f:
        del f["energy"].attrs["E0"]
    with pytest.raises(KeyError):
        read_result(bad)

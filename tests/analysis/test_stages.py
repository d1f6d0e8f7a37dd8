"""Analysis stages: a toy stage registered in one line runs on the PIV stream; results read
themselves back; a resumed run feeds every stage every pair once."""

from __future__ import annotations

from dataclasses import dataclass

import h5py
import numpy as np
import pytest

from granpiv.analysis import stages
from granpiv.analysis.stages import (
    EnergyResult,
    JammingResult,
    MontageResult,
    PairStage,
    StageResult,
    attribute,
    dataset,
)
from granpiv.pipeline import analyze_video, load_config
from tests.helpers.toy import ArraySource, make_toy


# ---- the worked example of docs/architecture.md ("Adding a stage"), as a test
@dataclass
class MassResult(StageResult):
    """``/mass``: the white mass the PIV saw in each pair."""

    GROUP = "mass"

    time: np.ndarray = dataset("s")
    mass: np.ndarray = dataset("white px")
    pairs_seen: int = attribute()


class MassStage(PairStage):
    """Sums each pair's window weights as the PIV streams."""

    name = "mass"

    def prepare(self, context) -> None:
        super().prepare(context)
        self.mass = np.full(context.n_pairs, np.nan)
        self.seen = 0

    def add_pairs(self, block) -> None:
        self.mass[block.start : block.stop] = block.weight.sum(axis=(1, 2), dtype=np.float64)
        self.seen += block.stop - block.start

    def conclude(self) -> MassResult:
        return MassResult(time=self.ctx.t, mass=self.mass, pairs_seen=self.seen)


@pytest.fixture(scope="module")
def toy():
    return make_toy(cols=6, front_speed=60.0, n_frames=24, vy_all=8.0)


def _run(toy, out, **kw):
    cfg, _ = load_config(overrides={"pipeline": {"chunk_pairs": 5}})
    src = ArraySource(toy.frames, toy.times, {"px_per_cm": toy.px_per_cm})
    return analyze_video(src, out=out, config=cfg, **kw)


def test_a_registered_toy_stage_runs_and_writes_its_group(toy, tmp_path, monkeypatch):
    monkeypatch.setattr(stages, "STAGES", [*stages.STAGES, MassStage])  # the one line
    out = tmp_path / "r.h5"
    _run(toy, out)
    with h5py.File(out) as f:
        res = MassResult.read(f)
        weight = f["piv/weight"][:]
        assert f["mass/mass"].attrs["units"] == "white px"
        energy = EnergyResult.read(f)
    m = weight.shape[0]
    assert res.pairs_seen == m == len(toy.frames) - 1
    np.testing.assert_array_equal(res.mass, weight.sum(axis=(1, 2), dtype=np.float64))
    np.testing.assert_array_equal(res.time, energy.time)  # both from t0


def test_results_read_themselves_back_as_written(toy, tmp_path):
    out = tmp_path / "r.h5"
    summary = _run(toy, out)
    with h5py.File(out) as f:
        e, j, mon = EnergyResult.read(f), JammingResult.read(f), MontageResult.read(f)
        assert e.t0 == pytest.approx(f["energy"].attrs["t0"])
        np.testing.assert_array_equal(j.jammed_share, f["jamming/jammed_share"][:])
        assert set(j.predictions) == {1.0, 1.5}
    assert j.t_jam == pytest.approx(summary["t_jam"])
    frames = mon.frames()
    assert frames.shape == (len(mon.pair_index), mon.height, mon.width) and frames.any()


def test_a_resumed_run_feeds_every_stage_every_pair_once(toy, tmp_path, monkeypatch):
    """Kill after the PIV's first block; the resumed run replays it to the stages."""
    from granpiv.io import results

    monkeypatch.setattr(stages, "STAGES", [*stages.STAGES, MassStage])
    whole = tmp_path / "whole.h5"
    _run(toy, whole)

    class Killed(Exception):
        pass

    original = results.ResultWriter.append_pairs
    calls = {"n": 0}

    def append_then_die(self, arrays):
        original(self, arrays)
        calls["n"] += 1
        if calls["n"] == 2:
            raise Killed

    out = tmp_path / "r.h5"
    monkeypatch.setattr(results.ResultWriter, "append_pairs", append_then_die)
    with pytest.raises(Killed):
        _run(toy, out)
    monkeypatch.setattr(results.ResultWriter, "append_pairs", original)
    _run(toy, out, resume=True)
    with h5py.File(out) as f, h5py.File(whole) as g:
        assert f["mass"].attrs["pairs_seen"] == g["mass"].attrs["pairs_seen"]
        for name in ("mass/mass", "jamming/jammed_share", "energy/E_T_norm"):
            np.testing.assert_array_equal(f[name][:], g[name][:], err_msg=name)

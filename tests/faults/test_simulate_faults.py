"""``granpiv simulate``: limits refused before any work, outputs never replaced, a kill leaves
no broken video (issue "Nothing lost": the simulate points, found untested by the audit)."""

from __future__ import annotations

import signal

import pytest

from tests.test_simulate_video_cli import CONFIG as VIDEO_CONFIG  # a small filmed run
from tests.test_simulate_video_cli import DURATION_S

from ._helpers import assert_unchanged, one_line, run, snapshot, start, stop, wait_for


def _config(tmp_path, t_end=0.02, **replace):
    text = VIDEO_CONFIG.replace(f"t_end = {DURATION_S}", f"t_end = {t_end}")
    assert f"t_end = {t_end}" in text
    for old, new in replace.items():
        text = text.replace(old, new)
    (tmp_path / "run.toml").write_text(text)
    return "run.toml"


@pytest.mark.parametrize(
    "replace, match",
    [
        ({"[run]": "[run]\ndt = 50.0"}, "stability limit"),
        ({"n = 12": "n = 100000000"}, "of memory"),
        ({"snapshots = 3": "snapshots = 100000000"}, "on disk"),
    ],
    ids=["dt-above-stability", "particles-vs-memory", "snapshots-vs-disk"],
)
def test_limits_are_refused_before_any_work_with_an_estimate(tmp_path, replace, match):
    cfg = _config(tmp_path, **replace)
    before = snapshot(tmp_path)
    one_line(run(["simulate", cfg, "--out", "t.h5"], cwd=tmp_path), match=match)
    assert_unchanged(before)
    assert not (tmp_path / "t.h5").exists()


def test_unsafe_dt_is_accepted_only_with_the_flag(tmp_path):
    cfg = _config(tmp_path, t_end=0.001, **{"[run]": "[run]\ndt = 2e-5"})
    one_line(run(["simulate", cfg, "--out", "t.h5"], cwd=tmp_path), match="--unsafe-dt")
    res = run(["simulate", cfg, "--out", "t.h5", "--unsafe-dt", "-q"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("existing", ["v.truth.h5", "mine.truth.h5", "v.cine", "t.h5"])
def test_no_existing_output_is_replaced_without_overwrite(tmp_path, existing):
    """The trajectory, the video, --truth and the default truth name (VIDEO stem .truth.h5)."""
    cfg = _config(tmp_path)
    (tmp_path / existing).write_bytes(b"an earlier run, to keep")
    before = snapshot(tmp_path)
    args = ["simulate", cfg, "--out", "t.h5", "--video", "v.cine"]
    if existing == "mine.truth.h5":
        args += ["--truth", "mine.truth.h5"]
    one_line(run(args, cwd=tmp_path), match="--overwrite")
    assert_unchanged(before)


@pytest.mark.slow
def test_a_killed_filming_leaves_the_old_video_and_no_broken_file(tmp_path):
    cfg = _config(tmp_path, t_end=0.5)
    for name in ("v.cine", "v.truth.h5", "t.h5"):
        (tmp_path / name).write_bytes(b"an earlier run, to keep")
    before = snapshot(tmp_path)
    args = ["simulate", cfg, "--out", "t.h5", "--video", "v.cine", "--overwrite"]
    p = start(args, cwd=tmp_path)
    wait_for(lambda: any(tmp_path.glob(".v.cine.*.tmp.cine")), proc=p)
    stop(p, signal.SIGKILL)
    assert_unchanged(before)  # the old files, whole, at the final paths
    from granpiv.io.safe import remove_stale_temps  # what the next run does first

    assert remove_stale_temps(tmp_path / "v.cine")
    assert not any(tmp_path.glob(".v.cine.*.tmp.cine"))
    assert (tmp_path / "v.cine").read_bytes() == b"an earlier run, to keep"

"""Outputs: never destroyed, never half-written (issue "Nothing lost", first section)."""

from __future__ import annotations

import os
import shutil
import signal

import numpy as np
import pytest

from ._helpers import (
    FRAMES,
    SAMPLE,
    assert_unchanged,
    one_line,
    piv_arrays,
    run,
    snapshot,
    start,
    stop,
    wait_for,
)


def _analyze(src, out, *extra):
    return ["analyze", src, "-c", "fast.toml", "--frames", FRAMES, "--out", out, *extra]


def test_the_input_video_is_never_the_output(tmp_path, fast):
    video = tmp_path / "in.cine"
    from granpiv.io import open_frames, write_cine

    with open_frames(SAMPLE) as src:
        write_cine(video, src.read_range(0, 6), fps=100.0)
    before = snapshot(tmp_path)
    one_line(run(["analyze", video, "--out", video, "--overwrite"], cwd=tmp_path), match="input")
    assert_unchanged(before)


@pytest.mark.parametrize(
    "where", ["frames/x.h5", "frames/granpiv.toml", "fast.toml", "frames/frame_000003.png"]
)
def test_no_output_inside_the_input_folder_or_on_the_config(tmp_path, frames, fast, where):
    before = snapshot(tmp_path)
    res = run(["analyze", "frames", "-c", "fast.toml", "--out", where, "--overwrite"], cwd=tmp_path)
    one_line(res, match="input")
    assert_unchanged(before)
    assert not (tmp_path / "frames" / "x.h5").exists()


def test_plots_are_never_written_into_the_image_folder(tmp_path, frames, fast):
    before = snapshot(tmp_path)
    res = run(["analyze", "frames", "-c", "fast.toml", "--out", "r.h5", "--plots", "frames"],
              cwd=tmp_path)  # fmt: skip
    one_line(res, match="input")
    assert_unchanged(before)


def test_an_existing_result_and_plots_need_overwrite(tmp_path, fast, good_result):
    shutil.copy(good_result, tmp_path / "r.h5")
    res = run(["report", "r.h5", "--plots", "plots"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    before = snapshot(tmp_path)
    one_line(run(_analyze(SAMPLE, "r.h5"), cwd=tmp_path), match="--overwrite")
    one_line(run(["report", "r.h5", "--plots", "plots"], cwd=tmp_path), match="--overwrite")
    one_line(run(["preview", SAMPLE, "--out", "plots/montage.png"], cwd=tmp_path),
             match="--overwrite")  # fmt: skip
    assert_unchanged(before)
    # with --overwrite the plots are replaced (each file whole) and nothing else is touched
    res = run(["report", "r.h5", "--plots", "plots", "--overwrite"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(
        p.name for p in before if p.parent.name == "plots"
    )
    assert not [p for p in tmp_path.rglob(".*tmp*")]


def test_the_plot_names_checked_are_the_ones_written(tmp_path, good_result):
    from granpiv.cli.report import ANALYSIS_PLOTS, write_plots

    paths = write_plots(good_result, tmp_path / "p")
    assert sorted(p.name for p in paths) == sorted(f"{n}.png" for n in ANALYSIS_PLOTS)


@pytest.mark.parametrize("moment", ["at start", "partial created", "pairs stored", "stages"])
def test_a_kill_keeps_the_old_result_and_the_rerun_resumes_to_the_same_numbers(
    tmp_path, fast, good_result, moment
):
    shutil.copy(good_result, tmp_path / "r.h5")
    before = snapshot(tmp_path)
    partial = tmp_path / "r.h5.partial"
    p = start(_analyze(SAMPLE, "r.h5", "--overwrite"), cwd=tmp_path)
    if moment == "partial created":
        wait_for(partial.exists, proc=p)
    elif moment == "pairs stored":
        wait_for(lambda: _pairs_done(partial) >= 8, proc=p)
    elif moment == "stages":
        wait_for(lambda: _pairs_done(partial) >= 39, proc=p)
    res = stop(p, signal.SIGKILL)
    if res.returncode == 0:  # finished before the kill landed: nothing to check
        pytest.skip("the run finished before the kill")
    assert res.returncode == -signal.SIGKILL
    assert_unchanged(before)  # the old result is whole at its path
    res = run(_analyze(SAMPLE, "r.h5", "--overwrite", "--resume"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    new, old = piv_arrays(tmp_path / "r.h5"), piv_arrays(good_result)
    for k in old:
        np.testing.assert_array_equal(new[k], old[k], err_msg=k)
    assert not partial.exists()


def _pairs_done(partial, *, hashed: bool = False) -> int:
    """Pairs stored in ``partial`` so far (0 while unreadable); with ``hashed``, 0 until the
    input's hash is recorded too (a run killed before it is starts over on ``--resume``)."""
    import h5py

    from granpiv.io.results import PENDING

    try:
        with h5py.File(partial, "r", locking=False) as f:
            if hashed and f.attrs.get("input_sha256", PENDING) == PENDING:
                return 0
            return int(f.attrs.get("pairs_done", 0))
    except (OSError, KeyError, ValueError, RuntimeError):
        return 0


def test_a_second_run_on_the_same_output_is_refused_at_once(tmp_path, fast, good_result):
    """While a run holds the output's lock (here this test process, as a running analyze
    would: a real first run on the sample can finish before a second one has started),
    a second run is refused in one line and writes nothing; once the lock is gone the same
    command runs and leaves no lock behind."""
    from granpiv.io.safe import output_lock

    with output_lock(tmp_path / "r.h5"):
        before = snapshot(tmp_path)
        second = run(_analyze(SAMPLE, "r.h5"), cwd=tmp_path)
        one_line(second, match="another granpiv run")
        assert f"pid {os.getpid()}" in second.stderr  # names the run that holds it
        assert_unchanged(before)
    res = run(_analyze(SAMPLE, "r.h5"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    new, old = piv_arrays(tmp_path / "r.h5"), piv_arrays(good_result)
    np.testing.assert_array_equal(new["u"], old["u"])
    assert not (tmp_path / ".r.h5.lock").exists()


@pytest.mark.parametrize("limit_kb", [100, 400])
def test_a_file_size_limit_is_one_line_keeps_the_old_result_and_resumes(
    tmp_path, fast, good_result, limit_kb
):
    """``ulimit -f``: at 100 kB the first block does not fit; at 400 kB some blocks do."""
    shutil.copy(good_result, tmp_path / "r.h5")
    shutil.copy(good_result, tmp_path / "big-input-copy.h5")
    before = snapshot(tmp_path)
    res = run(_analyze(SAMPLE, "r.h5", "--overwrite"), cwd=tmp_path, fsize=limit_kb * 1024)
    if res.returncode == 0:
        pytest.skip("the result fits under this limit")
    line = one_line(res, match="limit")
    assert "--resume" in line
    assert_unchanged(before)
    res = run(_analyze(SAMPLE, "r.h5", "--overwrite", "--resume"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    new, old = piv_arrays(tmp_path / "r.h5"), piv_arrays(good_result)
    for k in old:
        np.testing.assert_array_equal(new[k], old[k], err_msg=k)


def test_the_plots_under_a_file_size_limit_leave_no_broken_png(tmp_path, good_result):
    shutil.copy(good_result, tmp_path / "r.h5")
    res = run(["report", "r.h5", "--plots", "plots"], cwd=tmp_path)
    assert res.returncode == 0
    before = snapshot(tmp_path)
    res = run(["report", "r.h5", "--plots", "plots", "--overwrite"], cwd=tmp_path, fsize=20_000)
    one_line(res, code=1, match="limit")
    assert_unchanged(before)
    assert not [p for p in tmp_path.rglob(".*tmp*")]


def test_ctrl_c_is_one_line_exit_130_and_keeps_a_resumable_partial(tmp_path, fast, good_result):
    partial = tmp_path / "r.h5.partial"
    p = start(_analyze(SAMPLE, "r.h5"), cwd=tmp_path)
    wait_for(lambda: _pairs_done(partial) >= 4, proc=p)
    res = stop(p, signal.SIGINT)
    if res.returncode == 0:
        pytest.skip("the run finished before the interrupt")
    line = one_line(res, code=130, match="interrupted")
    assert "--resume" in line
    assert partial.exists()
    res = run(_analyze(SAMPLE, "r.h5", "--resume"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    np.testing.assert_array_equal(piv_arrays(tmp_path / "r.h5")["u"], piv_arrays(good_result)["u"])


def test_resume_refuses_a_changed_input(tmp_path, frames, fast):
    partial = tmp_path / "r.h5.partial"
    p = start(_analyze("frames", "r.h5"), cwd=tmp_path)
    wait_for(lambda: _pairs_done(partial, hashed=True) >= 4, proc=p)
    stop(p, signal.SIGKILL)
    # the same names, one frame's content changed
    shutil.copy(frames / "frame_000001.png", frames / "frame_000002.png")
    before = snapshot(tmp_path)
    one_line(run(_analyze("frames", "r.h5", "--resume"), cwd=tmp_path), match="input changed")
    assert_unchanged(before)


def test_a_read_only_folder_and_an_empty_out_are_one_line(tmp_path, fast):
    if os.geteuid() != 0:  # root writes into read-only folders
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            one_line(run(_analyze(SAMPLE, "ro/r.h5"), cwd=tmp_path), match="not writable")
        finally:
            ro.chmod(0o755)
    one_line(run(_analyze(SAMPLE, ""), cwd=tmp_path), match="empty")
    one_line(run(_analyze(SAMPLE, "gone/r.h5"), cwd=tmp_path), match="does not exist")

"""Output protection (granpiv.io.safe) and input fingerprints (granpiv.io.provenance)."""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest

from granpiv.errors import InputError
from granpiv.io.provenance import input_sha256, run_provenance
from granpiv.io.safe import atomic_output, check_output


def test_an_existing_file_is_refused_without_overwrite_and_kept(tmp_path):
    out = tmp_path / "r.h5"
    out.write_bytes(b"old")
    with pytest.raises(InputError, match="--overwrite"):
        check_output(out)
    assert check_output(out, overwrite=True) == out
    assert out.read_bytes() == b"old"


def test_an_output_may_not_be_the_input_or_inside_an_input_folder(tmp_path):
    video = tmp_path / "in.cine"
    video.write_bytes(b"x")
    frames = tmp_path / "frames"
    frames.mkdir()
    with pytest.raises(InputError, match="input"):
        check_output(video, overwrite=True, inputs=[video])
    with pytest.raises(InputError, match="input"):
        check_output(frames / "plot.png", overwrite=True, inputs=[frames])
    with pytest.raises(InputError, match="empty"):
        check_output("")


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    out = tmp_path / "r.txt"
    out.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.txt"]
    with atomic_output(out) as tmp:
        tmp.write_text("new")
    assert out.read_text() == "new"


def test_the_fingerprint_is_the_files_sha256_and_sees_a_renamed_frame(tmp_path):
    f = tmp_path / "a.bin"
    f.write_bytes(b"abc" * 1000)
    assert input_sha256(f) == hashlib.sha256(b"abc" * 1000).hexdigest()
    d = tmp_path / "frames"
    d.mkdir()
    (d / "f_000.png").write_bytes(b"1")
    (d / "f_001.png").write_bytes(b"2")
    h0 = input_sha256(d)
    (d / "f_001.png").rename(d / "f_002.png")
    assert input_sha256(d) != h0


def test_run_provenance_has_a_zoned_utc_time():
    p = run_provenance()
    assert p["started_utc"].endswith("+00:00") and p["pid"] > 0 and p["granpiv_version"]


def test_vcs_revision_names_the_commit_and_marks_changed_tracked_files(tmp_path):
    import shutil
    import subprocess

    from granpiv.io.provenance import vcs_revision

    if shutil.which("git") is None:
        pytest.skip("git is not installed")

    def git(*args):
        return subprocess.run(["git", "-C", str(tmp_path), *args], check=True,
                              capture_output=True, text=True).stdout.strip()  # fmt: skip

    assert vcs_revision(tmp_path) is None  # not a checkout
    git("init", "-q")
    (tmp_path / "a.py").write_text("x = 1\n")
    git("add", "a.py")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = git("rev-parse", "HEAD")
    assert vcs_revision(tmp_path) == head
    (tmp_path / "notes.txt").write_text("untracked\n")  # not code that ran
    assert vcs_revision(tmp_path) == head
    (tmp_path / "a.py").write_text("x = 2\n")
    assert vcs_revision(tmp_path) == head + "+dirty"


def test_temporaries_of_dead_processes_on_this_machine_are_removed_and_no_others(tmp_path):
    import subprocess
    import sys

    from granpiv.io.safe import final_of_temp, remove_stale_temps, temp_path

    final = tmp_path / "plot[1].png"  # glob characters in the name are literal
    mine = temp_path(final)
    assert mine.name.startswith(".plot[1].png.") and mine.suffix == ".png"
    assert final_of_temp(mine) == final
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid = int(dead.stdout)
    host = mine.name.split("@")[1].split(".tmp")[0]
    stale = tmp_path / f".plot[1].png.{pid}@{host}.tmp.png"
    stale.write_bytes(b"half a plot of a killed run")
    other_host = tmp_path / f".plot[1].png.{pid}@elsewhere.tmp.png"
    live = tmp_path / f".plot[1].png.{os.getppid()}@{host}.tmp.png"
    other_final = tmp_path / f".plot.png.{pid}@{host}.tmp.png"
    for q in (other_host, live, other_final):
        q.write_bytes(b"keep")
    final.write_bytes(b"the old complete plot")

    assert remove_stale_temps(final) == [stale]
    assert not stale.exists()
    stale_dir = tmp_path / f".frames.{pid}@{host}.tmp"  # a killed atomic_folder's frames
    stale_dir.mkdir()
    (stale_dir / "frame_000.png").write_bytes(b"x")
    assert remove_stale_temps(tmp_path / "frames") == [stale_dir] and not stale_dir.exists()
    assert all(q.read_bytes() == b"keep" for q in (other_host, live, other_final))
    assert final.read_bytes() == b"the old complete plot"

    stale.write_bytes(b"again")
    with atomic_output(final) as tmp:  # the writers clean up before they write
        assert not stale.exists()
        tmp.write_bytes(b"new")
    assert final.read_bytes() == b"new" and live.exists()


def test_a_result_that_lost_the_race_is_kept_under_a_visible_name(tmp_path):
    from granpiv.errors import OutputError
    from granpiv.io.safe import publish, remove_stale_temps, temp_path

    final = tmp_path / "summary.csv"
    tmp = temp_path(final)
    tmp.write_text("this run's rows")
    final.write_text("another run's rows")  # appeared while this run wrote
    with pytest.raises(OutputError, match="appeared") as info:
        publish(tmp, final, overwrite=False)
    kept = tmp_path / f"summary.new-{os.getpid()}.csv"
    assert str(kept) in str(info.value)
    assert kept.read_text() == "this run's rows" and not tmp.exists()
    assert final.read_text() == "another run's rows"
    remove_stale_temps(final)
    assert kept.exists()  # not a temporary: a later run does not clean it up


@pytest.mark.parametrize("size", [0, 1, 8191, 8192, 3 * 8192, 3 * 8192 + 5, 70_001])
def test_input_sha256_of_a_file_mapped_window_by_window_is_the_sha256_of_its_bytes(
    tmp_path, monkeypatch, size
):
    """Large files are hashed through memory maps of _WINDOW bytes, then the rest read: the
    digest is still SHA-256 of every byte, in order, whatever the size."""
    from granpiv.io import provenance

    monkeypatch.setattr(provenance, "_WINDOW", 8192)
    data = np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8).tobytes()
    f = tmp_path / "v.cine"
    f.write_bytes(data)
    assert input_sha256(f) == hashlib.sha256(data).hexdigest()


def test_a_hash_started_ahead_is_used_once_and_only_for_the_unchanged_file(tmp_path, monkeypatch):
    """``start_sha256`` (called by the CLI first) hashes in a thread; ``input_sha256`` of
    the same file then takes that result instead of reading the file again, and a file
    changed since (size or modification time) is hashed anew."""
    from granpiv.io import provenance

    monkeypatch.setattr(provenance, "_AHEAD", {})
    reads = []
    hash_file = provenance._hash_file
    monkeypatch.setattr(provenance, "_hash_file", lambda h, p: (reads.append(p), hash_file(h, p)))
    f = tmp_path / "v.cine"
    data = os.urandom(3 << 20)
    f.write_bytes(data)
    provenance.start_sha256(f)
    assert input_sha256(f) == hashlib.sha256(data).hexdigest()
    assert len(reads) == 1  # the early hash's read only
    assert input_sha256(f) == hashlib.sha256(data).hexdigest() and len(reads) == 2  # once
    provenance.start_sha256(f)
    f.write_bytes(data[:-1])  # changed after the start: its hash is not the early one
    os.utime(f, ns=(1, 1))
    assert input_sha256(f) == hashlib.sha256(data[:-1]).hexdigest()
    provenance.start_sha256(tmp_path / "missing.cine")  # left to input_sha256 (and its error)
    provenance.start_sha256(tmp_path)
    with pytest.raises(FileNotFoundError):
        input_sha256(tmp_path / "missing.cine")

"""Where a result came from: the input's content hash and the run's identity.

``input_sha256`` is the content fingerprint used everywhere a result must be matched to its
input (``--resume``, campaign reruns, ``report``): the SHA-256 of a file's bytes, or of an image
folder's sorted file names and contents.  ``run_provenance`` names the software, the machine and
the time of a run.  Both are plain functions of their inputs; nothing here writes files.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import socket
import subprocess
from pathlib import Path
from typing import Any

from granpiv._version import __version__

_BLOCK = 1 << 20  # bytes read at a time: memory stays bounded whatever the file's size
#: bytes of a large file mapped at a time: one hash update each, which runs without Python's
#: GIL (the PIV threads and the contact scan go on beside it) and without copying the bytes
#: out of the page cache (~7 % less CPU than reads); the pages are dropped with each map
_WINDOW = 64 << 20


def _hash_file(h, path: Path) -> None:
    import mmap

    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        done = 0
        while size - done >= _WINDOW:
            with mmap.mmap(f.fileno(), _WINDOW, offset=done, access=mmap.ACCESS_READ) as m:
                h.update(m)
            done += _WINDOW
        f.seek(done)
        while chunk := f.read(_BLOCK):  # the rest (all of a small file)
            h.update(chunk)


def in_background(fn, *args):
    """Start ``fn(*args)`` in a thread; returns its Future (``result()`` waits for the value
    and raises its exception).  For the input's SHA-256: hashlib and file reads release the
    GIL.  A daemon thread, not an executor's: an interrupted run exits at once instead of
    waiting for the hash of a long video to finish."""
    import threading
    from concurrent.futures import Future

    fut: Future = Future()

    def run() -> None:
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # re-raised in the caller's thread
            fut.set_exception(exc)

    threading.Thread(target=run, name="granpiv-hash", daemon=True).start()
    return fut


#: SHA-256s of video files started ahead (:func:`start_sha256`), by the file's identity
_AHEAD: dict = {}


def _identity(p: Path) -> tuple:
    st = p.stat()
    return (str(p.resolve()), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def start_sha256(path: str | Path) -> None:
    """Start the SHA-256 of the video file ``path`` now, in a thread: a later
    :func:`input_sha256` of the same, unchanged file (path, inode, size and modification time)
    waits for it instead of hashing again.  The CLI calls it first, so that the hash (~1 s a
    1.4 GB film) runs beside the imports and checks.  Anything but a readable regular file is
    left to :func:`input_sha256`."""
    p = Path(path)
    try:
        if not p.is_file():
            return
        key = _identity(p)
    except OSError:
        return
    if key not in _AHEAD:
        _AHEAD[key] = in_background(input_sha256, p)


def input_sha256(path: str | Path, files: list[Path] | None = None) -> str:
    """SHA-256 (hex) of a video file, or of an image folder's names and contents.

    Parameters
    ----------
    path : file or folder
    files : for a folder or a glob, the frame files in their order (default: every regular
        file of the folder, sorted by name).  Each contributes ``name``, a NUL byte and its
        bytes, so renaming or reordering frames changes the hash.
    """
    p = Path(path)
    h = hashlib.sha256()
    if p.is_file():
        ahead = _AHEAD.pop(_identity(p), None)
        if ahead is not None:
            return ahead.result()
        _hash_file(h, p)
        return h.hexdigest()
    if files is None:
        files = sorted(q for q in p.iterdir() if q.is_file())
    for q in files:
        h.update(q.name.encode("utf-8", "surrogateescape") + b"\0")
        _hash_file(h, q)
    return h.hexdigest()


def utc_now() -> str:
    """The current time in UTC, ISO 8601 with the zone (``2026-12-20T11:55:03+00:00``)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def vcs_revision(repo: str | Path | None = None) -> str | None:
    """The git commit of the granpiv checkout this code runs from (or of ``repo``), when it
    is one, with ``+dirty`` when its tracked files differ from that commit (the code that
    ran is then not the commit's)."""
    here = Path(repo) if repo is not None else Path(__file__).resolve().parents[2]
    if not (here / ".git").exists():
        return None
    rev = _git(here, "rev-parse", "HEAD")
    if not rev:
        return None
    status = _git(here, "status", "--porcelain", "--untracked-files=no")
    return rev + ("+dirty" if status else "")


def _git(repo: Path, *args: str) -> str | None:
    """``git -C repo ARGS``'s output, stripped; None when git fails or is absent."""
    try:
        out = subprocess.run(
            ["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=5,
            check=False,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def run_provenance() -> dict[str, Any]:
    """Software, machine and start time of this run (attributes of every result)."""
    return {
        "granpiv_version": __version__,
        "vcs_revision": vcs_revision() or "unknown",
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "started_utc": utc_now(),
    }

"""Writing outputs without ever losing the user's data.

The rules every command follows (issue "Nothing lost"):

- :func:`check_output` before any work: an existing file is replaced only with
  ``overwrite=True``; an output may never be an input, a file inside an input folder, or the
  config.
- :func:`atomic_output`: the output is written to a temporary name beside the final path and
  renamed into place (``os.replace``, atomic on one file system) only when complete, so the
  final path holds the old complete file or the new complete file, never a broken one.
  :func:`atomic_folder` does the same for a folder of frames.
- :func:`output_lock`: a second run writing the same output is refused at once (an OS lock,
  ``fcntl.flock``, on a lock file beside the output: released by the kernel when a run dies).
- :func:`check_input_file`: inputs (videos, configs) must be regular files, not FIFOs or
  devices, and may be given a size limit.
- :func:`write_failure`: a full disk, a file-size limit or a read-only folder met while
  writing becomes one :class:`~granpiv.errors.OutputError` line.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import re
import shutil
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path

from granpiv.errors import InputError, OutputError, check_interrupted


def _same_or_inside(out: Path, other: Path) -> bool:
    try:
        out_r, other_r = out.resolve(), other.resolve()
    except OSError:
        return False
    if out_r == other_r:
        return True
    return other_r.is_dir() and other_r in out_r.parents


def check_output(
    path: str | Path,
    *,
    overwrite: bool = False,
    inputs: Iterable[str | Path | None] = (),
    what: str = "output",
) -> Path:
    """Refuse an output path that would destroy data; return it as a ``Path``.

    Raises :class:`InputError` (one line, naming the path) when ``path`` is empty, is an existing
    folder, exists and ``overwrite`` is false, or is (or lies inside) one of ``inputs``.
    """
    if path is None or str(path).strip() == "":
        raise InputError(f"the {what} path is empty")
    out = Path(path)
    for src in inputs:
        if src is not None and _same_or_inside(out, Path(src)):
            raise InputError(f"the {what} {out} would overwrite the input {src}")
    if out.is_dir():
        raise InputError(f"the {what} {out} is a folder")
    if out.exists() and not overwrite:
        raise InputError(f"{out} exists (use --overwrite to replace it)")
    parent = out.parent
    if not parent.is_dir():
        raise InputError(f"the folder of the {what} does not exist: {parent}")
    if not os.access(parent, os.W_OK):
        raise InputError(f"the folder of the {what} is not writable: {parent}")
    return out


def _host_tag() -> str:
    """This machine's name as it appears in temporary names (letters, digits, ``-``)."""
    import socket

    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"


#: a temporary name: ``.<final name>.<pid>@<host>.tmp<suffix>``
_TEMP_NAME = re.compile(r"\.(?P<final>.+)\.(?P<pid>\d+)@(?P<host>[A-Za-z0-9-]*)\.tmp(\.[^./]*)?")


def temp_path(path: str | Path) -> Path:
    """The temporary name beside ``path`` that :func:`atomic_output` writes to.

    Hidden, unique to this process on this machine, and ending in ``path``'s own suffix
    (``.x.png.123@host.tmp.png``) so that writers choosing the format by the suffix (OpenCV,
    Matplotlib) still do.
    """
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid()}@{_host_tag()}.tmp{p.suffix}")


def final_of_temp(tmp: str | Path) -> Path:
    """The final path whose :func:`temp_path` is ``tmp`` (``tmp`` itself for any other
    name): what a writer handed the temporary path names in its messages."""
    p = Path(tmp)
    m = _TEMP_NAME.fullmatch(p.name)
    return p.with_name(m.group("final")) if m else p


def remove_stale_temps(path: str | Path) -> list[Path]:
    """Delete the temporary files and folders of ``path`` left by killed runs; return them.

    Only those written on this machine by a process that no longer exists are removed (a
    SIGKILL or a power cut leaves them; they never hold the only copy of anything: the final
    path keeps its old complete file until a run publishes).  A temporary name of another
    machine (a shared folder) or of a live process is left alone.
    """
    p = Path(path)
    gone: list[Path] = []
    try:
        siblings = list(p.parent.glob(f".{glob.escape(p.name)}.*.tmp*"))
    except OSError:
        return gone
    host = _host_tag()
    for q in siblings:
        m = _TEMP_NAME.fullmatch(q.name)
        if not m or m.group("final") != p.name or m.group("host") != host:
            continue
        if _alive(int(m.group("pid"))):
            continue
        with contextlib.suppress(OSError):
            if q.is_dir() and not q.is_symlink():
                shutil.rmtree(q)
            else:
                q.unlink()
            gone.append(q)
    return gone


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (a pid of another user counts)."""
    if pid <= 0:
        return True  # not a real pid: keep the file
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it exists, owned by someone else
        return True
    return True


def publish(tmp: str | Path, final: str | Path, *, overwrite: bool = True) -> Path:
    """Move the complete file ``tmp`` to ``final`` in one step.

    With ``overwrite`` false an existing ``final`` (made meanwhile by someone else) is never
    replaced: the move is a hard link, which fails when the name exists, then the unlink of
    ``tmp`` (file systems without hard links fall back to a checked ``os.replace``).
    """
    tmp, final = Path(tmp), Path(final)
    if overwrite:
        os.replace(tmp, final)
        return final
    try:
        os.link(tmp, final)
    except FileExistsError:
        raise _appeared(tmp, final) from None
    except OSError:  # no hard links here (some FUSE / SMB mounts)
        if final.exists():
            raise _appeared(tmp, final) from None
        os.replace(tmp, final)
        return final
    tmp.unlink()
    return final


def _appeared(tmp: Path, final: Path) -> OutputError:
    """``final`` appeared while this run wrote ``tmp``: keep the new file under a visible
    name beside it (not a temporary name, which a later run would clean up)."""
    kept = final.with_name(f"{final.stem}.new-{os.getpid()}{final.suffix}")
    try:
        os.replace(tmp, kept)
    except OSError:
        kept = tmp
    return OutputError(
        f"{final} appeared while this run was writing it; the new result is kept as {kept}"
    )


@contextlib.contextmanager
def atomic_output(path: str | Path, *, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` when the block succeeds.

    On any exception (a full disk, Ctrl-C) the temporary file is removed and ``path`` keeps
    whatever it held before; a full disk or file-size limit is re-raised as one
    :class:`OutputError` line.  ``overwrite=False`` never replaces a ``path`` that appeared
    during the run (see :func:`publish`).
    """
    final = Path(path)
    remove_stale_temps(final)
    tmp = temp_path(final)
    try:
        yield tmp
        check_interrupted()  # a Ctrl-C that Python lost: nothing is published
        publish(tmp, final, overwrite=overwrite)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        err = write_failure(exc, final)
        if err is not None:
            raise err from None
        raise


#: files a granpiv frame folder may hold besides its frames (written by ``simulate --video``)
FRAME_FOLDER_EXTRAS = ("granpiv.toml",)


def _is_frame_folder(folder: Path) -> bool:
    for q in folder.iterdir():
        if q.name in FRAME_FOLDER_EXTRAS:
            continue
        if not (q.is_file() and q.name.startswith("frame_")):
            return False
    return True


@contextlib.contextmanager
def atomic_folder(path: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Like :func:`atomic_output` for a folder of frames.

    The frames go to a hidden temporary folder beside ``path``; when the block succeeds an old
    folder is moved aside, the new one renamed into place, then the old one deleted, so the
    old frames are kept until the new set is complete.  An existing folder is replaced only
    with ``overwrite`` and only when it holds nothing but ``frame_*`` files and a
    ``granpiv.toml`` (a folder with anything else in it is never deleted).
    """
    final = Path(path)
    if final.exists():
        if not final.is_dir():
            raise InputError(f"{final} exists and is not a folder")
        if any(final.iterdir()):
            if not overwrite:
                raise InputError(f"{final} exists (use --overwrite to replace it)")
            if not _is_frame_folder(final):
                raise InputError(
                    f"{final} holds files other than frame_* and granpiv.toml: "
                    "not replaced even with --overwrite; choose another name"
                )
    remove_stale_temps(final)
    tmp = temp_path(final)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        yield tmp
        check_interrupted()
        old = None
        if final.exists():
            old = final.with_name(f".{final.name}.{os.getpid()}.old")
            os.replace(final, old)
        os.replace(tmp, final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        err = write_failure(exc, final)
        if err is not None:
            raise err from None
        raise


def check_folder_output(
    folder: str | Path,
    *,
    names: Iterable[str],
    overwrite: bool = False,
    inputs: Iterable[str | Path | None] = (),
    what: str = "plot folder",
) -> Path:
    """Refuse a folder of outputs (plots) that would destroy data; return it as a ``Path``.

    The folder may exist; it may not be an input, nor lie inside an input folder (plots
    written into an image-sequence folder would count as frames).  Any of ``names`` already in
    it is replaced only with ``overwrite``.
    """
    if folder is None or str(folder).strip() == "":
        raise InputError(f"the {what} path is empty")
    out = Path(folder)
    for src in inputs:
        if src is None:
            continue
        if _same_or_inside(out, Path(src)):
            raise InputError(f"the {what} {out} is (inside) the input {src}")
    if out.exists() and not out.is_dir():
        raise InputError(f"the {what} {out} exists and is not a folder")
    if out.is_dir() and not overwrite:
        there = [n for n in names if (out / n).exists()]
        if there:
            more = f" and {len(there) - 1} more" if len(there) > 1 else ""
            raise InputError(f"{out / there[0]}{more} exist (use --overwrite to replace them)")
    parent = out.resolve().parent
    if not out.exists() and not parent.is_dir():
        raise InputError(f"the folder of the {what} does not exist: {parent}")
    return out


@contextlib.contextmanager
def atomic_files(folder: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``folder``; when the block succeeds each file written
    into it is moved into ``folder`` (created if needed) with :func:`publish`, so every file
    there is either its old complete version or its new complete version."""
    dest = Path(folder)
    remove_stale_temps(dest)
    tmp = temp_path(dest)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    tmp.mkdir()
    try:
        yield tmp
        check_interrupted()
        dest.mkdir(exist_ok=True)
        for q in sorted(tmp.iterdir()):
            publish(q, dest / q.name, overwrite=overwrite)
    except BaseException as exc:
        err = write_failure(exc, dest)
        if err is not None:
            raise err from None
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- failures

_FULL = {errno.ENOSPC: "the disk is full", errno.EFBIG: "a file-size limit was reached",
         errno.EDQUOT: "the disk quota is exceeded"}  # fmt: skip
_DENIED = {errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
           errno.ENOENT: "its folder vanished"}  # fmt: skip


def failure_errno(exc: BaseException) -> int | None:
    """The errno of a failed write: of an ``OSError``, or parsed from an HDF5 error message
    (h5py reports a failed write as ``RuntimeError(... errno = 28 ...)``)."""
    if isinstance(exc, OSError) and exc.errno is not None:
        return exc.errno
    if isinstance(exc, OSError | RuntimeError):
        m = re.search(r"errno = (\d+)", str(exc))
        if m:
            return int(m.group(1))
    return None


def write_failure(exc: BaseException, path: str | Path) -> OutputError | None:
    """The one-line :class:`OutputError` for a failed write of ``path``, or None when ``exc``
    is not a full disk / file-size limit / read-only or vanished folder."""
    if isinstance(exc, OutputError):
        return exc
    code = failure_errno(exc)
    if code in _FULL:
        return OutputError(f"cannot write {path}: {_FULL[code]}; nothing already complete was "
                           "replaced")  # fmt: skip
    if code in _DENIED:
        return OutputError(f"cannot write {path}: {_DENIED[code]}")
    return None


#: HDF5 files whose writes failed: they are never closed (closing flushes again, fails again
#: and can crash the HDF5 library); the CLI leaves with ``os._exit`` when this is not empty
ABANDONED: list = []


def abandon(handle) -> None:
    """Keep ``handle`` (an ``h5py.File`` whose writes failed) open until the process ends.

    The HDF5 objects of the failed write that are freed meanwhile try to flush and fail again;
    what they report (through ``sys.unraisablehook``) is the failure already reported, so it
    is not printed a second time.
    """
    import sys

    ABANDONED.append(handle)
    previous = sys.unraisablehook
    if getattr(previous, "_granpiv", False):
        return

    def hook(unraisable) -> None:
        if write_failure(unraisable.exc_value, "") is not None:
            return
        previous(unraisable)

    hook._granpiv = True
    sys.unraisablehook = hook
    # Cython prints some of them itself, to sys.stderr: the CLI prints its one line to the
    # real stderr (real_stderr()) and leaves with os._exit before anything else
    if REAL_STDERR:
        return
    REAL_STDERR.append(sys.stderr)
    sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - until the process ends


#: the stderr that abandon() set aside (empty when nothing was abandoned)
REAL_STDERR: list = []


def real_stderr():
    """Where the CLI's own messages go: ``sys.stderr``, or the one abandon() set aside."""
    import sys

    return REAL_STDERR[0] if REAL_STDERR else sys.stderr


#: bytes kept free beyond a write's own data, for the HDF5 metadata it adds
#: (chunk index nodes, heaps: a few kB per dataset and write, measured < 40 kB per block)
WRITE_HEADROOM = 64 * 1024


def check_room(path: str | Path, nbytes: int, *, name: str | Path | None = None) -> None:
    """Raise :class:`OutputError` before writing ``nbytes`` more to ``path`` when the file-size
    limit (``ulimit -f``, ``RLIMIT_FSIZE``) or the free space of its disk would not hold
    them (plus :data:`WRITE_HEADROOM`): a file is then left as it was, whole, instead of
    half-written.  The message names ``name`` (default ``path``: give the final path when
    ``path`` is a temporary one)."""
    import resource

    p = Path(path)
    shown = p if name is None else name
    need = int(nbytes) + WRITE_HEADROOM
    try:
        size = p.stat().st_size
    except OSError:
        size = 0
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and size + need > soft:
        raise OutputError(
            f"cannot write {shown}: the file-size limit (ulimit -f, {soft} bytes) would be "
            f"exceeded ({size} bytes written, about {need} more needed)"
        )
    try:
        st = os.statvfs(p.parent)
    except OSError:
        return
    free = st.f_bavail * st.f_frsize
    if free < need:
        raise OutputError(
            f"cannot write {shown}: the disk is full ({free} bytes free, about {need} needed)"
        )


# --------------------------------------------------------------------------- locks


class OutputLock:
    """An exclusive ``fcntl.flock`` on ``.<name>.lock`` beside an output (see
    :func:`output_lock`)."""

    def __init__(self, path: str | Path) -> None:
        import fcntl

        self.path = Path(path)
        self.lockfile = self.path.with_name(f".{self.path.name}.lock")
        while True:
            try:
                fd = os.open(self.lockfile, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise write_failure(exc, self.lockfile) or OutputError(
                    f"cannot create the lock file {self.lockfile}: {exc.strerror or exc}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    other = os.pread(fd, 32, 0).decode(errors="replace").strip()
                finally:
                    os.close(fd)
                who = f" (pid {other})" if other.isdigit() else ""
                raise OutputError(
                    f"{self.path} is being written by another granpiv run{who}; wait for it "
                    "or choose another --out"
                ) from None
            # the lock file may have been removed by a run that just finished: lock the one
            # that is there now
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.lockfile))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self.fd = fd
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode(), 0)

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            self.lockfile.unlink()
        os.close(self.fd)
        self.fd = None

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def output_lock(path: str | Path) -> OutputLock:
    """Take the lock of output ``path``: raises :class:`OutputError` (one line, naming the
    other run's pid) when another process holds it.  Use as a context manager or call
    ``release()``; the kernel releases it when the process dies, so a killed run never
    leaves a stale lock."""
    return OutputLock(path)


# --------------------------------------------------------------------------- inputs

#: configs are a few kB; anything this large is not one (and would be read into memory)
MAX_CONFIG_BYTES = 1 << 20


def check_input_file(
    path: str | Path, *, what: str = "input", max_bytes: int | None = None
) -> Path:
    """Refuse an input that is not a regular file (a FIFO, a device such as ``/dev/zero``,
    a socket) or is larger than ``max_bytes``; return it as a ``Path``.

    Raises :class:`InputError` naming the path and what it is.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} {p}: no such file") from None
    except OSError as exc:
        raise InputError(f"{what} {p}: cannot read: {exc.strerror or exc}") from None
    mode = st.st_mode
    if stat.S_ISDIR(mode):
        raise InputError(f"{what} {p} is a folder, not a file")
    if not stat.S_ISREG(mode):
        kind = ("a named pipe (FIFO)" if stat.S_ISFIFO(mode) else
                "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
                "a socket" if stat.S_ISSOCK(mode) else "not a regular file")  # fmt: skip
        raise InputError(f"{what} {p} is {kind}, not a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(
            f"{what} {p} is {st.st_size} bytes, more than the {max_bytes} a {what} may have"
        )
    return p

"""Writing outputs without ever losing the user's data.

The rules every command follows (issue "Nothing lost"):

- :func:`check_output` before any work: an existing file is replaced only with
  ``overwrite=True``; an output may never be an input, a file inside an input folder, or the
  config.
- :func:`atomic_output`: the output is written to a temporary name beside the final path and
  renamed into place (``os.replace``, atomic on one file system) only when complete, so the
  final path holds the old complete file or the new complete file, never a broken one.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from granpiv.errors import InputError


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


def temp_path(path: str | Path) -> Path:
    """The temporary name beside ``path`` that :func:`atomic_output` writes to."""
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid()}.tmp")


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` when the block succeeds.

    On any exception (a full disk, Ctrl-C) the temporary file is removed and ``path`` keeps
    whatever it held before.
    """
    final = Path(path)
    tmp = temp_path(final)
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise

"""The figures' data cache: every expensive item is stored with the key that made it.

An item is either one ``.npz`` file (arrays, the key stored inside as ``_key``) or a folder of
files with a ``key.json`` beside them.  A different key (other sizes, seed or settings)
recomputes; files are written under a temporary name and moved into place, so an interrupted
run never leaves an item that reads as complete.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

LogFn = Callable[[str], None]

KEY_FILE = "key.json"


def _quiet(_msg: str) -> None:
    return None


def _plain(x):
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.asdict(x)
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, tuple | set):
        return list(x)
    raise TypeError(f"cache key holds a {type(x).__name__}")


def key_text(key) -> str:
    """Canonical JSON of a cache key (dataclasses, dicts, lists, numbers, strings)."""
    return json.dumps(key, sort_keys=True, default=_plain)


def cached_arrays(
    path: str | Path, key, make: Callable[[], dict], *, log: LogFn = _quiet, label: str = ""
) -> dict:
    """The arrays of ``path`` if it was made with ``key``, else ``make()`` stored there.

    Parameters
    ----------
    path : path
        The ``.npz`` file.
    key : JSON-able (dataclasses allowed)
        What the arrays depend on.
    make : callable
        Returns a dict of arrays (and numbers).
    """
    p = Path(path)
    txt = key_text(key)
    if p.exists():
        try:
            with np.load(p, allow_pickle=False) as z:
                if str(z["_key"]) == txt:
                    log(f"{label or p.stem}: cached in {p}")
                    return {k: z[k] for k in z.files if k != "_key"}
        except (OSError, ValueError, KeyError):
            pass  # unreadable or another layout: recompute
    data = make()
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".partial.npz")
    np.savez_compressed(tmp, _key=np.array(txt), **data)
    os.replace(tmp, p)
    return data


def folder_is_current(folder: str | Path, key, outputs: Iterable[str]) -> bool:
    """True when ``folder`` was completed with ``key`` and holds every file of ``outputs``."""
    f = Path(folder)
    stamp = f / KEY_FILE
    return (
        stamp.exists()
        and stamp.read_text() == key_text(key)
        and all((f / name).exists() for name in outputs)
    )


def begin_folder(folder: str | Path) -> Path:
    """Make ``folder`` and drop its key (its contents are being remade)."""
    f = Path(folder)
    f.mkdir(parents=True, exist_ok=True)
    (f / KEY_FILE).unlink(missing_ok=True)
    return f


def finish_folder(folder: str | Path, key) -> None:
    """Mark ``folder`` complete for ``key`` (the last step of making it)."""
    stamp = Path(folder) / KEY_FILE
    tmp = stamp.with_name(stamp.name + ".partial")
    tmp.write_text(key_text(key))
    os.replace(tmp, stamp)


def json_default(x):
    """``json.dumps`` ``default``: numpy scalars and arrays as numbers and lists, else str."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def write_json(path: str | Path, data) -> None:
    """Write ``data`` as indented JSON to ``path`` under a temporary name, then rename."""
    p = Path(path)
    tmp = p.with_name(p.name + ".partial")
    tmp.write_text(json.dumps(data, indent=2, default=json_default))
    os.replace(tmp, p)

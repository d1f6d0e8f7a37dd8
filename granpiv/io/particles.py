"""Particle tables (``granpiv detect``): CSV or HDF5, written atomically.

Columns, in this order: ``x_cm, y_cm`` (centre, x right and y up from the image's
bottom-left corner), ``r_cm`` (radius), ``x_px, y_px`` (the same centre in px), ``score``
(detection quality in [0, 1]) and, when velocities were measured, ``vx_cm_s, vy_cm_s``.
The CSV holds one header line and one row per particle (any CSV reader opens it); the HDF5
file holds one dataset per column under ``/particles`` (with a ``units`` attribute) and the
run's settings as attributes of ``/particles``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from granpiv.errors import InputError

COLUMNS = ("x_cm", "y_cm", "r_cm", "x_px", "y_px", "score")
VELOCITY_COLUMNS = ("vx_cm_s", "vy_cm_s")
UNITS = {
    "x_cm": "cm",
    "y_cm": "cm",
    "r_cm": "cm",
    "x_px": "px",
    "y_px": "px",
    "score": "1",
    "vx_cm_s": "cm/s",
    "vy_cm_s": "cm/s",
}
FORMATS = {".csv": "csv", ".h5": "hdf5", ".hdf5": "hdf5"}


def particle_format(path) -> str:
    """``csv`` or ``hdf5`` from the file name; anything else is refused."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise InputError(f"particle file {path}: the name must end in .csv, .h5 or .hdf5")
    return fmt


def _table(columns: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    names = list(COLUMNS) + [c for c in VELOCITY_COLUMNS if c in columns]
    missing = [c for c in COLUMNS if c not in columns]
    if missing:
        raise InputError(f"particle table lacks column(s) {', '.join(missing)}")
    out = {c: np.asarray(columns[c], dtype=np.float64).ravel() for c in names}
    sizes = {a.size for a in out.values()}
    if len(sizes) > 1:
        raise InputError("particle columns differ in length")
    return out


def write_particles(
    tmp_path, columns: Mapping[str, np.ndarray], *, fmt: str, attrs: Mapping | None = None
) -> None:
    """Write a particle table to ``tmp_path`` (use inside :func:`granpiv.io.safe.atomic_output`).

    Parameters
    ----------
    tmp_path : path
        Where to write (the temporary name; the caller renames it into place).
    columns : mapping name -> (N,) array
        At least :data:`COLUMNS`; :data:`VELOCITY_COLUMNS` when measured.
    fmt : {"csv", "hdf5"}
    attrs : mapping, optional
        Settings stored with the HDF5 table (ignored for CSV).
    """
    table = _table(columns)
    if fmt == "csv":
        names = list(table)
        data = np.column_stack([table[c] for c in names]) if table[names[0]].size else None
        with open(tmp_path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(",".join(names) + "\n")
            if data is not None:
                fmts = ["%.6f" if c.endswith("_cm") or c.endswith("_cm_s") else "%.4f"
                        for c in names]  # fmt: skip
                np.savetxt(fh, data, fmt=fmts, delimiter=",")
        return
    if fmt != "hdf5":
        raise InputError(f"unknown particle format {fmt!r}")
    import h5py

    from granpiv._version import __version__

    with h5py.File(tmp_path, "w") as f:
        f.attrs["kind"] = "granpiv.particles"
        f.attrs["granpiv_version"] = __version__
        g = f.create_group("particles")
        for c, a in table.items():
            d = g.create_dataset(c, data=a)
            d.attrs["units"] = UNITS[c]
        for k, v in (attrs or {}).items():
            g.attrs[k] = v if isinstance(v, int | float | str) else json.dumps(v)


def read_particles(path) -> dict[str, np.ndarray]:
    """Read a table written by :func:`write_particles` (CSV or HDF5) into column arrays."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"particle file not found: {p}")
    if particle_format(p) == "csv":
        with open(p, encoding="utf-8") as fh:
            names = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
        if data.size == 0:
            return {c: np.zeros(0) for c in names}
        return {c: data[:, i] for i, c in enumerate(names)}
    import h5py

    with h5py.File(p, "r") as f:
        if "particles" not in f:
            raise InputError(f"{p} holds no /particles table")
        return {c: f["particles"][c][()] for c in f["particles"]}

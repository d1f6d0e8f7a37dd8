"""Velocity fields to files other tools open: granpiv HDF5, netCDF4 (CF-style) and MATLAB.

``fields_writer(path, ...)`` picks the format by the suffix of ``path``:

- ``.h5`` / ``.hdf5``: the ``/piv`` group of a granpiv result (the same datasets, units and
  HDF5 dimension scales as ``analyze`` writes, see :meth:`ResultWriter.init_piv`), with
  provenance attributes on ``/``;
- ``.nc``: netCDF4, CF-style: dimensions ``time, y, x``; coordinates ``time`` (s), ``y``,
  ``x`` (cm, or px when no scale is known); ``u``, ``v`` (cm/s or px/s), ``mass``, ``weight``
  (white px), ``valid`` (0/1), ``peak_ratio``, ``dt`` (s); ``units`` and ``long_name`` on
  every variable (``xarray.open_dataset`` opens it as is);
- ``.mat``: what PIVlab users load: ``x``, ``y`` (ny x nx grids), ``u``, ``v``, ``typevector``
  (cell arrays of ny x nx per pair, PIVlab's layout; typevector 1 = valid, 0 = no mass or
  rejected), ``mass``, ``time``, ``dt`` and ``units``.

The .h5 and .nc files are appended block by block (memory bounded whatever the video's
length); MATLAB's format cannot append, so a .mat holds the fields in memory until it is
written (about 20 bytes per window per pair).  Every writer works on the temporary path that
:func:`granpiv.io.safe.atomic_output` gives; nothing here checks or renames the final path.
A block that the file-size limit or the free space would not hold is refused before it is
written (:func:`granpiv.io.safe.check_room`), and a failed write removes what the writer
made: one :class:`~granpiv.errors.OutputError` line naming the final path, and no
temporary file left behind.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.errors import InputError, OutputError
from granpiv.io.safe import check_room, final_of_temp, write_failure

#: appended after a failed write's reason: the final path was never touched
_KEPT = "nothing already complete was replaced"

SUFFIXES = {".h5": "h5", ".hdf5": "h5", ".nc": "nc", ".mat": "mat"}

#: name -> (long name, units; "{v}" is the velocity unit, "{l}" the length unit)
VARIABLES = {
    "u": ("velocity along x (right)", "{v}"),
    "v": ("velocity along y (up)", "{v}"),
    "mass": ("white pixels of the window in the pair's first frame", "white px"),
    "weight": ("window mass counting every white pixel once", "white px"),
    "valid": ("1 where the window's vector passed validation", "1"),
    "peak_ratio": ("correlation peak ratio (NaN for warm-started pairs)", "1"),
}


def fields_format(path: str | Path) -> str:
    """ "h5", "nc" or "mat" from the suffix of ``path``; InputError for any other."""
    fmt = SUFFIXES.get(Path(path).suffix.lower())
    if fmt is None:
        raise InputError(
            f"{path}: the fields file must end in .h5, .nc or .mat (it picks the format)"
        )
    return fmt


def fields_writer(path, fmt: str, *, x, y, length_units: str, velocity_units: str, attrs):
    """An open writer of format ``fmt`` at ``path`` (see the module docstring).

    ``x`` (nx,), ``y`` (ny,) are the window centres in ``length_units`` ("cm" or "px"),
    ``velocity_units`` is "cm/s" or "px/s", ``attrs`` the provenance (stored on the file).
    Call ``append(block)`` with arrays of shape (k, ny, nx) for ``u, v, mass, weight, valid,
    peak_ratio`` and (k,) for ``time, dt, E_T``; then ``close()``.
    """
    cls = {"h5": _H5Fields, "nc": _NetCDFFields, "mat": _MatFields}[fmt]
    return cls(Path(path), np.asarray(x, float), np.asarray(y, float), length_units,
               velocity_units, dict(attrs))  # fmt: skip


def _plain(v: Any) -> Any:
    """An attribute value every format stores (None -> "none", lists -> float arrays)."""
    if v is None:
        return "none"
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, tuple | list):
        return np.asarray(v, dtype=np.float64)
    return v


class _H5Fields:
    def __init__(self, path, x, y, lu, vu, attrs):
        from granpiv.io.results import PIV_DATASETS, SERIES, ResultWriter

        self._names = list(PIV_DATASETS) + list(SERIES)
        self.path = path
        self.w = None
        try:
            # the same layout as a result's /piv (dimension scales included)
            self.w = ResultWriter(path, fingerprint="granpiv piv", root_attrs=attrs)
            self.w.init_piv(x, y, length_units=lu, velocity_units=vu)
            if vu != "cm/s":
                self.w.file["piv"]["E_T"].attrs["units"] = "white px (px/s)^2"
        except BaseException as exc:
            self.discard()
            raise _failure(exc, path) from None

    def append(self, b: Mapping[str, np.ndarray]) -> None:
        try:
            _room(self.w.tmp, b, self.path)
            self.w.append_pairs(b)
        except BaseException as exc:
            self.discard()
            raise _failure(exc, self.path) from None

    def close(self) -> None:
        import os

        # not marked "complete": that attribute means a whole analysis result (report reads it)
        try:
            self.w.set_root_attrs({"kind": "granpiv piv fields"})
            self.w.close()
        except BaseException as exc:
            self.discard()
            raise _failure(exc, self.path) from None
        os.replace(self.w.tmp, self.path)

    def discard(self) -> None:
        """Close (or abandon) the file and remove it and its lock: fields are not resumed."""
        import contextlib

        from granpiv.io.results import partial_path

        if self.w is not None:
            with contextlib.suppress(Exception):
                self.w.close()
        partial_path(self.path).unlink(missing_ok=True)


class _NetCDFFields:
    def __init__(self, path, x, y, lu, vu, attrs):
        self.path, self.ds = path, None
        try:
            self._create(x, y, lu, vu, attrs)
        except BaseException as exc:
            self.discard()
            raise _failure(exc, path) from None

    def _create(self, x, y, lu, vu, attrs) -> None:
        import netCDF4

        check_room(self.path, 8 * (x.size + y.size), name=final_of_temp(self.path))
        self.ds = ds = netCDF4.Dataset(self.path, "w", format="NETCDF4")
        ds.Conventions = "CF-1.8"
        ds.title = "granpiv mass-weighted PIV velocity fields"
        for k, v in attrs.items():
            setattr(ds, k, _plain(v))
        ds.createDimension("time", None)
        ds.createDimension("y", y.size)
        ds.createDimension("x", x.size)
        t = ds.createVariable("time", "f8", ("time",))
        t.units, t.long_name, t.standard_name = "s", "time of the pair (midpoint)", "time"
        t.axis = "T"
        dt = ds.createVariable("dt", "f8", ("time",))
        dt.units, dt.long_name = "s", "time between the pair's two frames"
        for name, arr, axis, long in (
            ("x", x, "X", "window centre, right from the image's left edge"),
            ("y", y, "Y", "window centre, up from the image's bottom edge"),
        ):
            c = ds.createVariable(name, "f8", (name,))
            c[:] = arr
            c.units, c.long_name, c.axis = lu, long, axis
        ny, nx = y.size, x.size
        self.vars = {}
        for name, (long, units) in VARIABLES.items():
            dtype = "u1" if name == "valid" else "f4"
            fill = None if name == "valid" else np.float32(np.nan)
            var = ds.createVariable(
                name, dtype, ("time", "y", "x"), zlib=True, complevel=1, shuffle=True,
                chunksizes=(16, ny, nx), fill_value=fill,
            )  # fmt: skip
            var.units = units.format(v=vu, l=lu)
            var.long_name = long
            self.vars[name] = var
        self.vars["u"].standard_name = "x_velocity" if vu == "cm/s" else "x_velocity_px"
        self.vars["v"].standard_name = "y_velocity" if vu == "cm/s" else "y_velocity_px"
        self.vars["time"], self.vars["dt"] = t, dt
        self.n = 0

    def append(self, b: Mapping[str, np.ndarray]) -> None:
        k = len(b["time"])
        s = slice(self.n, self.n + k)
        try:
            _room(self.path, b, self.path)
            for name, var in self.vars.items():
                a = np.asarray(b[name])
                var[s] = a.astype(np.uint8) if name == "valid" else a
            self.ds.sync()
        except BaseException as exc:
            self.discard()
            raise _failure(exc, self.path) from None
        self.n += k

    def close(self) -> None:
        try:
            self.ds.close()
        except BaseException as exc:
            self.discard()
            raise _failure(exc, self.path) from None

    def discard(self) -> None:
        """Close the dataset after a failed write (atomic_output removes the file)."""
        import contextlib

        if self.ds is not None:
            with contextlib.suppress(Exception):
                self.ds.close()


class _MatFields:
    def __init__(self, path, x, y, lu, vu, attrs):
        self.path, self.x, self.y, self.lu, self.vu = path, x, y, lu, vu
        self.attrs = attrs
        self.blocks: dict[str, list] = {k: [] for k in ("u", "v", "valid", "mass", "time", "dt")}

    def append(self, b: Mapping[str, np.ndarray]) -> None:
        for k, store in self.blocks.items():
            store.append(np.asarray(b[k]))

    def close(self) -> None:
        from scipy.io import savemat

        cat = {k: np.concatenate(v) if v else np.zeros((0,)) for k, v in self.blocks.items()}
        n = cat["time"].size

        def cells(a, dtype):
            out = np.empty((n, 1), dtype=object)
            for i in range(n):
                out[i, 0] = np.asarray(a[i], dtype=dtype)
            return out

        xg, yg = np.meshgrid(self.x, self.y)
        data = {
            "x": xg,
            "y": yg,
            "u": cells(cat["u"], np.float64),
            "v": cells(cat["v"], np.float64),
            "typevector": cells(cat["valid"], np.float64),
            "mass": cells(cat["mass"], np.float64),
            "time": cat["time"].reshape(-1, 1),
            "dt": cat["dt"].reshape(-1, 1),
            "units": {
                "x": self.lu,
                "y": self.lu,
                "u": self.vu,
                "v": self.vu,
                "time": "s",
                "mass": "white px",
            },  # fmt: skip
            "granpiv": {k: _plain(v) for k, v in self.attrs.items()},
        }
        # uncompressed: an upper bound of what savemat writes
        try:
            _room(self.path, cat, self.path)
            with open(self.path, "wb") as f:
                savemat(f, data, do_compression=True, oned_as="column")
        except BaseException as exc:
            raise _failure(exc, self.path) from None

    def discard(self) -> None:
        """Nothing is on disk before close (atomic_output removes a half-written file)."""


def _room(growing: Path, block: Mapping[str, np.ndarray], path: Path) -> None:
    """Refuse a block the file-size limit or the disk would not hold (uncompressed size: an
    upper bound), before anything of it is written."""
    nbytes = sum(np.asarray(v).nbytes for v in block.values())
    try:
        check_room(growing, nbytes, name=final_of_temp(path))
    except OutputError as exc:
        raise OutputError(f"{exc}; {_KEPT}") from None


def _failure(exc: BaseException, path: Path) -> BaseException:
    """The one-line error of a failed write of ``path`` (Ctrl-C and bugs pass unchanged)."""
    shown = final_of_temp(path)
    if isinstance(exc, OutputError):
        reason = str(exc).split("; ")[0].split(": ", 1)[-1]
        return OutputError(f"cannot write {shown}: {reason}; {_KEPT}")
    err = write_failure(exc, shown)
    if err is not None:
        return err
    if isinstance(exc, OSError | RuntimeError) and not isinstance(exc, NotImplementedError):
        return OutputError(f"cannot write {shown}: {exc}; {_KEPT}")
    return exc

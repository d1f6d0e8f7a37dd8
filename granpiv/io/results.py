"""The HDF5 result file of one analysed video (DESIGN section 3).

Writing is crash-safe: everything goes to ``<out>.partial`` first, pairs are
appended (chunked, compressed) as they finish and the count of complete pairs
is recorded after each append, so an interrupted run keeps what it did and
``resume=True`` carries on from there.  Only :meth:`ResultWriter.finalize`
moves the file into place (``os.replace``, atomic on one file system): an
existing result is never damaged by a failed or interrupted run.

A second run writing the same result is refused at once (an ``fcntl.flock`` on
``.<out>.lock``, see :func:`granpiv.io.safe.output_lock`).  A full disk or a
file-size limit while writing raises one :class:`~granpiv.errors.OutputError`
line; the ``.partial`` then holds the pairs of the last complete block (HDF5 is
flushed after each) and is resumed once space is back.  ``resume=True`` also
checks that the input is the same (its SHA-256, :func:`granpiv.io.provenance.input_sha256`).

Every dataset carries a ``units`` attribute ("1" for dimensionless).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from granpiv._version import __version__
from granpiv.errors import FormatError, InputError, OutputError, deferred_interrupts
from granpiv.io.safe import abandon, check_room, output_lock, publish, write_failure

#: ``input_sha256`` of a writer whose input is still being hashed (:class:`ResultWriter`)
PENDING = "pending"
PAIR_CHUNK = 16  # pairs per HDF5 chunk along the time axis
GZIP_LEVEL = 1  # the /piv fields compress ~20x even so (mostly empty or smooth windows)
PIV_DATASETS = {
    # name: (dtype, units)
    "u": (np.float32, "cm/s"),
    "v": (np.float32, "cm/s"),
    "mass": (np.float32, "white px"),
    "weight": (np.float32, "white px"),
    "valid": (np.bool_, "1"),
    "peak_ratio": (np.float32, "1"),
}
SERIES = {
    "time": (np.float64, "s"),
    "dt": (np.float64, "s"),
    "E_T": (np.float64, "white px cm^2/s^2"),
}


def partial_path(out: str | Path) -> Path:
    """Where the unfinished result of ``out`` is kept."""
    out = Path(out)
    return out.with_name(out.name + ".partial")


def _h5py():
    import h5py

    return h5py


def _attr(value: Any) -> Any:
    if value is None:
        return "none"
    if isinstance(value, tuple | list):
        return np.asarray(value, dtype=np.float64)
    return value


class ResultWriter:
    """Writes one result file; see the module docstring for the guarantees.

    Parameters
    ----------
    out : path
        Final result path.
    fingerprint : str
        Identifies the run (input, options, config); a resumed run must match.
    resume : bool
        Continue an existing ``.partial`` with the same fingerprint.
    root_attrs : mapping
        Stored on ``/`` (granpiv_version and created are added).
    input_sha256 : str, optional
        Content hash of the input; a resumed ``.partial`` must hold the same.  ``PENDING``:
        not known yet (a new run hashes the input while its pairs are stored; it is set with
        :meth:`set_input_sha256` before :meth:`finalize`, and a ``.partial`` left without it
        is not resumed: its input cannot be checked).
    overwrite : bool
        May :meth:`finalize` replace an existing ``out`` (default True: the caller has
        checked with :func:`granpiv.io.safe.check_output`; False never replaces a file that
        appeared during the run).
    """

    def __init__(
        self,
        out: str | Path,
        *,
        fingerprint: str,
        resume: bool = False,
        root_attrs: Mapping[str, Any] | None = None,
        input_sha256: str | None = None,
        overwrite: bool = True,
    ) -> None:
        self.out = Path(out)
        self.tmp = partial_path(self.out)
        if not self.out.parent.is_dir():
            raise InputError(f"output folder does not exist: {self.out.parent}")
        self._file = None
        self._hash_future = None
        self._piv_cache = None  # (file, datasets) of _piv_datasets
        self.overwrite = overwrite
        self._lock = output_lock(self.out)
        try:
            with self._guard():
                self._open(fingerprint, resume, root_attrs, input_sha256)
        except BaseException:
            self._lock.release()
            raise

    @contextlib.contextmanager
    def _guard(self):
        """Turn a failed write (full disk, file-size limit, read-only folder) into one
        ``OutputError``; the HDF5 file is then abandoned, not closed (see
        :func:`granpiv.io.safe.abandon`)."""
        try:
            with deferred_interrupts():  # Ctrl-C waits for the write (no half attribute)
                yield
        except OutputError as exc:  # check_room refused before writing: the file is whole
            if self.tmp.exists() and self._file is not None:
                raise OutputError(f"{exc}; {self.pairs_done} pairs are kept in {self.tmp}: "
                                  "free space and rerun with --resume") from None  # fmt: skip
            raise
        except (OSError, RuntimeError, ValueError) as exc:
            err = write_failure(exc, self.tmp)
            if err is None:
                raise
            if self._file is not None:
                abandon(self._file)
                self._file = None
            if self.tmp.exists():
                err = type(err)(f"{err}; the pairs stored so far are kept in {self.tmp}: free "
                                "space and rerun with --resume")  # fmt: skip
            raise err from None

    def _open(self, fingerprint, resume, root_attrs, input_sha256) -> None:
        h5py = _h5py()
        f = None
        self.resumed_from = 0
        if resume and self.tmp.exists():
            try:
                # checked read-only first: a refused resume leaves the .partial byte-identical
                with h5py.File(self.tmp, "r") as ro:
                    _check_readable(ro, int(ro.attrs.get("pairs_done", 0)))
                    stored = ro.attrs.get("input_sha256", None)
                    stored_fp = ro.attrs.get("fingerprint", "")
                if stored == PENDING:  # killed before its input was hashed: start over
                    f = None
                elif (input_sha256 is None or stored is None or stored == input_sha256) and (
                    stored_fp == fingerprint
                ):
                    f = h5py.File(self.tmp, "r+")
                else:
                    f = _Refused()
            except (OSError, KeyError, ValueError, RuntimeError):
                # a run killed in the middle of a write can leave the partial file damaged
                # (HDF5 is not crash-safe: a chunk being rewritten, say); it holds nothing that
                # cannot be recomputed, so start over
                if f is not None:
                    f.close()
                f = None
        if f is not None:
            if input_sha256 is not None and stored is not None and stored != input_sha256:
                raise InputError(
                    f"cannot resume: the input changed since {self.tmp} was started (its "
                    "content hash differs); run without --resume to start again"
                )
            if stored_fp != fingerprint:
                raise InputError(
                    f"cannot resume: {self.tmp} was made from other input, options or config; "
                    "run without --resume to start again"
                )
            self._file = f
            done = int(f.attrs.get("pairs_done", 0))
            self.resumed_from = done
            if "piv" in f:
                for name in list(PIV_DATASETS) + list(SERIES):
                    if name in f["piv"]:
                        f["piv"][name].resize(done, axis=0)
            for grp in ("energy", "jamming", "decay", "distributions", "geometry", "montage"):
                if grp in f:
                    del f[grp]
        else:
            if self.tmp.exists():
                self.tmp.unlink()
            f = h5py.File(self.tmp, "w")
            f.attrs["fingerprint"] = fingerprint
            if input_sha256 is not None:
                f.attrs["input_sha256"] = input_sha256
            f.attrs["pairs_done"] = 0
            f.attrs["granpiv_version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            for k, v in (root_attrs or {}).items():
                f.attrs[k] = _attr(v)
            self._file = f

    @property
    def file(self):
        return self._file

    def hash_later(self, future) -> None:
        """Store the input's content hash when ``future`` (a ``concurrent.futures.Future``
        of it) is done: checked before each block of pairs is appended, so the block's flush
        writes it too (see :meth:`set_input_sha256`)."""
        self._hash_future = future

    def take_hash(self) -> None:
        """Store the hash of :meth:`hash_later` if it is done (and did not fail)."""
        fut = self._hash_future
        if fut is not None and fut.done() and fut.exception() is None:
            self._hash_future = None
            self.set_input_sha256(fut.result())

    def set_input_sha256(self, digest: str | None) -> None:
        """The input's content hash, once known (a writer made with ``PENDING``); None: the
        input has none (frames in memory)."""
        with self._guard():
            if digest is not None:
                self._file.attrs["input_sha256"] = str(digest)
            elif "input_sha256" in self._file.attrs:
                del self._file.attrs["input_sha256"]

    @property
    def pairs_done(self) -> int:
        """Number of complete pairs already stored."""
        return int(self._file.attrs["pairs_done"])

    def write_frames(self, time: np.ndarray, attrs: Mapping[str, Any]) -> None:
        """``/frames``: the analysed frames' times and the video's attributes."""
        with self._guard():
            check_room(self.tmp, np.asarray(time).nbytes)
            self._write_frames(time, attrs)
            self._file.flush()

    def _write_frames(self, time, attrs) -> None:
        f = self._file
        if "frames" in f:
            del f["frames"]
        g = f.create_group("frames")
        d = g.create_dataset("time", data=np.asarray(time, dtype=np.float64))
        d.attrs["units"] = "s"
        for k, v in attrs.items():
            g.attrs[k] = _attr(v)

    def init_piv(
        self,
        x_cm: np.ndarray,
        y_cm: np.ndarray,
        *,
        length_units: str = "cm",
        velocity_units: str = "cm/s",
    ) -> None:
        """Create the appendable ``/piv`` datasets for a grid (no-op when resuming).

        ``time``, ``y`` and ``x`` are HDF5 dimension scales attached to the fields' axes, so
        netCDF tools (xarray with ``engine="h5netcdf", group="piv"``) see named dimensions.
        ``granpiv piv`` without a known scale stores px and px/s (``length_units``,
        ``velocity_units``).
        """
        with self._guard():
            check_room(self.tmp, 8 * (np.size(x_cm) + np.size(y_cm)))
            self._init_piv(x_cm, y_cm, length_units, velocity_units)
            self._file.flush()

    def _init_piv(self, x_cm, y_cm, length_units, velocity_units) -> None:
        f = self._file
        if "piv" in f:
            g = f["piv"]
            if g["x"].shape != (np.size(x_cm),) or g["y"].shape != (np.size(y_cm),):
                raise InputError("cannot resume: the PIV grid differs from the stored one")
            return
        g = f.create_group("piv")
        for name, arr in (("x", x_cm), ("y", y_cm)):
            d = g.create_dataset(name, data=np.asarray(arr, dtype=np.float64))
            d.attrs["units"] = length_units
        ny, nx = np.size(y_cm), np.size(x_cm)
        for name, (dtype, units) in PIV_DATASETS.items():
            d = g.create_dataset(
                name,
                shape=(0, ny, nx),
                maxshape=(None, ny, nx),
                dtype=dtype,
                chunks=(PAIR_CHUNK, ny, nx),
                compression="gzip",
                compression_opts=GZIP_LEVEL,
                shuffle=True,
            )
            d.attrs["units"] = velocity_units if units == "cm/s" else units
        for name, (dtype, units) in SERIES.items():
            d = g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(256,))
            d.attrs["units"] = units
        for name in ("time", "y", "x"):  # dimension scales (issue 10)
            g[name].make_scale(name)
        for name in PIV_DATASETS:
            for axis, scale in enumerate(("time", "y", "x")):
                g[name].dims[axis].attach_scale(g[scale])
        for name in SERIES:
            if name != "time":
                g[name].dims[0].attach_scale(g["time"])
        g["time"].attrs["note"] = "pair time: midpoint of its two frames' times"
        g["E_T"].attrs["note"] = "sum over windows of 1/2 weight |v|^2"

    def append_pairs(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Append a block of consecutive pairs and record them as complete.

        ``arrays`` holds every name of ``PIV_DATASETS`` (shape (k, ny, nx)) and
        ``SERIES`` (shape (k,)), in the stored units.
        """
        with self._guard():
            # uncompressed size: an upper bound of what the block adds
            check_room(self.tmp, sum(np.asarray(v).nbytes for v in arrays.values()))
            self.take_hash()
            self._append_pairs(arrays)

    def _append_pairs(self, arrays) -> None:
        k = None
        for name, (d, layout) in self._piv_datasets().items():
            a = np.asarray(arrays[name])
            if k is None:
                k = a.shape[0]
            n0 = d.shape[0]
            d.resize(n0 + k, axis=0)
            n = _write_whole_chunks(d, a, n0, layout)
            if n < n0 + k:  # what is left (a last, partial chunk) through h5py's filters
                d[n : n0 + k] = a[n - n0 :]
        self._file.attrs["pairs_done"] = self.pairs_done + int(k)
        self._file.flush()

    def _piv_datasets(self) -> dict:
        """name -> ``(dataset, layout)`` of ``/piv``'s appended datasets, looked up once per
        open file (h5py's lookups and filter queries, Python under the GIL, cost ~3 ms of
        the main thread a block); ``layout`` is :func:`_direct_layout`'s, None for a series."""
        if self._piv_cache is None or self._piv_cache[0] is not self._file:
            g = self._file["piv"]
            ds = {n: g[n] for n in (*PIV_DATASETS, *SERIES)}
            layouts = {
                n: (d, _direct_layout(d) if n in PIV_DATASETS else None) for n, d in ds.items()
            }
            self._piv_cache = (self._file, layouts)
        return self._piv_cache[1]

    def write_group(
        self,
        name: str,
        datasets: Mapping[str, tuple[np.ndarray, str]],
        attrs: Mapping[str, Any] | None = None,
    ) -> None:
        """Write a finished group: ``datasets`` maps name -> (array, units)."""
        with self._guard():
            check_room(self.tmp, sum(np.asarray(a).nbytes for a, _ in datasets.values()))
            self._write_group(name, datasets, attrs)

    def _write_group(self, name, datasets, attrs) -> None:
        f = self._file
        if name in f:
            del f[name]
        g = f.create_group(name)
        for key, (arr, units) in datasets.items():
            arr = np.asarray(arr)
            big = arr.ndim >= 2 and arr.size > 4096
            d = g.create_dataset(
                key, data=arr, compression="gzip" if big else None, chunks=True if big else None
            )
            d.attrs["units"] = units
        for k, v in (attrs or {}).items():
            g.attrs[k] = _attr(v)

    def set_root_attrs(self, attrs: Mapping[str, Any]) -> None:
        with self._guard():
            for k, v in attrs.items():
                self._file.attrs[k] = _attr(v)

    def finalize(self) -> Path:
        """Mark complete, close and move into place; returns the final path."""
        if self._file.attrs.get("input_sha256") == PENDING:
            raise RuntimeError("ResultWriter.finalize: the input's hash was never set")
        try:
            with self._guard():
                self._file.attrs["complete"] = True
                self._file.close()
                self._file = None
                publish(self.tmp, self.out, overwrite=self.overwrite)
        finally:
            self._lock.release()
        return self.out

    def close(self) -> None:
        """Close without finishing (the ``.partial`` stays for ``resume``)."""
        try:
            if self._file is not None:
                with self._guard():
                    try:
                        self._file.flush()
                    finally:
                        if self._file is not None:
                            self._file.close()
                            self._file = None
        finally:
            self._lock.release()


class _Refused:
    """Stands for a ``.partial`` that will not be resumed (never opened for writing)."""

    def close(self) -> None:
        return None


#: bytes of decompressed chunks each dataset of an open result keeps (HDF5's default, 1 MiB,
#: holds no ``/piv`` chunk of a 1200^2 video — 16 pairs of 149 x 149 float32 are 1.4 MB — so
#: reading pairs one by one decompressed each chunk up to 16 times)
READ_CHUNK_CACHE = 8 * 2**20


def open_result(path: str | Path):
    """Open a finished result file read-only (an ``h5py.File``).

    Raises
    ------
    FormatError
        Not an HDF5 file, not a granpiv result, or not complete.
    """
    h5py = _h5py()
    p = Path(path)
    if not p.exists():
        raise InputError(f"result file not found: {p}")
    try:
        f = h5py.File(p, "r", rdcc_nbytes=READ_CHUNK_CACHE)
    except OSError as exc:
        raise FormatError(f"{p} is not an HDF5 file ({exc})") from None
    if "granpiv_version" not in f.attrs or not f.attrs.get("complete", False):
        f.close()
        raise FormatError(f"{p} is not a complete granpiv result file")
    return f


#: root attributes naming where a result came from (granpiv.pipeline.analyze_video writes them)
PROVENANCE_KEYS = (
    "input",
    "input_sha256",
    "granpiv_version",
    "vcs_revision",
    "pipeline_revision",
    "host",
    "pid",
    "started_utc",
    "finished_utc",
    "binarize_level",
    "camera_model",
    "camera_serial",
    "exposure_s",
    "trigger_time",
)


def plain_attr(v: Any) -> Any:
    """An HDF5 attribute as Python: bytes -> str, numpy scalars and 0-d arrays -> Python
    numbers; other arrays stay arrays."""
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray):
        return v.item() if v.ndim == 0 else v
    if isinstance(v, np.generic):
        return v.item()
    return v


def provenance(f) -> dict:
    """The provenance attributes of a result (open ``h5py.File``), JSON-safe: absent or
    unknown ones are None (files written before they were recorded lack most)."""
    out = {}
    for k in PROVENANCE_KEYS:
        v = plain_attr(f.attrs.get(k))
        if v == "none" or (isinstance(v, float) and not np.isfinite(v)):
            v = None
        out[k] = v
    return out


# --------------------------------------------------------------------------- reading back
# The groups this module writes (/piv, /frames, the root's attributes) are read here; the
# stages' groups by their result classes (granpiv.analysis.stages), all of them together by
# granpiv.analysis.results.read_result.


@dataclass(frozen=True)
class PivSeries:
    """``/piv``'s grid and per-pair series (small); the fields of a pair: :func:`read_piv_pair`.

    Attributes
    ----------
    x, y : ndarray of shape (nx,), (ny,), cm (px for ``granpiv piv`` without a scale)
        Window centres, y up from the bottom edge.
    time, dt, E_T : ndarray of shape (n_pairs,)
        Pair time (s, the video's clock), the pair's interval (s) and its energy.
    """

    x: np.ndarray
    y: np.ndarray
    time: np.ndarray
    dt: np.ndarray
    E_T: np.ndarray

    @property
    def n_pairs(self) -> int:
        return int(self.time.shape[0])


@dataclass(frozen=True)
class PivPair:
    """One pair's fields of ``/piv`` (arrays of shape (ny, nx), the :data:`PIV_DATASETS`)."""

    u: np.ndarray
    v: np.ndarray
    mass: np.ndarray
    weight: np.ndarray
    valid: np.ndarray
    peak_ratio: np.ndarray


@dataclass(frozen=True)
class FramesInfo:
    """``/frames``: the analysed frames' times (s) and the video's facts (pipeline writes
    width, height, count, first, fps, bit_depth; ``attrs`` holds them all)."""

    time: np.ndarray
    width: int
    height: int
    first: int
    fps: float
    bit_depth: int
    attrs: dict


@dataclass(frozen=True)
class RunInfo:
    """The root attributes of a result that are not provenance (:func:`provenance`).

    ``config`` is the effective configuration (``config_effective``, parsed; None when the
    result is older than that attribute, or it is not JSON); ``warnings`` [] for results
    older than issue 10; ``input_sha256``, ``campaign_label``, ``input`` None when absent.
    """

    px_per_cm: float
    frame_range: tuple[int, int]
    config: dict | None
    notes: list
    warnings: list
    input: str | None
    granpiv_version: str | None
    campaign_label: str | None
    input_sha256: str | None


def read_piv(f) -> PivSeries:
    """``/piv``'s grid and series of an open result (``h5py.File``)."""
    g = f["piv"]
    return PivSeries(**{k: g[k][()] for k in ("x", "y", *SERIES)})


def read_piv_fields(f, pairs, names: tuple[str, ...] = ("u", "v")) -> dict[str, np.ndarray]:
    """The fields ``names`` of the pairs ``pairs`` of ``/piv``, each ``(len(pairs), ny, nx)``
    in the order given (one read per dataset)."""
    g = f["piv"]
    idx = np.asarray(pairs, dtype=int).ravel()
    if idx.size == 0:
        return {k: np.zeros((0, *g[k].shape[1:]), g[k].dtype) for k in names}
    uniq, back = np.unique(idx, return_inverse=True)
    return {k: g[k][uniq.tolist()][back] for k in names}


def read_piv_pair(f, i: int) -> PivPair:
    """Pair ``i``'s fields of ``/piv`` (only that pair is read)."""
    g = f["piv"]
    return PivPair(**{k: g[k][i] for k in PIV_DATASETS})


def read_frames(f) -> FramesInfo:
    """``/frames`` of an open result (absent attributes: 0, or NaN for the fps)."""
    g = f["frames"]
    a = {k: plain_attr(v) for k, v in g.attrs.items()}
    return FramesInfo(
        time=g["time"][()],
        width=int(a.get("width", 0)),
        height=int(a.get("height", 0)),
        first=int(a.get("first", 0)),
        fps=float(a.get("fps", float("nan"))),
        bit_depth=int(a.get("bit_depth", 0)),
        attrs=a,
    )


def read_run_info(f) -> RunInfo:
    """The root attributes of an open result (see :class:`RunInfo`)."""
    import json

    a = f.attrs
    try:
        cfg = json.loads(plain_attr(a["config_effective"]))
    except (KeyError, json.JSONDecodeError):
        cfg = None

    def text(key):
        v = plain_attr(a.get(key))
        return None if v is None else str(v)

    return RunInfo(
        px_per_cm=float(a.get("px_per_cm", float("nan"))),
        frame_range=tuple(int(x) for x in a.get("frame_range", (0, 0))),
        config=cfg,
        notes=json.loads(plain_attr(a.get("notes", "[]"))),
        warnings=json.loads(plain_attr(a.get("warnings", "[]"))),
        input=text("input"),
        granpiv_version=text("granpiv_version"),
        campaign_label=text("campaign_label"),
        input_sha256=text("input_sha256"),
    )


def _direct_layout(d) -> tuple[int, np.dtype] | None:
    """``(pairs a chunk, dtype)`` of an appended dataset whose chunks
    :func:`_write_whole_chunks` can write (byte shuffle + gzip, whole frames a chunk), else
    None (e.g. a file of another version: h5py's filters then)."""
    plain = d.compression == "gzip" and d.shuffle and not d.fletcher32 and not d.scaleoffset
    if not plain or d.chunks is None or d.chunks[1:] != d.shape[1:]:
        return None
    return d.chunks[0], d.dtype


def _write_whole_chunks(d, a: np.ndarray, n: int, layout: tuple | None) -> int:
    """Write the whole chunks of block ``a`` (pairs ``n, n + 1, ...``) of dataset ``d``
    compressed here (byte shuffle + deflate, as the dataset's filters would) with
    ``write_direct_chunk``; returns the index of the first pair not written.  ``layout``:
    :func:`_direct_layout` of ``d`` (None: nothing is written here, h5py's filters then).

    h5py holds Python's GIL while its filters compress, which would stall the PIV threads
    for ~2 ms a pair; the shuffle kernel and the deflate release it, so compressing here lets
    them run.
    """
    if layout is None:
        return n
    c, dtype = layout
    first = -(-n // c) * c  # the first chunk boundary at or after n
    if first != n:
        return n  # (a block not on a chunk boundary: h5py's filters)
    arr = np.ascontiguousarray(a, dtype=dtype)
    while n + c <= first + len(arr):
        block = arr[n - first : n - first + c]
        d.id.write_direct_chunk((n, 0, 0), _deflate(_shuffled(block)))
        n += c
    return n


def _shuffled(block: np.ndarray) -> np.ndarray:
    """The bytes of C-contiguous ``block`` as HDF5's shuffle filter orders them: every
    element's first byte, then every second byte, ... (uint8, 1-D)."""
    flat = block.reshape(-1).view(np.uint8)
    size = block.dtype.itemsize
    if size == 1:
        return flat
    if size == 4:
        from granpiv.io import _kernels

        out = np.empty_like(flat)
        _kernels.shuffle4(flat, out)
        return out
    return flat.reshape(-1, size).T.copy().reshape(-1)


def _deflate(raw: np.ndarray) -> bytes:
    """``raw`` as a zlib stream (what HDF5's gzip filter inflates).  With ISA-L's
    ``isal`` installed, its level 1 (~6x faster here, ~10 % larger); else zlib's
    run-length matching (Z_RLE: still plain deflate, 15 % faster and smaller here than
    its level 1).  Both release the GIL."""
    try:
        from isal import isal_zlib
    except ImportError:
        import zlib

        z = zlib.compressobj(GZIP_LEVEL, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
        return z.compress(raw) + z.flush()
    return isal_zlib.compress(raw, 1)


def _check_readable(f, done: int) -> None:
    """Read back every stored pair of ``/piv`` (chunk by chunk, memory bounded); raises what
    h5py raises on damaged data."""
    g = f.get("piv")
    if g is None or done == 0:
        return
    for name in list(PIV_DATASETS) + list(SERIES):
        d = g[name]
        if d.shape[0] < done:
            raise ValueError(f"/piv/{name} holds {d.shape[0]} pairs, {done} recorded")
        step = d.chunks[0] if d.chunks else done
        # the chunk holding pair done - 1 may extend past it: it is read whole and rewritten
        for s in range(0, min(d.shape[0], -(-done // step) * step), step):
            d[s : min(s + step, d.shape[0])]

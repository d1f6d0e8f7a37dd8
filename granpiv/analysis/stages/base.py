"""The stage protocol, the blocks of pairs fed to stages, typed results and the run context.

A stage turns the PIV stream of one video into one group of the result file:

1. ``prepare(context)`` once, before the first pair (the :class:`RunContext` holds the
   source, the frame times, t0, the contact scan, the settings and the results of the
   stages before it);
2. ``add_pairs(block)`` for every :class:`PairBlock`, in order, while the PIV streams (a
   resumed run first replays the pairs already stored, so every stage sees every pair once);
3. ``conclude()`` once, after the last pair, returning a :class:`StageResult` (or None).

A result is a dataclass whose fields are marked :func:`dataset` or :func:`attribute`: it
knows its HDF5 group (``GROUP``), writes itself (:meth:`StageResult.write`) and reads itself
back (:meth:`StageResult.read`), so the report, the figures and later tools read results
through the same class that wrote them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from granpiv.io.results import plain_attr


@dataclass(frozen=True)
class PairBlock:
    """Consecutive frame pairs ``start .. start + len(time) - 1`` as stored in ``/piv``.

    Attributes
    ----------
    start : int
        Index of the first pair (0 = the first pair of the analysed range).
    time : ndarray of shape (k,), s
        Pair times (midpoint of the two frames), absolute (not from t0).
    E_T : ndarray of shape (k,), white px cm^2/s^2
    u, v : ndarray of shape (k, ny, nx), cm/s, float32 (NaN where no mass)
    weight : ndarray of shape (k, ny, nx), white px, float32
    x, y : ndarray of shape (nx,), (ny,), cm
        Window centres (y up from the bottom edge).
    """

    start: int
    time: np.ndarray
    E_T: np.ndarray
    u: np.ndarray
    v: np.ndarray
    weight: np.ndarray
    x: np.ndarray
    y: np.ndarray

    @property
    def stop(self) -> int:
        return self.start + len(self.time)


@dataclass
class RunContext:
    """What every stage may know about the run (no long positional argument lists).

    Attributes
    ----------
    source : FrameSource
        The open video.
    first : int
        Index of the first analysed frame.
    times : ndarray of shape (n,), s
        Times of the analysed frames ``first .. first + n - 1``.
    t0 : float
        Time of the first contact (s); ``t0_frame`` its frame index.
    contact : ContactScan
        The clusters before contact (:func:`granpiv.analysis.stages.contact.scan_contact`).
    px_per_cm : float
    settings : AnalysisSettings
        The checked configuration (:class:`granpiv.analysis.settings.AnalysisSettings`).
    binarize : callable
        frame -> binary frame, at the video's level (as the PIV saw it).
    read_pairs : callable (lo, hi, names) -> dict of arrays
        Stored pairs ``lo:hi`` read back (for a stage that needs pairs it saw before it
        could use them: memory stays bounded).
    notes : list of str
        Caveats stored in the result's ``notes`` attribute, in order.
    results : dict
        Results of the stages concluded so far, by stage name.
    shared : dict
        Values a stage publishes for later stages while the PIV streams
        (e.g. ``"cluster_speeds"`` once the last pre-contact pair is seen).
    """

    source: Any
    first: int
    times: np.ndarray
    t0: float
    t0_frame: int
    contact: Any
    px_per_cm: float
    settings: Any
    binarize: Callable[[np.ndarray], np.ndarray]
    read_pairs: Callable[[int, int, tuple[str, ...]], dict[str, np.ndarray]]
    notes: list[str] = field(default_factory=list)
    results: dict[str, Any] = field(default_factory=dict)
    shared: dict[str, Any] = field(default_factory=dict)

    @property
    def pair_time(self) -> np.ndarray:
        """Absolute time of every pair, s, shape (n - 1,) (as stored in ``/piv/time``)."""
        return 0.5 * (self.times[:-1] + self.times[1:])

    @property
    def t(self) -> np.ndarray:
        """Pair times from t0, s, shape (n - 1,)."""
        return self.pair_time - self.t0

    @property
    def n_pairs(self) -> int:
        return self.times.size - 1

    def read_blocks(
        self, lo: int, hi: int, names: tuple[str, ...], block: int = 64
    ) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """Stored pairs ``lo:hi`` in blocks: ``(start, {name: array})``."""
        for s in range(lo, hi, block):
            yield s, self.read_pairs(s, min(s + block, hi), names)


@runtime_checkable
class Stage(Protocol):
    """One analysis stage (see the module docstring)."""

    #: the stage's name: its result is ``context.results[name]``
    name: str

    def prepare(self, context: RunContext) -> None: ...

    def add_pairs(self, block: PairBlock) -> None: ...

    def conclude(self) -> StageResult | None: ...


class PairStage:
    """A convenient base: keeps the context; stages that need no pairs or no preparation
    inherit the empty methods."""

    name = "stage"

    def prepare(self, context: RunContext) -> None:
        self.ctx = context

    def add_pairs(self, block: PairBlock) -> None:
        return None

    def conclude(self) -> StageResult | None:
        return None


# --------------------------------------------------------------------------- typed results


_REQUIRED = object()


def dataset(units: str, name: str | None = None, *, missing: Any = _REQUIRED) -> Any:
    """A result field stored as a dataset of the group (with its ``units`` attribute);
    ``missing`` as for :func:`attribute` (a dataset added after result files were written)."""
    return field(metadata={"kind": "dataset", "units": units, "name": name, "missing": missing})


class Like:
    """``missing=Like("t_jam")``: an absent attribute reads as the named field's value."""

    def __init__(self, other: str) -> None:
        self.other = other


def attribute(name: str | None = None, *, missing: Any = _REQUIRED) -> Any:
    """A result field stored as an attribute of the group.

    ``missing``: what :meth:`StageResult.read` gives when the attribute is absent (result
    files written before it was added), a value or :class:`Like` (another field's value);
    without it an absent attribute is an error (``KeyError``).
    """
    return field(metadata={"kind": "attribute", "name": name, "missing": missing})


def datasets_named(prefix: str, units: str) -> Any:
    """A dict field stored as one dataset per key, named ``prefix + format(key, "g")``."""
    return field(metadata={"kind": "prefixed", "units": units, "name": prefix})


@dataclass
class StageResult:
    """Base of the typed results: fields marked with :func:`dataset`, :func:`attribute` or
    :func:`datasets_named`; ``GROUP`` is the HDF5 group they are written to."""

    GROUP: ClassVar[str] = ""

    def to_group(self) -> tuple[dict[str, tuple[np.ndarray, str]], dict[str, Any]]:
        """``(datasets, attrs)``: ``{name: (array, units)}`` and ``{name: value}``."""
        data: dict[str, tuple[np.ndarray, str]] = {}
        attrs: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            meta, value = f.metadata, getattr(self, f.name)
            key = meta.get("name") or f.name
            if meta.get("kind") == "dataset":
                data[key] = (value, meta["units"])
            elif meta.get("kind") == "prefixed":
                for p, arr in value.items():
                    data[f"{key}{p:g}"] = (arr, meta["units"])
            elif meta.get("kind") == "attribute":
                attrs[key] = value
        return data, attrs

    def write(self, writer) -> None:
        """Write the group with a :class:`granpiv.io.results.ResultWriter`."""
        data, attrs = self.to_group()
        writer.write_group(self.GROUP, data, attrs)

    @classmethod
    def read(cls, file: Mapping) -> StageResult:
        """The result as stored in an open result file (``h5py.File``)."""
        g = file[cls.GROUP]
        values = {}
        for f in dataclasses.fields(cls):
            meta = f.metadata
            key = meta.get("name") or f.name
            if meta.get("kind") == "dataset":
                if key in g or meta["missing"] is _REQUIRED:
                    values[f.name] = g[key][()]
            elif meta.get("kind") == "prefixed":
                values[f.name] = {float(k[len(key) :]): g[k][()] for k in g if k.startswith(key)}
            elif meta.get("kind") == "attribute":
                if key in g.attrs or meta["missing"] is _REQUIRED:
                    values[f.name] = plain_attr(g.attrs[key])
        for f in dataclasses.fields(cls):  # absent optional fields (older files)
            missing = f.metadata.get("missing", _REQUIRED)
            if f.name not in values and missing is not _REQUIRED:
                values[f.name] = values[missing.other] if isinstance(missing, Like) else missing
        return cls(**values)

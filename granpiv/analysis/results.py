"""A finished result file read back whole, through the classes that wrote it.

:func:`read_result` gives a :class:`Results`: one typed field per stage
(:mod:`granpiv.analysis.stages`: ``.energy``, ``.geometry``, ``.jamming``, ``.decay``,
``.distributions``, ``.montage``), the ``/piv`` grid and series, ``/frames``, the root
attributes and the provenance (:mod:`granpiv.io.results`, which writes those).  The report,
the figures, the campaign, the twin and validate read results this way, so no module names a
group or dataset of the file but the class that writes it (``tests/test_result_access.py``).

Results written by older granpiv versions read as the current code has always read them:
the jamming attributes ``t_jam_definition``, ``t_jam_share`` and ``t_jam_front`` (added
2026-12-20) read as "share", ``t_jam`` and None (not recorded) when absent; the root's
``warnings`` as [] and ``config_effective`` as None (:class:`granpiv.io.results.RunInfo`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.analysis.stages import (
    DecayResult,
    DistributionsResult,
    EnergyResult,
    GeometryResult,
    JammingResult,
    MontageResult,
)
from granpiv.io.results import FramesInfo, PivSeries, RunInfo

#: the stage results of one video's result file, by field of :class:`Results`
STAGE_RESULTS = {
    "energy": EnergyResult,
    "geometry": GeometryResult,
    "jamming": JammingResult,
    "decay": DecayResult,
    "distributions": DistributionsResult,
    "montage": MontageResult,
}


@dataclass(frozen=True)
class Results:
    """One video's finished result (see the module docstring).

    ``montage_u``, ``montage_v``: the PIV fields (cm/s) of the montage's few pairs, shape
    (k, ny, nx), read from ``path`` when first used (a summary does not need them).
    """

    path: Path | None
    energy: EnergyResult
    geometry: GeometryResult
    jamming: JammingResult
    decay: DecayResult
    distributions: DistributionsResult
    montage: MontageResult
    piv: PivSeries
    frames: FramesInfo
    run: RunInfo
    provenance: dict = field(repr=False)

    @cached_property
    def _montage_fields(self) -> dict[str, np.ndarray]:
        from granpiv.io.results import open_result, read_piv_fields

        if self.path is None:
            raise ValueError("a result read from an unnamed file has no montage fields")
        with open_result(self.path) as f:
            return read_piv_fields(f, self.montage.pair_index, ("u", "v"))

    @property
    def montage_u(self) -> np.ndarray:
        return self._montage_fields["u"]

    @property
    def montage_v(self) -> np.ndarray:
        return self._montage_fields["v"]

    @property
    def px_per_cm(self) -> float:
        return self.run.px_per_cm

    @property
    def config(self) -> dict | None:
        """The effective configuration the result was made with (None if not recorded)."""
        return self.run.config

    @cached_property
    def summary(self) -> dict:
        """:func:`summary` of this result."""
        return summary(self)


def is_video_result(f) -> bool:
    """Whether an open result file holds every stage's group (a result of one video)."""
    return all(cls.GROUP in f for cls in STAGE_RESULTS.values())


def read_result(source: Any) -> Results:
    """A finished result, read whole (small arrays: the per-pair series, not the fields).

    ``source``: a path (opened with :func:`granpiv.io.results.open_result`, which refuses an
    incomplete or foreign file) or an open ``h5py.File``.  A result missing a stage's group
    raises ``KeyError`` (as reading it by name did).
    """
    from granpiv.io.results import open_result

    if isinstance(source, str | Path):
        with open_result(source) as f:
            return _read(f, Path(source))
    return _read(source, Path(source.filename) if hasattr(source, "filename") else None)


def _read(f, path: Path | None) -> Results:
    from granpiv.io.results import provenance, read_frames, read_piv, read_run_info

    stages = {name: cls.read(f) for name, cls in STAGE_RESULTS.items()}
    return Results(
        path=path,
        **stages,
        piv=read_piv(f),
        frames=read_frames(f),
        run=read_run_info(f),
        provenance=provenance(f),
    )


def _f(x) -> float | None:
    v = float(x)
    return v if np.isfinite(v) else None


def _pair(x) -> list:
    return [_f(v) for v in np.asarray(x, dtype=np.float64).ravel()[:2]]


def summary(source: Any) -> dict:
    """The summary of a result (a :class:`Results`, an open ``h5py.File`` or a path),
    JSON-safe (NaN becomes None).

    Keys: ``t0, E0, E0_std, t0_energy, t_jam, t_jam_front, t_jam_definition,
    sigma_exponent, sigma_exponent_ci,
    preferred_density_exponent, prediction_rms_log, gamma, gamma_ci,
    gamma_fit_range, phi0, a_cm, b_cm, v0_cm_s, front_speed_cm_s, n_pairs,
    tails`` (per distribution time: ``time, exp_slope_vx, exp_slope_vy,
    kurtosis_vx, kurtosis_vy``), ``notes``, ``warnings`` (a list of sentences) and
    ``provenance``.  Times in s (t0 on the video's clock, t0_energy and t_jam from t0),
    speeds in cm/s, lengths in cm.
    """
    r = source if isinstance(source, Results) else read_result(source)
    en, jm, dc, di = r.energy, r.jamming, r.decay, r.distributions
    exps = np.asarray(jm.density_exponents).ravel()
    rms = np.asarray(jm.prediction_rms_log).ravel()
    tails = [
        {
            "time": _f(t),
            "exp_slope_vx": _f(di.exp_slope_vx[i]),
            "exp_slope_vy": _f(di.exp_slope_vy[i]),
            "kurtosis_vx": _f(di.kurtosis_vx[i]),
            "kurtosis_vy": _f(di.kurtosis_vy[i]),
        }
        for i, t in enumerate(di.times)
    ]
    return {
        "t0": _f(en.t0),
        "E0": _f(en.E0),
        "E0_std": _f(en.E0_std),
        "t0_energy": _f(en.t0_energy),
        "t_jam": _f(jm.t_jam),
        "t_jam_front": None if jm.t_jam_front is None else _f(jm.t_jam_front),
        "t_jam_definition": str(jm.t_jam_definition),
        "sigma_exponent": _f(jm.exponent),
        "sigma_exponent_ci": _pair(jm.exponent_ci),
        "preferred_density_exponent": _f(jm.preferred_density_exponent),
        "prediction_rms_log": {f"{p:g}": _f(v) for p, v in zip(exps, rms, strict=False)},
        "gamma": _f(dc.gamma),
        "gamma_ci": _pair(dc.gamma_ci),
        "gamma_fit_range": _pair(dc.fit_range),
        "phi0": _f(jm.phi0),
        "a_cm": _f(jm.a),
        "b_cm": _f(jm.b),
        "v0_cm_s": _f(jm.v0),
        "front_speed_cm_s": [_f(jm.front_speed_left), _f(jm.front_speed_right)],
        "n_pairs": r.piv.n_pairs,
        "tails": tails,
        "notes": r.run.notes,
        "warnings": r.run.warnings,
        "provenance": r.provenance,
    }

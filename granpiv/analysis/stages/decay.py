"""Decay stage: the late power-law decay E_T / E0 ~ (t - t_jam)^-gamma -> ``/decay``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.stages.base import PairStage, StageResult, attribute
from granpiv.errors import GranpivError


@dataclass
class DecayResult(StageResult):
    """``/decay``: gamma with its 95 % interval and the fitted range (DESIGN section 7)."""

    GROUP = "decay"

    gamma: float = attribute()
    gamma_ci: tuple = attribute()
    fit_range: tuple = attribute()
    automatic: bool = attribute()
    prefactor: float = attribute()
    n: int = attribute()
    fit_range_units: str = attribute()


class DecayStage(PairStage):
    """Needs no pairs: fits the energy stage's E_T / E0 after the jamming stage's t_jam."""

    name = "decay"

    def conclude(self) -> DecayResult:
        from granpiv.analysis.decay import late_decay

        ctx = self.ctx
        times = ctx.times
        dt_med = float(np.median(np.diff(times))) if times.size > 1 else float("nan")
        fit_range = tuple(ctx.settings.decay.fit_range) or None
        t_jam = ctx.results["jamming"].t_jam
        nan, nan2 = float("nan"), (float("nan"),) * 2
        try:
            dec = late_decay(
                ctx.t, ctx.results["energy"].E_T_norm, t_jam=t_jam, dt=dt_med, fit_range=fit_range
            )
        except GranpivError as exc:
            ctx.notes.append(f"late decay: {exc}")
            return DecayResult(nan, nan2, nan2, fit_range is None, nan, 0, "s after t_jam")
        return DecayResult(
            gamma=dec.gamma,
            gamma_ci=dec.gamma_ci,
            fit_range=dec.fit_range,
            automatic=dec.automatic,
            prefactor=dec.fit.prefactor,
            n=dec.fit.n,
            fit_range_units="s after t_jam",
        )

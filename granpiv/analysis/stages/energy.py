"""Energy stage: E_T per pair, E0 (the pre-contact plateau) and E_T / E0 -> ``/energy``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.stages.base import PairBlock, PairStage, StageResult, attribute, dataset

ENERGY_UNITS = "white px cm^2/s^2"


@dataclass
class EnergyResult(StageResult):
    """``/energy``: the translational energy, from t0 (DESIGN section 3)."""

    GROUP = "energy"

    time: np.ndarray = dataset("s")
    E_T: np.ndarray = dataset(ENERGY_UNITS)
    E_T_norm: np.ndarray = dataset("1")
    E0: float = attribute()
    E0_std: float = attribute()
    E0_pairs: int = attribute()
    E0_units: str = attribute()
    t0: float = attribute()
    t0_frame: int = attribute()
    t0_energy: float = attribute()
    time_origin: str = attribute()


class EnergyStage(PairStage):
    """E_T of every pair as it streams; E0 and the energy-drop onset at the end."""

    name = "energy"

    def prepare(self, context) -> None:
        super().prepare(context)
        self.E = np.full(context.n_pairs, np.nan)

    def add_pairs(self, block: PairBlock) -> None:
        self.E[block.start : block.stop] = block.E_T

    def conclude(self) -> EnergyResult:
        from granpiv.analysis.energy import energy_drop_onset, energy_plateau

        ctx, E = self.ctx, self.E
        t = ctx.t
        ce = ctx.settings.energy
        plat = energy_plateau(t, E, n_pairs=ce.plateau_pairs)
        e_norm = E / plat.E0 if plat.E0 > 0 else np.full_like(E, np.nan)
        onset = energy_drop_onset(t, E, plat, n_sigma=ce.onset_sigmas)
        dt_med = float(np.median(np.diff(ctx.times))) if ctx.times.size > 1 else float("nan")
        if np.isfinite(onset) and abs(onset) > 3 * dt_med:
            ctx.notes.append(
                f"energy-drop onset at t = {onset:+.3f} s disagrees with the contact "
                f"frame by more than 3 frames"
            )
        return EnergyResult(
            time=t,
            E_T=E,
            E_T_norm=e_norm,
            E0=plat.E0,
            E0_std=plat.E0_std,
            E0_pairs=plat.n,
            E0_units=ENERGY_UNITS,
            t0=ctx.t0,
            t0_frame=ctx.t0_frame,
            t0_energy=onset,
            time_origin="t0 (first contact)",
        )

"""Montage stage: a few binary frames, bit-packed, for the |v|/v0 montage plot -> ``/montage``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.stages.base import PairStage, StageResult, attribute, dataset


@dataclass
class MontageResult(StageResult):
    """``/montage``: the binary frames of a few pairs (rows packed with ``np.packbits``)."""

    GROUP = "montage"

    binary_packed: np.ndarray = dataset("1 (np.packbits along rows)")
    pair_index: np.ndarray = dataset("1")
    time: np.ndarray = dataset("s")
    width: int = attribute()
    height: int = attribute()

    def frames(self) -> np.ndarray:
        """The binary frames, shape (k, height, width), bool."""
        return np.unpackbits(self.binary_packed, axis=2, count=self.width).astype(bool)


def montage_pairs(t: np.ndarray, t_jam: float, panels: int) -> list[int]:
    """Pairs for the montage: half from just before contact to t_jam, half after."""
    m = t.size
    pre = np.flatnonzero(t < 0)
    first = int(pre[-1]) if pre.size else 0
    tj = t_jam if np.isfinite(t_jam) and t_jam > 0 else max(float(t[-1]) / 4, 0.0)
    n1 = max(1, panels // 2)
    want = list(np.linspace(t[first], tj, n1))
    late = t[-1]
    if panels - n1 > 0 and late > 2 * tj > 0:
        want += list(np.geomspace(2 * tj, late, panels - n1))
    out: list[int] = []
    for w in want:
        k = int(np.argmin(np.abs(t - w)))
        if k not in out:
            out.append(k)
    return sorted(out)[: max(panels, 1)] if m else []


class MontageStage(PairStage):
    """Needs no pairs: picks the pairs from t_jam and re-reads and binarizes their frames."""

    name = "montage"

    def conclude(self) -> MontageResult:
        ctx = self.ctx
        t = ctx.t
        idx = montage_pairs(t, ctx.results["jamming"].t_jam, int(ctx.settings.montage.panels))
        frames = [ctx.binarize(ctx.source.read(ctx.first + k)) for k in idx]
        h, w = ctx.source.shape[:2]
        return MontageResult(
            binary_packed=np.stack([np.packbits(f, axis=1) for f in frames]),
            pair_index=np.asarray(idx),
            time=t[idx],
            width=int(w),
            height=int(h),
        )

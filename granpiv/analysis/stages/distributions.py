"""Distributions stage: P(v_x), P(v_y) at chosen times, kurtosis and tail fits ->
``/distributions``.  The chosen pairs' fields are kept as they stream (a few pairs)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.stages.base import PairBlock, PairStage, StageResult, attribute, dataset

#: the paper's times when ``[distributions] times`` is empty: the last pair before contact,
#: 0.5 s and 9.0 s after it (nearest existing pairs)
DEFAULT_TIMES = (-np.inf, 0.5, 9.0)

PER_V = "1 (per unit v/v0)"


@dataclass
class DistributionsResult(StageResult):
    """``/distributions``: histograms of v / v0 and their tails (DESIGN section 8)."""

    GROUP = "distributions"

    edges_vx: np.ndarray = dataset("1 (v/v0)")
    edges_vy: np.ndarray = dataset("1 (v/v0)")
    times: np.ndarray = dataset("s")
    pair_index: np.ndarray = dataset("1")
    P_vx: np.ndarray = dataset(PER_V)
    P_vy: np.ndarray = dataset(PER_V)
    floor: np.ndarray = dataset(PER_V)
    kurtosis_vx: np.ndarray = dataset("1")
    kurtosis_vy: np.ndarray = dataset("1")
    #: windows that carry each kurtosis's fourth moment (kurtosis_support; None: a file
    #: written before they were stored)
    kurtosis_vx_windows: np.ndarray | None = dataset("1", missing=None)
    kurtosis_vy_windows: np.ndarray | None = dataset("1", missing=None)
    exp_slope_vx: np.ndarray = dataset("1/(v/v0)")
    exp_slope_vy: np.ndarray = dataset("1/(v/v0)")
    exp_slope_vx_ci: np.ndarray = dataset("1/(v/v0)")
    exp_slope_vy_ci: np.ndarray = dataset("1/(v/v0)")
    gauss_width_vx: np.ndarray = dataset("1 (v/v0)")
    gauss_width_vy: np.ndarray = dataset("1 (v/v0)")
    exp_rms_vx: np.ndarray = dataset("1")
    exp_rms_vy: np.ndarray = dataset("1")
    gauss_rms_vx: np.ndarray = dataset("1")
    gauss_rms_vy: np.ndarray = dataset("1")
    v0: float = attribute()
    v0_units: str = attribute()
    tail_min: float = attribute()
    particle_area_px: float = attribute()


class DistributionsStage(PairStage):
    """Keeps the chosen pairs' u, v and weight while streaming; histograms at the end."""

    name = "distributions"

    def prepare(self, context) -> None:
        from granpiv.analysis.distributions import nearest_indices

        super().prepare(context)
        wanted = [float(v) for v in context.settings.distributions.times] or list(DEFAULT_TIMES)
        self.idx = nearest_indices(context.t, wanted)
        self.kept: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def add_pairs(self, block: PairBlock) -> None:
        for k in set(int(k) for k in self.idx):
            if block.start <= k < block.stop:
                i = k - block.start
                self.kept[k] = (block.u[i].copy(), block.v[i].copy(), block.weight[i].copy())

    def conclude(self) -> DistributionsResult:
        from granpiv.analysis.distributions import (
            kurtosis_support,
            one_particle_floor,
            tail_fits,
            velocity_histogram,
            weighted_kurtosis,
        )

        ctx = self.ctx
        cd = ctx.settings.distributions
        v0 = ctx.shared["cluster_speeds"].v0
        edges = np.linspace(-cd.v_max, cd.v_max, int(cd.bins) + 1)
        centers = 0.5 * (edges[1:] + edges[:-1])
        bw = float(edges[1] - edges[0])
        part = cd.particle_area_px or ctx.contact.particle_area_px
        out: dict[str, list] = {}

        def add(key, value):
            out.setdefault(key, []).append(value)

        for k in self.idx:
            u, v, w = self.kept[int(k)]
            w = w.astype(np.float64)
            hists = {}
            for comp, name in ((u, "vx"), (v, "vy")):
                vals = comp.astype(np.float64) / v0
                hists[name], _ = velocity_histogram(vals, w, edges)
                add(f"P_{name}", hists[name])
                add(f"kurtosis_{name}", weighted_kurtosis(vals, w))
                add(f"kurtosis_{name}_windows", kurtosis_support(vals, w))
            floor = one_particle_floor(part, float(w[w > 0].sum()), bw)
            add("floor", floor)
            for name in ("vx", "vy"):
                tf = tail_fits(centers, hists[name], tail_min=cd.tail_min, floor=floor)
                add(f"exp_slope_{name}", tf.exp_slope)
                add(f"exp_slope_{name}_ci", tf.exp_slope_ci)
                add(f"gauss_width_{name}", tf.gauss_width)
                add(f"exp_rms_{name}", tf.exp_rms)
                add(f"gauss_rms_{name}", tf.gauss_rms)
        n = len(self.idx)
        shapes = {"P_vx": (n, -1), "P_vy": (n, -1), "exp_slope_vx_ci": (n, 2)}
        shapes["exp_slope_vy_ci"] = (n, 2)
        arrays = {key: np.asarray(out[key]).reshape(shapes.get(key, (n,))) for key in out}
        return DistributionsResult(
            edges_vx=edges,
            edges_vy=edges,
            times=ctx.t[self.idx],
            pair_index=np.asarray(self.idx),
            **arrays,
            v0=v0,
            v0_units="cm/s",
            tail_min=cd.tail_min,
            particle_area_px=part,
        )

"""Geometry / v0 stage: the clusters' shape before contact and their speeds -> ``/geometry``.

The speeds come from the last ``[geometry] v0_pairs`` pre-contact pairs as they stream; once
the last of them is seen they are published as ``context.shared["cluster_speeds"]``
(:class:`ClusterSpeeds`) for the stages that need v0 while the PIV goes on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.stages.base import PairBlock, PairStage, StageResult, attribute, dataset
from granpiv.errors import InputError


@dataclass(frozen=True)
class ClusterSpeeds:
    """The clusters' motion before contact (cm/s).

    Attributes
    ----------
    mean_u : ndarray of shape (2,)
        Mass-weighted mean x velocity of the left and right cluster.
    v0_each : ndarray of shape (2,)
        Mass-weighted mean |u| of each.
    v0 : float
        Mass-weighted mean |u| of both.
    u_cm : float
        Centre-of-mass x velocity.
    v0_com : float
        Mean speed relative to the centre of mass.
    directions : (float, float)
        Sign of each cluster's x velocity relative to the centre of mass.
    """

    mean_u: np.ndarray
    v0_each: np.ndarray
    v0: float
    u_cm: float
    v0_com: float
    directions: tuple[float, float]

    @classmethod
    def from_sums(cls, sums: np.ndarray) -> ClusterSpeeds:
        """From per-cluster sums (mass, mass * u, mass * |u|), shape (2, 3)."""
        if np.any(sums[:, 0] <= 0):
            raise InputError("no PIV mass inside a cluster before contact: check the binarization")
        mean_u = sums[:, 1] / sums[:, 0]
        u_cm = float(sums[:, 1].sum() / sums[:, 0].sum())
        return cls(
            mean_u=mean_u,
            v0_each=sums[:, 2] / sums[:, 0],
            v0=float(sums[:, 2].sum() / sums[:, 0].sum()),
            u_cm=u_cm,
            v0_com=float(np.sum(sums[:, 0] * np.abs(mean_u - u_cm)) / sums[:, 0].sum()),
            directions=(
                float(np.sign(mean_u[0] - u_cm) or 1.0),
                float(np.sign(mean_u[1] - u_cm) or -1.0),
            ),
        )


@dataclass
class GeometryResult(StageResult):
    """``/geometry``: per cluster (left, right) before contact, and the contact itself."""

    GROUP = "geometry"

    side: np.ndarray = dataset("1")
    phi0: np.ndarray = dataset("1")
    a_cm: np.ndarray = dataset("cm")
    b_cm: np.ndarray = dataset("cm")
    x_cm: np.ndarray = dataset("cm")
    y_cm: np.ndarray = dataset("cm")
    mass_px: np.ndarray = dataset("white px")
    outline_px: np.ndarray = dataset("px")
    v0: np.ndarray = dataset("cm/s")
    mean_u: np.ndarray = dataset("cm/s")
    gap_px: np.ndarray = dataset("px")
    contact_frame: int = attribute()
    particle_area_px: float = attribute()
    x_contact: float = attribute()
    y_contact: float = attribute()
    x_contact_units: str = attribute()

    def mass_weighted(self, key: str) -> float:
        """The two clusters' ``phi0``, ``a_cm`` or ``b_cm`` averaged by mass."""
        return float(np.average(getattr(self, key), weights=self.mass_px))


class GeometryStage(PairStage):
    """Sums the pre-contact pairs' momentum per cluster; concludes with ``/geometry``."""

    name = "geometry"

    def prepare(self, context) -> None:
        super().prepare(context)
        self.pre = np.flatnonzero(context.t < 0)[-context.settings.geometry.v0_pairs :]
        self.sums = np.zeros((2, 3))  # per cluster: mass, mass*u, mass*|u|
        self.labels = None

    def add_pairs(self, block: PairBlock) -> None:
        from granpiv.analysis.geometry import window_cluster_labels

        ctx = self.ctx
        if "cluster_speeds" in ctx.shared:
            return
        if self.labels is None:
            s = ctx.px_per_cm
            margin = ctx.settings.piv.window / 2
            xy = block.x * s, block.y * s
            self.labels = window_cluster_labels(ctx.contact.outlines, *xy, margin_px=margin)
        for k in self.pre[(self.pre >= block.start) & (self.pre < block.stop)]:
            u = block.u[k - block.start].astype(np.float64)
            w = block.weight[k - block.start].astype(np.float64)
            ok = np.isfinite(u) & (w > 0)
            for c in (0, 1):
                sel = ok & (self.labels == c + 1)
                self.sums[c] += (
                    w[sel].sum(),
                    (w[sel] * u[sel]).sum(),
                    (w[sel] * np.abs(u[sel])).sum(),
                )
        if self.pre.size == 0 or block.stop > self.pre[-1]:
            ctx.shared["cluster_speeds"] = ClusterSpeeds.from_sums(self.sums)

    def conclude(self) -> GeometryResult:
        ctx = self.ctx
        speeds = ctx.shared["cluster_speeds"]
        geoms = ctx.contact.geometry

        def each(key):
            return np.array([getattr(gm, key) for gm in geoms])

        return GeometryResult(
            side=np.array([gm.side for gm in geoms], dtype="S5"),
            phi0=each("phi0"),
            a_cm=each("a_cm"),
            b_cm=each("b_cm"),
            x_cm=each("x_cm"),
            y_cm=each("y_cm"),
            mass_px=each("mass_px"),
            outline_px=each("outline_px"),
            v0=speeds.v0_each,
            mean_u=speeds.mean_u,
            gap_px=ctx.contact.gap_px,
            contact_frame=ctx.t0_frame,
            particle_area_px=ctx.contact.particle_area_px,
            x_contact=ctx.contact.x_contact_px / ctx.px_per_cm,
            y_contact=ctx.contact.y_contact_px / ctx.px_per_cm,
            x_contact_units="cm",
        )

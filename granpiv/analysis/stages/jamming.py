"""Jamming stage: jammed share and fronts per pair as the PIV streams; t_jam, Sigma(tau) with
its fit and predictions, the front speeds -> ``/jamming``.

Each pair's state needs the clusters' speeds (v0, u_cm), known once the last pre-contact pair
has been seen; the pairs before that are read back from the stored file at that moment, so
memory does not grow with the approach's length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.analysis.stages.base import (
    Like,
    PairBlock,
    PairStage,
    StageResult,
    attribute,
    dataset,
    datasets_named,
)
from granpiv.errors import GranpivError

NAN2 = (float("nan"), float("nan"))


@dataclass
class JammingResult(StageResult):
    """``/jamming``: the jamming front and Sigma(tau) (DESIGN sections 5-6)."""

    GROUP = "jamming"

    time: np.ndarray = dataset("s")
    tau: np.ndarray = dataset("1")
    sigma: np.ndarray = dataset("1")
    jammed_share: np.ndarray = dataset("1")
    front_left: np.ndarray = dataset("cm")
    front_right: np.ndarray = dataset("cm")
    predictions: dict = datasets_named("prediction_p", "1")
    t_jam: float = attribute()
    t_jam_units: str = attribute()
    # absent from results written before 2026-12-20, whose t_jam is the share's crossing;
    # t_jam_front is then None (not recorded: granpiv.figures.measures computes it)
    t_jam_definition: str = attribute(missing="share")
    t_jam_share: float = attribute(missing=Like("t_jam"))
    t_jam_front: float | None = attribute(missing=None)
    exponent: float = attribute()
    exponent_ci: tuple = attribute()
    exponent_n: int = attribute()
    prefactor: float = attribute()
    fit_tau: tuple = attribute()
    phi0: float = attribute()
    a: float = attribute()
    b: float = attribute()
    v0: float = attribute()
    v0_com: float = attribute()
    u_cm: float = attribute()
    a_units: str = attribute()
    v0_units: str = attribute()
    phi_j: float = attribute()
    velocity_fraction: float = attribute()
    jammed_fraction: float = attribute()
    density_exponents: tuple = attribute()
    prediction_rms_log: tuple = attribute()
    preferred_density_exponent: float = attribute()
    front_speed_left: float = attribute()
    front_speed_left_ci: tuple = attribute()
    front_speed_right: float = attribute()
    front_speed_right_ci: tuple = attribute()
    front_speed_units: str = attribute()
    directions: tuple = attribute()

    def predictions_by_exponent(self) -> dict[float, np.ndarray]:
        """The predicted Sigma(tau) per density exponent, in ``density_exponents`` order."""
        stored = {f"{p:g}": arr for p, arr in self.predictions.items()}
        exps = np.asarray(self.density_exponents).ravel()
        return {float(p): stored[f"{p:g}"] for p in exps if f"{p:g}" in stored}


class JammingStage(PairStage):
    """Per-pair jamming state while streaming; the fits at the end."""

    name = "jamming"

    def prepare(self, context) -> None:
        super().prepare(context)
        m = context.n_pairs
        self.share, self.fl, self.fr = (np.full(m, np.nan) for _ in range(3))
        self.done = 0  # pairs [0, done) have their state
        self.x_c0 = context.contact.x_contact_px / context.px_per_cm

    def add_pairs(self, block: PairBlock) -> None:
        speeds = self.ctx.shared.get("cluster_speeds")
        if speeds is None:
            return
        for s, arrays in self.ctx.read_blocks(self.done, block.start, ("u", "weight", "time")):
            self._states(s, arrays["u"], arrays["weight"], arrays["time"], block.x, speeds)
        self._states(block.start, block.u, block.weight, block.time, block.x, speeds)
        self.done = block.stop

    def _states(self, s, u, weight, time, x, speeds) -> None:
        from granpiv.analysis.jamming import jamming_states

        cj = self.ctx.settings.jamming
        e = s + len(time)
        self.share[s:e], self.fl[s:e], self.fr[s:e] = jamming_states(
            np.asarray(u, dtype=np.float64),
            weight,
            x,
            x_contact=self.x_c0 + speeds.u_cm * (np.asarray(time) - self.ctx.t0),
            directions=speeds.directions,
            v0=speeds.v0_com,
            velocity_fraction=cj.velocity_fraction,
            u_cm=speeds.u_cm,
        )

    def conclude(self) -> JammingResult:
        from granpiv.analysis.jamming import front_speed, jamming_time

        ctx = self.ctx
        cj = ctx.settings.jamming
        t, m = ctx.t, ctx.n_pairs
        speeds = ctx.shared["cluster_speeds"]
        geo = ctx.results["geometry"]
        t_jam_share = jamming_time(t, self.share, cj.jammed_fraction)
        t_jam_fr = self._t_jam_front(t, geo, speeds)
        t_jam = t_jam_fr if cj.t_jam == "front" else t_jam_share
        sigma = 1.0 - ctx.results["energy"].E_T_norm
        tau = t / t_jam if np.isfinite(t_jam) and t_jam > 0 else np.full(m, np.nan)
        exps = tuple(float(p) for p in cj.density_exponents)
        shape = {
            "v0": speeds.v0_com,
            "a": geo.mass_weighted("a_cm"),
            "phi0": geo.mass_weighted("phi0"),
        }
        fit = self._fit(t, sigma, t_jam, exps, shape)
        preds = self._predictions(t, exps, shape)
        fronts = [
            front_speed(t, f, self.x_c0, t_jam=t_jam) if np.isfinite(t_jam) else (np.nan, NAN2)
            for f in (self.fl, self.fr)
        ]
        return JammingResult(
            time=t,
            tau=tau,
            sigma=sigma,
            jammed_share=self.share,
            front_left=self.fl,
            front_right=self.fr,
            predictions=preds,
            t_jam=t_jam,
            t_jam_units="s",
            t_jam_definition=cj.t_jam,
            t_jam_share=t_jam_share,
            t_jam_front=t_jam_fr,
            **fit,
            fit_tau=tuple(cj.fit_tau),
            phi0=shape["phi0"],
            a=shape["a"],
            b=geo.mass_weighted("b_cm"),
            v0=speeds.v0,
            v0_com=speeds.v0_com,
            u_cm=speeds.u_cm,
            a_units="cm",
            v0_units="cm/s",
            phi_j=cj.phi_j,
            velocity_fraction=cj.velocity_fraction,
            jammed_fraction=cj.jammed_fraction,
            density_exponents=exps,
            front_speed_left=fronts[0][0],
            front_speed_left_ci=fronts[0][1],
            front_speed_right=fronts[1][0],
            front_speed_right_ci=fronts[1][1],
            front_speed_units="cm/s",
            directions=speeds.directions,
        )

    def _t_jam_front(self, t, geo, speeds) -> float:
        """The paper's t_jam (:func:`granpiv.analysis.jamming.t_jam_front`): each front at its
        cluster's rear edge, which moves on at the cluster's pre-contact velocity."""
        from granpiv.analysis.jamming import t_jam_front

        side = [s.decode() if isinstance(s, bytes) else str(s) for s in geo.side]
        left = side.index("left") if "left" in side else 0
        right = 1 - left
        return t_jam_front(
            t, self.fl, self.fr,
            rear_left=float(geo.x_cm[left] - geo.a_cm[left]),
            rear_right=float(geo.x_cm[right] + geo.a_cm[right]),
            u_left=float(speeds.mean_u[left]), u_right=float(speeds.mean_u[right]),
            tolerance=0.5 * self.ctx.settings.piv.window / self.ctx.px_per_cm,
        ).t_jam  # fmt: skip

    def _fit(self, t, sigma, t_jam, exps, shape) -> dict:
        """The Sigma(tau) power-law fit and the predictions' misfit (NaN with a note)."""
        from granpiv.analysis.jamming import analyze_sigma

        cj = self.ctx.settings.jamming
        try:
            sa = analyze_sigma(
                t,
                sigma,
                t_jam=t_jam,
                fit_tau=tuple(cj.fit_tau),
                **shape,
                phi_j=cj.phi_j,
                exponents=exps,
            )
        except GranpivError as exc:
            self.ctx.notes.append(f"Sigma fit: {exc}")
            nan = float("nan")
            return {
                "exponent": nan,
                "exponent_ci": NAN2,
                "exponent_n": 0,
                "prefactor": nan,
                "prediction_rms_log": tuple(nan for _ in exps),
                "preferred_density_exponent": nan,
            }
        return {
            "exponent": sa.fit.exponent,
            "exponent_ci": sa.fit.exponent_ci,
            "exponent_n": sa.fit.n,
            "prefactor": sa.fit.prefactor,
            "prediction_rms_log": tuple(sa.rms_log.get(p, float("nan")) for p in exps),
            "preferred_density_exponent": sa.preferred,
        }

    def _predictions(self, t, exps, shape) -> dict[float, np.ndarray]:
        """Sigma(t) predicted for each density exponent (NaN with a note where undefined)."""
        from granpiv.analysis.jamming import sigma_prediction

        phi_j = self.ctx.settings.jamming.phi_j
        preds = {}
        for p in exps:
            try:
                preds[p] = sigma_prediction(t, **shape, density_exponent=p, phi_j=phi_j)
            except GranpivError as exc:
                self.ctx.notes.append(f"prediction: {exc}")
                preds[p] = np.full(t.size, np.nan)
        return preds

"""The contact model, the box, the state and the unit system of the MD engine.

Reduced units throughout (DESIGN §5): disk radius σ = 1, mass m = 1, energy V0 = 1, so the
velocity unit is c = √(V0/m) and the time unit σ/c.  A disk's moment of inertia is ½ m σ².
Nothing here imports numba: these small dataclasses are cheap to import.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from granpiv.errors import InputError

#: Moment of inertia of a uniform disk of radius 1 and mass 1.
INERTIA = 0.5

#: t_c = T_C_PREFACTOR · g^(-1/5): elastic Hertz contact time of two disks at relative normal
#: speed g (exact for the force ½(ξ/2)^{3/2} with reduced mass ½:
#: t_c = 4 u_max/g · ∫₀¹(1-s^{5/2})^{-½}ds with u_max = (5g²/8)^{2/5}).
T_C_PREFACTOR = 4.0 * 0.625**0.4 * math.gamma(1.4) * math.gamma(0.5) / math.gamma(0.9)  # ≈ 4.877

#: Default number of time steps per elastic contact (restitution within 0.005 of theory).
STEPS_PER_CONTACT = 50

#: Largest step the regularised friction law allows: its tangential relaxation rate is 6β/m
#: for two disks (2β from translation, 4β from rotation about the midpoint), and an explicit
#: step resolves it for dt ≲ 0.12/β (DESIGN §5).
DT_FRICTION = 0.12


def contact_time(g: float) -> float:
    """Elastic (A = 0) Hertz contact time of two disks meeting at relative normal speed ``g``.

    Parameters
    ----------
    g : float
        Relative normal speed, in c.

    Returns
    -------
    float
        Contact time in σ/c; ``inf`` for ``g == 0``.
    """
    if not g > 0:
        return math.inf
    return T_C_PREFACTOR * g ** (-0.2)


@dataclass(frozen=True)
class ContactModel:
    """Pair forces of the paper (Simulation Methods), for overlap ξ = 2 − r > 0.

    * Hertz elastic force ``F_e = ½ (ξ/2)^{3/2}`` (from V = (2/5)(ξ/2)^{5/2}), repulsive.
    * Viscous normal force ``F_v = A ξ̇ dF_e/dξ = A ξ̇ (3/8)(ξ/2)^{1/2}``.
    * Friction ``F_f = −sgn(v_t) min(β|v_t|, μ|F_n|)`` along the tangent, with
      ``F_n = F_e + F_v`` and ``v_t`` the relative tangential velocity of the contact point,
      which lies midway between the centres (lever arm r/2), so that total angular momentum
      (orbital + spin) is conserved exactly.

    Parameters
    ----------
    A : float
        Viscous relaxation time (σ/c).  Paper: 10.
    beta : float
        Tangential damping rate below the Coulomb limit (m c/σ per unit speed).  Paper: 1.
    mu : float
        Coulomb friction coefficient.  Paper: 0.5.
    clip_attractive : bool
        When True the normal force is clipped at zero (``F_n ≥ 0``): at the end of a
        contact the viscous term would otherwise pull the disks together.  The default
        (False) is the literal model of the paper, whose equations have no clip; the clipped
        variant gives a higher restitution coefficient at the same speed (DESIGN §5).
    """

    A: float = 10.0
    beta: float = 1.0
    mu: float = 0.5
    clip_attractive: bool = False

    def __post_init__(self):
        for name in ("A", "beta", "mu"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise InputError(f"ContactModel.{name} must be a finite number ≥ 0, got {value!r}")

    def to_dict(self) -> dict:
        """Plain dict of the parameters (for file attributes)."""
        return asdict(self)


@dataclass(frozen=True)
class Box:
    """A rectangular box ``[0, width] × [0, height]`` (σ units) with specular walls.

    A disk is reflected when its edge meets a wall (its centre is within 1 of it).

    Parameters
    ----------
    width, height : float
        Inner size of the box, in σ.  Both must exceed 2 (one disk diameter).
    ramp_width : float
        Width of the border zone next to each wall where the apparatus's sloped ramps act
        (0 = no ramps).  A disk whose centre is within ``1 + ramp_width`` of a wall feels a
        constant acceleration ``ramp_accel`` pointing away from that wall.
    ramp_accel : float
        That inward acceleration, in c²/σ (for the paper's 8° ramps: g sin 8° · σ/c²).
    tilt : tuple of float
        A weak uniform acceleration (gx, gy) in c²/σ over the whole box: the gravitational
        bias of a plate that is not perfectly level.
    """

    width: float
    height: float
    ramp_width: float = 0.0
    ramp_accel: float = 0.0
    tilt: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 2):
                raise InputError(f"Box.{name} must be a finite number > 2 (σ), got {value!r}")
        for name in ("ramp_width", "ramp_accel"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise InputError(f"Box.{name} must be a finite number ≥ 0, got {value!r}")
        tilt = tuple(float(t) for t in self.tilt)
        if len(tilt) != 2 or not all(math.isfinite(t) for t in tilt):
            raise InputError(f"Box.tilt must be two finite numbers (gx, gy), got {self.tilt!r}")
        object.__setattr__(self, "tilt", tilt)

    def to_dict(self) -> dict:
        """Plain dict of the parameters (for file attributes)."""
        d = asdict(self)
        d["tilt"] = list(self.tilt)
        return d

    def max_external_speed(self) -> float:
        """Upper bound on the speed a resting disk can gain from the ramps and the tilt."""
        v2 = 2.0 * self.ramp_accel * self.ramp_width
        g = math.hypot(*self.tilt)
        v2 += 2.0 * g * math.hypot(self.width, self.height)
        return math.sqrt(v2)


@dataclass
class State:
    """Positions, velocities and angular velocities of N disks (reduced units).

    Parameters
    ----------
    positions : array_like of shape (N, 2)
        Centres, in σ.
    velocities : array_like of shape (N, 2)
        In c.
    omega : array_like of shape (N,), optional
        Angular velocities, in c/σ, counter-clockwise positive.  Default zeros.
    """

    positions: np.ndarray
    velocities: np.ndarray
    omega: np.ndarray | None = field(default=None)

    def __post_init__(self):
        x = _as_float_array(self.positions, "positions")
        v = _as_float_array(self.velocities, "velocities")
        if x.ndim != 2 or x.shape[1] != 2 or x.shape[0] < 1:
            raise InputError(f"positions must have shape (N, 2) with N ≥ 1, got {x.shape}")
        if v.shape != x.shape:
            raise InputError(f"velocities must have shape {x.shape}, got {v.shape}")
        if self.omega is None:
            w = np.zeros(x.shape[0])
        else:
            w = _as_float_array(self.omega, "omega")
            if w.shape != (x.shape[0],):
                raise InputError(f"omega must have shape ({x.shape[0]},), got {w.shape}")
        self.positions, self.velocities, self.omega = x, v, w

    @property
    def n(self) -> int:
        """Number of disks."""
        return self.positions.shape[0]

    def copy(self) -> State:
        return State(self.positions.copy(), self.velocities.copy(), self.omega.copy())


def _as_float_array(a, name: str) -> np.ndarray:
    try:
        arr = np.array(a, dtype=np.float64, order="C", copy=True)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be an array of numbers") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    return arr


@dataclass(frozen=True)
class Units:
    """Conversion between reduced MD units and the laboratory's cm and s.

    Parameters
    ----------
    sigma_cm : float
        Disk radius σ in cm (paper: 0.8).
    c_cm_per_s : float
        Velocity unit c = √(V0/m) in cm/s (paper: 3e5).
    """

    sigma_cm: float = 0.8
    c_cm_per_s: float = 3e5

    def __post_init__(self):
        for name in ("sigma_cm", "c_cm_per_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputError(f"Units.{name} must be a finite number > 0, got {value!r}")

    @property
    def time_s(self) -> float:
        """The time unit σ/c in seconds."""
        return self.sigma_cm / self.c_cm_per_s

    def length_to_cm(self, x):
        """σ → cm."""
        return np.asarray(x, dtype=np.float64) * self.sigma_cm

    def length_from_cm(self, x_cm):
        """cm → σ."""
        return np.asarray(x_cm, dtype=np.float64) / self.sigma_cm

    def velocity_to_cm_per_s(self, v):
        """c → cm/s."""
        return np.asarray(v, dtype=np.float64) * self.c_cm_per_s

    def velocity_from_cm_per_s(self, v_cm_s):
        """cm/s → c."""
        return np.asarray(v_cm_s, dtype=np.float64) / self.c_cm_per_s

    def time_to_s(self, t):
        """σ/c → s."""
        return np.asarray(t, dtype=np.float64) * self.time_s

    def time_from_s(self, t_s):
        """s → σ/c."""
        return np.asarray(t_s, dtype=np.float64) / self.time_s

    def omega_to_rad_per_s(self, w):
        """c/σ → rad/s."""
        return np.asarray(w, dtype=np.float64) / self.time_s

    def to_dict(self) -> dict:
        return asdict(self)


def auto_dt(
    state: State, model: ContactModel, box: Box | None = None, *, resolve_friction: bool = False
) -> float:
    """The automatic time step: ``t_c(g_max) / 50``.

    ``g_max = 2 (max |v| + v_ext)`` bounds the fastest relative normal speed, where ``v_ext`` is
    what the ramps and tilt can add (:meth:`Box.max_external_speed`); ``t_c/50`` keeps the
    restitution coefficient within 0.005 of theory (DESIGN §5).

    With ``resolve_friction`` the step is also capped at ``0.12/β`` (when μ, β > 0), which
    resolves the linear branch of the friction law (relaxation rate 6β).  That cap is off by
    default: the Coulomb limit μ|F_n| bounds the friction force whenever the explicit linear
    branch would overshoot, and the paper-speed cluster collision's E_T(t) and E_R(t) at
    dt = t_c/50 ≈ 0.49 agree with dt = 0.06 within the chaotic run-to-run spread
    (docs/architecture.md, "md").  With nothing moving the step is 1.
    """
    vmax = float(np.sqrt((state.velocities**2).sum(axis=1).max()))
    if box is not None:
        vmax += box.max_external_speed()
    dt = contact_time(2.0 * vmax) / STEPS_PER_CONTACT
    if resolve_friction and model.mu > 0 and model.beta > 0:
        dt = min(dt, DT_FRICTION / model.beta)
    if not math.isfinite(dt):
        dt = 1.0
    return dt

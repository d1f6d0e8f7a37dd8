"""Simulation configs: TOML → the MD engine's State, Box, ContactModel and run settings.

Lives outside :mod:`granpiv.md` (which reads no files and imports nothing else from granpiv)
and outside the CLI, so that other layers (``synth``) can build the same runs.

Keys, defaults and ranges are the settings dataclasses below (:data:`SECTIONS`; checked by
:func:`checked_config`).  With ``physical = true`` every length (box, margin, gap, ramp
width) is in cm, velocities in cm/s, accelerations in cm/s², times (``t_end``, ``dt``) in s,
converted with ``[units]``; otherwise everything is in the engine's reduced units (σ, c, σ/c).
A box size of 0 fits the clusters with ``margin`` on every side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.config import (
    as_table,
    check_fields,
    read_toml,
    schema_of,
    sections_from,
    setting,
    settings_from,
)
from granpiv.errors import ConfigError, GranpivError
from granpiv.md import Box, ContactModel, State, Units
from granpiv.md.clusters import SHAPES, two_cluster_collision


@dataclass(frozen=True)
class SimulationOptions:
    """the top-level keys of a simulate config"""

    SECTION = ""

    seed: int = setting(1, "random seed of the cluster builder", range="[0, 4294967295]")
    physical: bool = setting(
        False, "true: lengths in cm, speeds in cm/s, times in s; false: reduced units"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class UnitsSettings:
    """reduced units in cm and s"""

    SECTION = "units"

    sigma_cm: float = setting(0.8, "particle radius sigma, cm", range="(0, 1000]")
    c_cm_per_s: float = setting(3e5, "the model's speed unit c, cm/s", range="(0, 1e12]")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ModelSettings:
    """the viscoelastic Hertz contact with friction (granpiv.md.ContactModel)"""

    SECTION = "model"

    A: float = setting(10.0, "dissipation constant", range="[0, 1e9]")
    beta: float = setting(1.0, "damping exponent", range="[0, 1e6]")
    mu: float = setting(0.5, "friction coefficient", range="[0, 100]")
    clip_attractive: bool = setting(False, "clip the attractive part of the damping force")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ClustersSettings:
    """the two colliding clusters (granpiv.md.clusters.two_cluster_collision)"""

    SECTION = "clusters"

    n: int = setting(5000, "disks per cluster", range="[1, 10000000]")
    shape: str = setting("circle", "cluster outline", choices=SHAPES)
    aspect: float = setting(1.0, "ellipse axis ratio along / across the motion", range="(0, 1000]")
    phi0: float = setting(0.71, "area fraction inside a cluster", range="(0, 1)")
    v0: float = setting(1.6e-4, "speed of each cluster (c, or cm/s if physical)", range="[0, 1e12]")
    gap: float = setting(0.0, "gap between the clusters (sigma, or cm)", range="[0, 1e12]")
    disorder: float = setting(0.0, "random displacement of the lattice sites", range="[0, 1]")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class BoxSettings:
    """the plate: walls, ramps and tilt (0 = fit the clusters with margin)"""

    SECTION = "box"

    width: float = setting(0.0, "box width (sigma, or cm); 0 = fit", range="[0, 1e12]")
    height: float = setting(0.0, "box height (sigma, or cm); 0 = fit", range="[0, 1e12]")
    margin: float = setting(40.0, "margin around the clusters when fitted", range="[0, 1e12]")
    walls: bool = setting(True, "specular walls (false: open space)")
    ramp_width: float = setting(0.0, "width of the sloped ramps at the walls", range="[0, 1e12]")
    ramp_accel: float = setting(0.0, "acceleration up the ramps", range="[-1e12, 1e12]")
    tilt: tuple = setting(
        (0.0, 0.0), "uniform acceleration [gx, gy]", lengths=(2,), items="[-1e12, 1e12]"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class RunSettings:
    """the run's length, time step, snapshots and threads"""

    SECTION = "run"

    t_end: float = setting(1e5, "simulated time (sigma/c, or s)", range="(0, 1e15]")
    dt: float = setting(0.0, "time step; 0 = automatic (t_c / 50)", range="[0, 1e12]")
    snapshots: int = setting(101, "stored snapshots from 0 to t_end", range="[1, 10000000]")
    threads: int = setting(0, "MD threads, 0 = numba's default", range="[0, 256]")

    def __post_init__(self) -> None:
        check_fields(self)


#: the sections of a simulate config (each checked by its dataclass)
SECTIONS: dict[str, type] = {
    "units": UnitsSettings,
    "model": ModelSettings,
    "clusters": ClustersSettings,
    "box": BoxSettings,
    "run": RunSettings,
}
#: tables used only with ``granpiv simulate --video``; checked by granpiv.synth
#: (camera_from_config, get_realism), which owns their keys
OPAQUE = ("camera", "realism")

SCHEMA = {**as_table(SimulationOptions()), **schema_of(SECTIONS), "camera": None, "realism": None}


def checked_config(data: dict) -> dict:
    """A simulate config with every key checked (types, ranges) and defaults filled in."""
    data = dict(data)
    opaque = {k: data.pop(k, None) for k in OPAQUE}
    top = {k: data.pop(k) for k in list(data) if not isinstance(data[k], dict)}
    cfg = as_table(settings_from(SimulationOptions, top, ""))
    cfg.update({k: as_table(v) for k, v in sections_from(SECTIONS, data).items()})
    return {**cfg, **opaque}


@dataclass
class SimulationSetup:
    """Everything :func:`granpiv.md.simulate` needs, plus provenance."""

    state: State
    box: Box | None
    model: ContactModel
    t_end: float
    dt: float | None
    snapshot_times: np.ndarray
    threads: int | None
    units: Units
    seed: int
    config_text: str
    camera: dict | None = None
    realism: dict | None = None


def setup_from_dict(data: dict, text: str = "") -> SimulationSetup:
    """Build a run from a config mapping (see :data:`SCHEMA`)."""
    cfg = checked_config(data)
    try:
        units = Units(**cfg["units"])
        model = ContactModel(**cfg["model"])
    except GranpivError as exc:
        raise ConfigError(str(exc)) from None
    phys = cfg["physical"]
    L = units.sigma_cm if phys else 1.0  # cm per σ
    V = units.c_cm_per_s if phys else 1.0
    T = units.time_s if phys else 1.0
    acc = V / T  # cm/s² per c²/σ
    c = cfg["clusters"]
    try:
        st = two_cluster_collision(
            c["n"], c["phi0"], c["v0"] / V, gap=c["gap"] / L, shape=c["shape"],
            aspect=c["aspect"], disorder=c["disorder"], rng=np.random.default_rng(cfg["seed"]),
        )  # fmt: skip
    except GranpivError as exc:
        raise ConfigError(f"[clusters]: {exc}") from None
    b = cfg["box"]
    margin = b["margin"] / L
    x = st.positions
    span = x.max(axis=0) - x.min(axis=0)
    width = b["width"] / L or float(span[0] + 2 * margin)
    height = b["height"] / L or float(span[1] + 2 * margin)
    box = None
    if b["walls"]:
        try:
            box = Box(width, height, ramp_width=b["ramp_width"] / L,
                      ramp_accel=b["ramp_accel"] / acc,
                      tilt=(b["tilt"][0] / acc, b["tilt"][1] / acc))  # fmt: skip
        except GranpivError as exc:
            raise ConfigError(f"[box]: {exc}") from None
    # clusters centred in the box
    centre = 0.5 * (x.max(axis=0) + x.min(axis=0))
    x = x - centre + np.array([width / 2, height / 2])
    if box is not None and (x.min() < 1 or x[:, 0].max() > width - 1 or x[:, 1].max() > height - 1):
        raise ConfigError(
            f"the clusters ({span[0] * L:.4g} × {span[1] * L:.4g}) do not fit in the box "
            f"({width * L:.4g} × {height * L:.4g})"
        )
    state = State(x, st.velocities)
    r = cfg["run"]
    t_end = r["t_end"] / T
    dt = r["dt"] / T if r["dt"] > 0 else None
    return SimulationSetup(
        state=state,
        box=box,
        model=model,
        t_end=t_end,
        dt=dt,
        snapshot_times=np.linspace(0.0, t_end, r["snapshots"]),
        threads=r["threads"] or None,
        units=units,
        seed=cfg["seed"],
        config_text=text,
        camera=_table(cfg, "camera"),
        realism=_table(cfg, "realism"),
    )


def _table(cfg: dict, key: str) -> dict | None:
    value = cfg.get(key)
    if value is not None and not isinstance(value, dict):
        raise ConfigError(f"config key '{key}' must be a table [{key}]")
    return value


def load_simulation(path) -> SimulationSetup:
    """Read a TOML config file and build the run."""
    data, text = read_toml(path)
    return setup_from_dict(data, text)

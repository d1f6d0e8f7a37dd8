"""Simulation configs: TOML → the MD engine's State, Box, ContactModel and run settings.

Lives outside :mod:`granpiv.md` (which reads no files and imports nothing else from granpiv)
and outside the CLI, so that other layers (``synth``) can build the same runs.

Keys and defaults are :data:`SCHEMA`.  With ``physical = true`` every length (box, margin,
gap, ramp width) is in cm, velocities in cm/s, accelerations in cm/s², times (``t_end``,
``dt``) in s, converted with ``[units]``; otherwise everything is in the engine's reduced
units (σ, c, σ/c).  A box size of 0 fits the clusters with ``margin`` on every side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granpiv.config import merge, read_toml
from granpiv.errors import ConfigError, GranpivError
from granpiv.md import Box, ContactModel, State, Units
from granpiv.md.clusters import SHAPES, two_cluster_collision

SCHEMA = {
    "seed": 1,
    "physical": False,
    "units": {"sigma_cm": 0.8, "c_cm_per_s": 3e5},
    "model": {"A": 10.0, "beta": 1.0, "mu": 0.5, "clip_attractive": False},
    "clusters": {
        "n": 5000,
        "shape": "circle",
        "aspect": 1.0,
        "phi0": 0.71,
        "v0": 1.6e-4,
        "gap": 0.0,
        "disorder": 0.0,
    },
    "box": {
        "width": 0.0,
        "height": 0.0,
        "margin": 40.0,
        "walls": True,
        "ramp_width": 0.0,
        "ramp_accel": 0.0,
        "tilt": [0.0, 0.0],
    },
    "run": {"t_end": 1e5, "dt": 0.0, "snapshots": 101, "threads": 0},
    # Tables used only with ``granpiv simulate --video``; checked by granpiv.synth
    # (camera_from_config, get_realism), which owns their keys.
    "camera": None,
    "realism": None,
}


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
    cfg = merge(SCHEMA, data)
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
    if c["shape"] not in SHAPES:
        raise ConfigError(f"clusters.shape must be one of {', '.join(SHAPES)}, got {c['shape']!r}")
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
    if len(b["tilt"]) != 2:
        raise ConfigError("box.tilt must be [gx, gy]")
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
    if not t_end > 0:
        raise ConfigError("run.t_end must be > 0")
    if r["snapshots"] < 1:
        raise ConfigError("run.snapshots must be ≥ 1")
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

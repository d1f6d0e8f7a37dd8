"""Simulate configs: every key typed and range-checked by its settings dataclass, naming the key."""

from __future__ import annotations

import dataclasses
import re

import pytest

from granpiv.errors import ConfigError
from granpiv.simconfig import SECTIONS, SimulationOptions, checked_config, setup_from_dict
from granpiv.synth.camera import camera_from_config


def _numeric():
    for section, cls in [("", SimulationOptions), *SECTIONS.items()]:
        for f in dataclasses.fields(cls):
            if f.type in ("int", "float"):
                yield section, f


@pytest.mark.parametrize(
    ("section", "field"), list(_numeric()), ids=lambda v: getattr(v, "name", str(v))
)
def test_each_numeric_key_refuses_values_outside_its_range(section, field):
    rng = field.metadata["range"]
    assert rng is not None
    key = f"{section}.{field.name}" if section else field.name
    bad = rng.lo if rng.lo_open else rng.lo - 1
    bad = int(bad) if field.type == "int" else float(bad)
    data = {section: {field.name: bad}} if section else {field.name: bad}
    with pytest.raises(ConfigError, match=rf"'{re.escape(key)}'.*{re.escape(str(rng))}"):
        checked_config(data)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"seed": -1}, r"'seed' must be a whole number in \[0, 4294967295\]"),
        ({"run": {"snapshots": 1.5}}, r"'run\.snapshots' must be a whole number"),
        ({"clusters": {"phi0": 1.2}}, r"'clusters\.phi0'.*\(0, 1\)"),
        ({"clusters": {"shape": "blob"}}, r"'clusters\.shape' must be one of"),
        ({"box": {"tilt": [1.0]}}, r"'box\.tilt' must be a list of 2 numbers"),
        ({"run": {"t_end": 0}}, r"'run\.t_end'.*\(0, 1e\+15\]"),
        (
            {"clusters": {"nn": 3}},
            r"unknown config key 'clusters\.nn' \(did you mean 'clusters\.n'",
        ),
    ],
)
def test_bad_simulate_values_name_their_key(data, message):
    with pytest.raises(ConfigError, match=message):
        setup_from_dict(data)


def test_defaults_build_a_run_and_the_camera_table_is_checked_by_its_settings():
    setup = setup_from_dict({"clusters": {"n": 20}, "run": {"snapshots": 3}})
    assert setup.seed == 1 and len(setup.snapshot_times) == 3
    assert camera_from_config({}).width == 1200
    with pytest.raises(ConfigError, match=r"'camera\.width'.*\[1, 16384\]"):
        camera_from_config({"width": 0})
    with pytest.raises(ConfigError, match=r"'camera\.origin_px'"):
        camera_from_config({"origin_px": [1.0]})
    with pytest.raises(ConfigError, match=r"did you mean 'camera\.fps'"):
        camera_from_config({"fsp": 100.0})

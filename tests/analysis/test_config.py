"""configs/default.toml is the schema, documented; configs/paper.toml is valid."""

import tomllib
from pathlib import Path

import pytest

from granpiv.errors import ConfigError
from granpiv.pipeline import SCHEMA, load_config

REPO = Path(__file__).resolve().parents[2]


def test_default_toml_is_exactly_the_schema_and_every_key_is_commented():
    path = REPO / "configs" / "default.toml"
    assert tomllib.loads(path.read_text()) == SCHEMA
    for line in path.read_text().splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            assert "#" in line, f"undocumented key: {line}"


def test_paper_config_sets_the_paper_scale():
    cfg, text = load_config("paper")
    assert cfg["scale"]["px_per_cm"] == 12.5 and cfg["scale"]["fps"] == 100.0
    assert "px_per_cm" in text


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ({"jamming": {"jammed_fraction": 1.5}}, "jamming.jammed_fraction"),
        ({"decay": {"fit_range": [2.0]}}, "decay.fit_range"),
        ({"piv": {"window": 0}}, "piv.window"),
        ({"distributions": {"times": ["a"]}}, "distributions.times"),
    ],
)
def test_bad_values_name_their_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(overrides=override)


def test_roi_is_passed_to_binarization_and_bad_shapes_are_config_errors():
    from granpiv.image import Rectangle
    from granpiv.piv.video import binarize_options

    cfg, _ = load_config(overrides={"roi": {"rectangle": [10, 20, 300, 200]}})
    assert isinstance(binarize_options(cfg)["roi"], Rectangle)
    with pytest.raises(ConfigError):
        load_config(overrides={"roi": {"circle": [1, 2]}})
    with pytest.raises(ConfigError):
        load_config(overrides={"roi": {"rectangle": [0, 0, 9, 9], "circle": [5, 5, 2]}})
    with pytest.raises(ConfigError, match="threshold"):
        load_config(overrides={"binarize": {"method": "fixed"}})

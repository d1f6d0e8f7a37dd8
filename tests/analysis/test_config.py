"""configs/default.toml is the schema, documented; configs/paper.toml is valid."""

import re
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


# ---- settings dataclasses: one source for types, ranges, defaults and the documented file


def test_default_toml_is_generated_from_the_settings_dataclasses():
    from granpiv.analysis.settings import default_toml

    text = (REPO / "configs" / "default.toml").read_text()
    assert text == default_toml(), "regenerate: python scripts/make_default_config.py"


def _numeric_fields():
    import dataclasses

    from granpiv.analysis.settings import SECTIONS

    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if f.type in ("int", "float"):
                yield section, f


def test_every_numeric_setting_has_a_range_stated_in_default_toml():
    text = (REPO / "configs" / "default.toml").read_text()
    fields = list(_numeric_fields())
    assert len(fields) > 25
    for section, f in fields:
        rng = f.metadata["range"]
        assert rng is not None, f"{section}.{f.name} has no range"
        assert str(rng) in text


def _outside(rng):
    """Values just outside an interval: below lo and above hi."""
    lo = rng.lo if rng.lo_open else rng.lo - 1
    hi = rng.hi if rng.hi_open else rng.hi * 2 + 1
    return [v for v in (lo, hi) if abs(v) != float("inf")]


@pytest.mark.parametrize(
    ("section", "field"), list(_numeric_fields()), ids=lambda v: getattr(v, "name", str(v))
)
def test_each_numeric_setting_refuses_values_outside_its_range_naming_key_and_range(section, field):
    rng = field.metadata["range"]
    key = f"{section}.{field.name}"
    for bad in _outside(rng):
        bad = int(bad) if field.type == "int" else float(bad)
        with pytest.raises(ConfigError, match=rf"'{key}'.*{re.escape(str(rng))}"):
            load_config(overrides={section: {field.name: bad}})
    if field.type == "int":
        with pytest.raises(ConfigError, match=rf"'{key}' must be a whole number"):
            load_config(overrides={section: {field.name: field.default + 0.5}})
    with pytest.raises(ConfigError, match=key):
        load_config(overrides={section: {field.name: "1"}})


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            {"pipeline": {"chunk_pairs": 4.5}},
            r"'pipeline\.chunk_pairs' must be a whole number in \[1, 4096\], got 4\.5",
        ),
        (
            {"geometry": {"v0_pairs": 1.5}},
            r"'geometry\.v0_pairs' must be a whole number in \[1, 1000000\]",
        ),
        ({"jamming": {"velocity_fraction": 1.0}}, r"'jamming\.velocity_fraction'.*\(0, 1\)"),
        ({"contact": {"density_threshold": 0.0}}, r"'contact\.density_threshold'.*\(0, 1\)"),
        ({"distributions": {"bins": 0}}, r"'distributions\.bins'.*\[1, 100000\]"),
        ({"distributions": {"bins": 10**9}}, r"'distributions\.bins'"),
        ({"binarize": {"opening_radius": 51}}, r"'binarize\.opening_radius'.*\[0, 50\]"),
        ({"binarize": {"block_size": 50}}, r"'binarize\.block_size' must be odd"),
        ({"jamming": {"fit_tau": [0.8, 0.2]}}, r"'jamming\.fit_tau'.*lo < hi"),
        ({"decay": {"fit_range": [3.0, 1.0]}}, r"'decay\.fit_range'.*lo < hi"),
        ({"piv": {"engine": "gpu"}}, r"'piv\.engine' must be one of \"direct\", \"fft\""),
        ({"piv": {"window": True}}, r"'piv\.window' must be a whole number"),
        ({"pipeline": {"jobs": -1}}, r"'pipeline\.jobs'.*\[0, 256\]"),
        ({"scale": {"fps": float("nan")}}, r"'scale\.fps'"),
        ({"pipeline": {"chunk": 3}}, r"unknown config key 'pipeline\.chunk' \(did you mean"),
        ({"piiv": {"window": 16}}, r"unknown config section '\[piiv\]' \(did you mean 'piv'"),
    ],
)
def test_the_issues_examples_are_errors_naming_key_and_range(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(overrides=override)


def test_boundaries_inside_the_range_are_accepted_and_ints_become_floats():
    cfg, _ = load_config(
        overrides={
            "pipeline": {"chunk_pairs": 1, "jobs": 256},
            "jamming": {"jammed_fraction": 1.0},
            "scale": {"px_per_cm": 12},
        }
    )
    assert cfg["pipeline"]["chunk_pairs"] == 1 and cfg["jamming"]["jammed_fraction"] == 1.0
    assert isinstance(cfg["scale"]["px_per_cm"], float)


def test_a_bad_config_fails_before_any_work_with_one_line(tmp_path, capsys):
    """`granpiv analyze -c bad.toml` exits 1 with one stderr line and writes nothing."""
    from granpiv.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nv0_pairs = 1.5\n")
    out = tmp_path / "r.h5"
    rc = main(["analyze", str(REPO / "sample_frames"), "-c", str(bad), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "geometry.v0_pairs" in lines[0] and "[1, 1000000]" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_a_run_that_would_not_fit_in_memory_is_refused_before_any_work(tmp_path, monkeypatch):
    """Sizes are bounded: chunk_pairs x grid x threads against the memory available."""
    import granpiv.pipeline as pipeline
    from granpiv.errors import InputError

    monkeypatch.setattr(pipeline, "_available_memory", lambda: 200_000_000)  # 200 MB
    cfg, _ = load_config(overrides={"pipeline": {"chunk_pairs": 4096, "jobs": 1}})
    out = tmp_path / "r.h5"
    with pytest.raises(InputError, match=r"would need about 1\.\d GB .* 0\.2 GB are available"):
        pipeline.analyze_video(str(REPO / "sample_frames"), out=out, config=cfg)
    assert list(tmp_path.iterdir()) == []
    # the defaults need ~40 MB here: the check passes (the estimate is checked, not the run)
    cfg, _ = load_config(overrides={"pipeline": {"jobs": 1}})
    pipeline._check_memory((320, 560), cfg, 1)


def test_jobs_above_the_cores_are_capped_with_a_note():
    import os

    from granpiv.errors import InputError
    from granpiv.pipeline import _capped_jobs

    cores = os.cpu_count() or 1
    notes: list[str] = []
    assert _capped_jobs(cores + 5, notes) == cores
    assert notes == [f"--jobs {cores + 5} capped to {cores}, the cores of this machine"]
    assert _capped_jobs(0, notes) == 0 and len(notes) == 1
    with pytest.raises(InputError, match="--jobs"):
        _capped_jobs(-1, [])

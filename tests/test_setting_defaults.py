"""No setting's default is repeated in a signature (issue 12: "no copy of a setting outside its
dataclass and configs/"): the keyword defaults of the functions that take a section's settings
one by one are the dataclass's, read from it, so the two cannot drift apart (piv_pair's
32/16 windows against PIVSettings' 16/8 did)."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
from pathlib import Path

import pytest

from granpiv.image.settings import BinarizeSettings
from granpiv.piv.settings import PIVSettings
from granpiv.simconfig import UnitsSettings

PACKAGE = Path(__file__).resolve().parents[1] / "granpiv"

#: function -> (settings class, {parameter: field}); a parameter whose None stands for the
#: setting's sentinel (binarize's threshold, offset, max_hole_area: "ignored", "negative",
#: -1) is translated where the config is read (granpiv.piv.video.binarize_options), not here
TAKE_SETTINGS = {
    "granpiv.piv.passes.piv_pair": (
        PIVSettings,
        {f.name: f.name for f in dataclasses.fields(PIVSettings)},
    ),
    "granpiv.image.binarize.binarize": (
        BinarizeSettings,
        {k: k for k in ("method", "block_size", "opening_radius", "fill_holes", "min_area")},
    ),
    "granpiv.image.binarize.threshold_level": (
        BinarizeSettings,
        {"method": "method", "block_size": "block_size"},
    ),
    "granpiv.synth.twin.twin_setup": (UnitsSettings, {"c_cm_per_s": "c_cm_per_s"}),
}


def _function(dotted: str):
    module, name = dotted.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


@pytest.mark.parametrize("dotted", sorted(TAKE_SETTINGS))
def test_signature_defaults_are_the_settings_defaults(dotted):
    cls, params = TAKE_SETTINGS[dotted]
    sig = inspect.signature(_function(dotted))
    want = cls()
    for param, field in params.items():
        assert sig.parameters[param].default == getattr(want, field), (dotted, param)


def test_piv_pair_analyses_with_the_piv_sections_windows():
    sig = inspect.signature(_function("granpiv.piv.passes.piv_pair"))
    assert (sig.parameters["window"].default, sig.parameters["step"].default) == (16, 8)


#: section fields that functions of the piv and image layers take by the same name
_FIELDS = {f.name for cls in (PIVSettings, BinarizeSettings) for f in dataclasses.fields(cls)}
#: the same name meaning something else: "path function parameter" -> what it is
OTHER_MEANING = {
    "granpiv/image/background.py estimate_background method": "the background's method",
    "granpiv/piv/export.py export_fields invert": "the --invert flag, ORed with the config's",
}


def _literal_defaults(root: Path):
    """``"path function parameter"`` of every literal, non-None keyword default named like a
    [piv] or [binarize] setting in ``root``."""
    for path in sorted(root.rglob("*.py")):
        rel = str(path.relative_to(PACKAGE.parent))
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            a = node.args
            pos = a.posonlyargs + a.args
            pairs = list(zip(pos[len(pos) - len(a.defaults) :], a.defaults, strict=True))
            pairs += [(p, d) for p, d in zip(a.kwonlyargs, a.kw_defaults, strict=True) if d]
            for p, d in pairs:
                literal = isinstance(d, ast.Constant) and d.value is not None
                if p.arg in _FIELDS and literal:
                    yield f"{rel} {node.name} {p.arg}"


def test_no_piv_or_image_function_repeats_a_settings_default():
    found = [
        k
        for root in (PACKAGE / "piv", PACKAGE / "image")
        for k in _literal_defaults(root)
        if k not in OTHER_MEANING
    ]
    assert not found, "take the default from the settings dataclass:\n" + "\n".join(found)

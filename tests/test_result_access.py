"""Results are read through the classes that write them (issue 12): no module of granpiv/ but
the stages (granpiv/analysis/stages/) and the writer (granpiv/io/results.py) names a group,
dataset or attribute of a result file by a string literal.

The check reads the code (``ast``), as tests/test_function_length.py does, and flags

- a group subscript followed by a dataset of that group, ``attrs`` or ``.attrs``
  (``f["energy"]["time"]``, ``d["jamming"]["attrs"]``, ``f["geometry"].attrs``), or a path
  literal (``f["piv/u"]``);
- a group subscript of an open file (``f["energy"]``, ``writer.file["piv"]``);
- an attribute read by name (``x.attrs["t0"]``, ``x.attrs.get("t_jam_share")``) that a stage
  result or the root of a result stores.

Config sections share the groups' names (``cfg["jamming"]["fit_tau"]``); they are not
flagged, as no dataset of a group is named like a key of its section.  The allow-list names
the few functions that read or write a result's groups by name on purpose, each with why.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from granpiv.analysis.results import STAGE_RESULTS
from granpiv.io.results import PIV_DATASETS, SERIES

PACKAGE = Path(__file__).resolve().parents[1] / "granpiv"

#: where the names live: every function there may use them
OWNERS = ("granpiv/analysis/stages/", "granpiv/io/results.py")

#: "path function": why it names result groups itself
ALLOWED = {
    # granpiv/pipeline.py writes a result through the ResultWriter and reads its .partial back
    "granpiv/pipeline.py store": "the window centres as the writer stored them (/piv x, y)",
    "granpiv/pipeline.py _replay_stored": "a resumed .partial's /piv pairs, replayed to stages",
    "granpiv/pipeline.py read_pairs": "the stages' RunContext.read_pairs: the .partial's /piv",
    "granpiv/io/fields.py __init__": "granpiv piv's writer (sets /piv/E_T's units in px)",
    "granpiv/io/truth.py __init__": "a frame stack's px_per_cm (a synthetic video, no result)",
    "granpiv/campaign/ensemble.py write_ensemble": "the ensemble file's own writer",
    "granpiv/campaign/ensemble.py ensemble_summary": "the ensemble file's own reader",
}

#: root attributes of a result that are read through granpiv.io.results.RunInfo
ROOT_ATTRS = {"px_per_cm", "frame_range", "config_effective", "campaign_label"}


def _names() -> tuple[dict[str, set[str]], set[str]]:
    """``({group: its dataset names}, attribute names)`` of a result file."""
    datasets: dict[str, set[str]] = {}
    attrs: set[str] = set(ROOT_ATTRS)
    for cls in STAGE_RESULTS.values():
        names = datasets.setdefault(cls.GROUP, set())
        for f in dataclasses.fields(cls):
            key = f.metadata.get("name") or f.name
            if f.metadata.get("kind") in ("dataset", "prefixed"):
                names.add(key)
            elif f.metadata.get("kind") == "attribute":
                attrs.add(key)
    datasets["piv"] = {"x", "y", *PIV_DATASETS, *SERIES}
    datasets["frames"] = {"time"}
    return datasets, attrs


def _literal(node) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    return None


def _is_file(node) -> bool:
    """An expression that is, by the code's conventions, an open HDF5 file."""
    if isinstance(node, ast.Name):
        return node.id in ("f", "h5", "fh")
    return isinstance(node, ast.Attribute) and node.attr == "file"


def _dataset_of(name: str, datasets: set[str]) -> bool:
    return name in datasets or name.startswith("prediction_p") and "prediction_p" in datasets


def _flags(tree: ast.AST, datasets: dict[str, set[str]], attrs: set[str]):
    """``(line, what)`` of every place naming a result's group, dataset or attribute."""
    parents = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[child] = node
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript):
            key = _literal(node.slice)
            if key is None:
                continue
            head = key.split("/")[0]
            if "/" in key and head in datasets:
                yield node.lineno, f"path {key!r}"
                continue
            if key in datasets:
                up = parents.get(node)
                if isinstance(up, ast.Attribute) and up.attr == "attrs":
                    yield node.lineno, f"[{key!r}].attrs"
                elif isinstance(up, ast.Subscript) and up.value is node:
                    inner = _literal(up.slice)
                    if inner == "attrs" or (inner and _dataset_of(inner, datasets[key])):
                        yield node.lineno, f"[{key!r}][{inner!r}]"
                elif _is_file(node.value):
                    yield node.lineno, f"a file's [{key!r}]"
            is_attrs = isinstance(node.value, ast.Attribute) and node.value.attr == "attrs"
            if is_attrs and key in attrs and isinstance(node.ctx, ast.Load):
                yield node.lineno, f".attrs[{key!r}]"
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            fn = node.func
            on_attrs = isinstance(fn.value, ast.Attribute) and fn.value.attr == "attrs"
            if fn.attr == "get" and on_attrs and node.args:
                key = _literal(node.args[0])
                if key in attrs:
                    yield node.lineno, f".attrs.get({key!r})"


def _function_at(tree: ast.AST, line: int) -> str:
    """The innermost function holding ``line`` ("" at module level)."""
    best, span = "", None
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            if node.lineno <= line <= node.end_lineno:
                size = node.end_lineno - node.lineno
                if span is None or size < span:
                    best, span = node.name, size
    return best


def named_result_access(root: Path = PACKAGE) -> list[str]:
    """``"path:line function: what"`` of every access outside the owners and the allow-list."""
    datasets, attrs = _names()
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = str(path.relative_to(root.parent))
        if rel.startswith(OWNERS):
            continue
        tree = ast.parse(path.read_text())
        for line, what in _flags(tree, datasets, attrs):
            fn = _function_at(tree, line)
            if f"{rel} {fn}" not in ALLOWED:
                out.append(f"{rel}:{line} {fn}: {what}")
    return out


def test_no_module_reads_a_result_by_group_or_dataset_name():
    found = named_result_access()
    assert not found, (
        "read results with granpiv.analysis.results.read_result (or a stage's XResult.read, "
        "granpiv.io.results.read_piv / read_piv_pair / read_frames / read_run_info):\n"
        + "\n".join(found)
    )


def test_the_allow_list_has_no_stale_entries():
    datasets, attrs = _names()
    used = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = str(path.relative_to(PACKAGE.parent))
        tree = ast.parse(path.read_text())
        used |= {f"{rel} {_function_at(tree, line)}" for line, _ in _flags(tree, datasets, attrs)}
    assert set(ALLOWED) <= used, sorted(set(ALLOWED) - used)


@pytest.mark.parametrize(
    "code",
    [
        'f["energy"]["time"][:]',
        'f["jamming"].attrs["t_jam"]',
        'exp["result"]["jamming"]["attrs"]',
        'g = f["piv"]',
        'w = h["piv/weight"][:]',
        'x = writer.file["piv"]',
        'en.attrs.get("t_jam_share", 0.0)',
        'float(f.attrs["px_per_cm"])',
        'r["distributions"]["exp_slope_vx"]',
        'j["jamming"]["prediction_p1.5"]',
    ],
)
def test_the_check_sees_each_kind_of_named_access(code):
    datasets, attrs = _names()
    assert list(_flags(ast.parse(code), datasets, attrs))


@pytest.mark.parametrize(
    "code",
    [
        'cfg["jamming"]["fit_tau"]',
        'config["piv"]["window"]',
        'exps[0]["config"]["distributions"]["tail_min"]',
        'tr["energy"][a:b]',
        'f.attrs["kind"] = "ensemble"',
    ],
)
def test_the_check_leaves_config_sections_and_other_files_alone(code):
    datasets, attrs = _names()
    assert not list(_flags(ast.parse(code), datasets, attrs))

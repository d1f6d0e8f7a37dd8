"""Project-level contracts: import layers, README's commands match CI."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_import_layers_contract_holds():
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter not installed (it is in the test extra)")
    out = subprocess.run([exe], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_readme_opens_with_the_two_commands_and_ci_runs_the_test_one():
    text = (REPO / "README.md").read_text()
    first_block = text.split("```")[1]  # the first fenced block holds the two commands
    cmds = [ln for ln in first_block.splitlines() if re.match(r"^(pip|python|granpiv|bash) ", ln)]
    assert len(cmds) == 2
    assert "granpiv analyze sample_frames/" in cmds[0]
    assert "[test]" in cmds[1] and "pytest" in cmds[1]
    ci = (REPO / ".ci" / "run").read_text()
    patterns = re.findall(r'grep -m1 -E "(.+?)" README.md', ci)
    assert len(patterns) == 2, "CI must pick README's two lines"
    for pattern, cmd in zip(patterns, cmds, strict=True):  # in README's order
        matches = [ln for ln in text.splitlines() if re.search(pattern, ln)]
        assert matches[0] == cmd, f"CI must run exactly README's line {cmd!r}"


def test_test_modules_have_unique_basenames():
    """pytest's rootdir import mode would import two same-named test files as one module."""
    names: dict[str, Path] = {}
    for f in (REPO / "tests").rglob("test_*.py"):
        if (f.parent / "__init__.py").exists():
            continue  # inside a test package: imported under the package's name
        assert f.name not in names, f"{f} and {names[f.name]} share a module name"
        names[f.name] = f


def test_subpackages_export_lazily_through_one_helper():
    """granpiv.io, piv, synth and analysis use granpiv._lazy; nothing heavy loads on import."""
    import subprocess
    import sys

    code = (
        "import sys, granpiv.io, granpiv.piv, granpiv.synth, granpiv.analysis\n"
        "heavy = [m for m in ('numba', 'cv2', 'h5py', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert 'open_frames' in dir(granpiv.io) and 'STAGES' in dir(granpiv.analysis)\n"
        "from granpiv.analysis import STAGES\n"
        "from granpiv.synth import Camera\n"
        "try:\n    granpiv.synth.no_such_name\nexcept AttributeError as e:\n    print(e)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert "granpiv.synth" in r.stdout and "no_such_name" in r.stdout
    for pkg in ("io", "piv", "synth", "analysis"):
        text = (REPO / "granpiv" / pkg / "__init__.py").read_text()
        assert "lazy_exports(" in text and "def __getattr__" not in text, pkg


def test_architecture_page_is_short():
    """Issue 12: docs/architecture.md is a short map (<= 15 kB), not a notebook."""
    page = REPO / "docs" / "architecture.md"
    assert page.stat().st_size <= 15_000

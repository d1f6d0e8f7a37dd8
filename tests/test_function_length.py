"""No function in granpiv/ is longer than MAX_LINES lines, docstrings not counted (issue 12).

Numba kernels may be longer when they say why: a comment ``# long: <reason>`` on the line
of their ``def`` or the line above it.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "granpiv"

#: the issue's limit: a function a reader can hold in mind
MAX_LINES = 120


def _length(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of a function without its docstring (decorators excluded)."""
    n = node.end_lineno - node.lineno + 1
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        if isinstance(body[0].value.value, str):
            n -= body[0].end_lineno - body[0].lineno + 1
    return n


def function_lengths(root: Path = PACKAGE) -> list[tuple[int, str, bool]]:
    """``(lines, "path:line name", excused)`` of every function under ``root``."""
    out = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                near = " ".join(lines[max(node.lineno - 2, 0) : node.lineno])
                excused = "# long:" in near
                out.append(
                    (
                        _length(node),
                        f"{path.relative_to(root.parent)}:{node.lineno} {node.name}",
                        excused,
                    )
                )
    return out


#: over the limit today, being split by another change (remove the entry when it lands):
#: path and function name -> who splits it
PENDING: dict[str, str] = {}  # "path name": "why, and the issue that will shorten it"


def _name(where: str) -> str:
    path, rest = where.split(":", 1)
    return f"{path} {rest.split()[1]}"


def test_no_function_is_longer_than_the_limit():
    too_long = [
        (n, where)
        for n, where, excused in function_lengths()
        if n > MAX_LINES and not excused and _name(where) not in PENDING
    ]
    assert not too_long, f"functions over {MAX_LINES} lines: {sorted(too_long, reverse=True)}"


def test_pending_entries_are_still_needed():
    """An entry of PENDING whose function is now short (or gone) must be removed."""
    over = {_name(w) for n, w, _ in function_lengths() if n > MAX_LINES}
    assert set(PENDING) <= over, f"remove from PENDING: {sorted(set(PENDING) - over)}"


def test_the_measure_counts_lines_without_the_docstring(tmp_path):
    src = 'def f():\n    """Doc.\n\n    More.\n    """\n    a = 1\n    return a\n'
    (tmp_path / "m.py").write_text(src)
    assert [n for n, _, _ in function_lengths(tmp_path)] == [3]


if __name__ == "__main__":
    for n, where, excused in sorted(function_lengths(), reverse=True)[:15]:
        print(n, where, "(excused)" if excused else "")

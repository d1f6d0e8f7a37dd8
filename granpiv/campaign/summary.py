"""A campaign's index: ``summary.csv``, ``summary.json`` and a self-contained ``index.html``.

The page needs no network: styles, the table-sorting script and every video's E_T/E0 curve
(an inline SVG built here as text) are in the file; it links to each video's plots and
result.  Failed videos are rows in red with their error.  All three files are rewritten
atomically (:func:`granpiv.io.safe.atomic_output`) from the rows, so a rerun of the same
campaign writes the same index.
"""

from __future__ import annotations

import csv
import html
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from granpiv.io.safe import atomic_output

SVG_W, SVG_H = 180, 64  # px of each curve's picture
SVG_POINTS = 200  # at most this many points per curve (the page stays small for long videos)


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_safe(v.item())
    return v


def write_summary(out_dir: str | Path, rows: Sequence[dict[str, Any]]) -> tuple[Path, Path]:
    """``summary.csv`` (empty cells for unknown values) and ``summary.json`` (null)."""
    from granpiv.campaign.runner import COLUMNS

    out = Path(out_dir)
    csv_path, json_path = out / "summary.csv", out / "summary.json"
    with atomic_output(csv_path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(["" if r.get(k) is None else _json_safe(r.get(k)) for k in COLUMNS])
    clean = [{k: _json_safe(r.get(k)) for k in COLUMNS} for r in rows]
    with atomic_output(json_path) as tmp:
        Path(tmp).write_text(json.dumps({"videos": clean}, indent=1) + "\n", encoding="utf-8")
    return csv_path, json_path


def svg_curve(t: np.ndarray, y: np.ndarray, *, width=SVG_W, height=SVG_H, title="") -> str:
    """An inline SVG of ``y(t)`` (E_T/E0 against s from t0): a polyline, the t = 0 line and
    the y = 1 line dashed.  Empty picture with a note when no point is finite."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(y)
    head = (
        f'<svg class="curve" width="{width}" '
        f'height="{height}" viewBox="0 0 {width} {height}" role="img">'
        f"<title>{html.escape(title)}</title>"
        f'<rect x="0" y="0" width="{width}" height="{height}" fill="#fafafa" stroke="#ccc"/>'
    )
    if ok.sum() < 2:
        return head + '<text x="6" y="20" font-size="10">no curve</text></svg>'
    t, y = t[ok], y[ok]
    if t.size > SVG_POINTS:
        idx = np.unique(np.linspace(0, t.size - 1, SVG_POINTS).round().astype(int))
        t, y = t[idx], y[idx]
    t_lo, t_hi = float(t.min()), float(t.max())
    y_lo, y_hi = min(0.0, float(y.min())), max(1.05, float(y.max()))
    pad = 3.0

    def px(tv):
        return pad + (tv - t_lo) / max(t_hi - t_lo, 1e-300) * (width - 2 * pad)

    def py(yv):
        return height - pad - (yv - y_lo) / max(y_hi - y_lo, 1e-300) * (height - 2 * pad)

    pts = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in zip(t, y, strict=True))
    parts = [head]
    parts.append(
        f'<line x1="{pad}" x2="{width - pad}" y1="{py(1.0):.1f}" y2="{py(1.0):.1f}" '
        'stroke="#999" stroke-dasharray="3,3"/>'
    )
    if t_lo < 0 < t_hi:
        parts.append(
            f'<line x1="{px(0.0):.1f}" x2="{px(0.0):.1f}" y1="{pad}" y2="{height - pad}" '
            'stroke="#c60" stroke-dasharray="2,2"/>'
        )
    parts.append(f'<polyline fill="none" stroke="#1f4e9c" stroke-width="1.3" points="{pts}"/>')
    parts.append("</svg>")
    return "".join(parts)


def _curve_of(result: Path) -> tuple[np.ndarray, np.ndarray] | None:
    from granpiv.analysis.stages import EnergyResult
    from granpiv.errors import GranpivError
    from granpiv.io.results import open_result

    try:
        with open_result(result) as f:
            en = EnergyResult.read(f)
        return en.time, en.E_T_norm
    except (GranpivError, OSError, KeyError):
        return None


_CSS = """
body{font-family:sans-serif;margin:1.2em;color:#222}
table{border-collapse:collapse;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:right;vertical-align:middle}
th{background:#eee;cursor:pointer;position:sticky;top:0}
td.text{text-align:left}
tr.failed td{background:#fde0e0;color:#900}
tr.pending td{color:#888}
"""

_JS = """
document.querySelectorAll('th[data-col]').forEach(function(th){
  th.addEventListener('click',function(){
    var tb=th.closest('table').tBodies[0],i=th.cellIndex,asc=th.dataset.asc!=='1';
    th.dataset.asc=asc?'1':'0';
    var rows=Array.prototype.slice.call(tb.rows);
    rows.sort(function(a,b){
      var x=a.cells[i].dataset.v||a.cells[i].textContent;
      var y=b.cells[i].dataset.v||b.cells[i].textContent;
      var nx=parseFloat(x),ny=parseFloat(y),c;
      if(!isNaN(nx)&&!isNaN(ny)){c=nx-ny}else{c=x<y?-1:(x>y?1:0)}
      return asc?c:-c});
    rows.forEach(function(r){tb.appendChild(r)});
  });
});
"""

#: (column, header, format) shown in the table
_SHOWN = (
    ("label", "label", None),
    ("status", "status", None),
    ("t0", "t0 [s]", "{:.4f}"),
    ("E0", "E0", "{:.3g}"),
    ("t_jam", "t_jam [s]", "{:.4f}"),
    ("sigma_exponent", "Σ exponent", "{:.3f}"),
    ("gamma", "γ", "{:.3f}"),
    ("phi0", "φ0", "{:.3f}"),
    ("a_cm", "a [cm]", "{:.3g}"),
    ("v0_cm_s", "v0 [cm/s]", "{:.3g}"),
    ("n_pairs", "pairs", "{:d}"),
    ("seconds", "run [s]", "{:.1f}"),
)


def _cell(row: dict, col: str, fmt: str | None) -> str:
    v = row.get(col)
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '<td data-v="">–</td>'
    text = fmt.format(v) if fmt else str(v)
    cls = "" if fmt else ' class="text"'
    if col in ("sigma_exponent", "gamma") and row.get(f"{col}_lo") is not None:
        lo, hi = row[f"{col}_lo"], row.get(f"{col}_hi")
        if hi is not None:
            text += f" [{lo:.2f}, {hi:.2f}]"
    return f'<td{cls} data-v="{html.escape(str(v))}">{html.escape(text)}</td>'


def write_index(out_dir: str | Path, rows: Sequence[dict[str, Any]]) -> Path:
    """The campaign's page ``index.html`` (self-contained; see the module docstring)."""
    from granpiv.campaign.runner import plots_dir

    out = Path(out_dir)
    n_ok = sum(r["status"] == "ok" for r in rows)
    n_bad = sum(r["status"] == "failed" for r in rows)
    head = (
        "".join(f'<th data-col="{c}">{html.escape(h)}</th>' for c, h, _ in _SHOWN)
        + '<th>E<sub>T</sub>/E<sub>0</sub> vs t − t<sub>0</sub></th><th class="text">files</th>'
    )
    body = []
    for r in rows:
        cells = "".join(_cell(r, c, f) for c, _, f in _SHOWN)
        pic, files = "", ""
        if r["status"] == "ok" and r.get("result"):
            res = out / r["result"]
            curve = _curve_of(res)
            if curve is not None:
                pic = svg_curve(*curve, title=f"{r['label']}: E_T/E0 against t - t0 (s)")
            links = [f'<a href="{html.escape(r["result"])}">result</a>']
            pd = plots_dir(out, r["label"])
            if pd.is_dir():
                for png in sorted(pd.glob("*.png")):
                    rel = f"{pd.name}/{png.name}"
                    links.append(f'<a href="{html.escape(rel)}">{html.escape(png.stem)}</a>')
            files = " ".join(links)
            if r.get("warnings"):
                files += f"<br><small>warnings: {html.escape(str(r['warnings']))}</small>"
        elif r["status"] == "failed":
            files = f"<b>error:</b> {html.escape(str(r.get('error') or ''))}"
        body.append(
            f'<tr class="{html.escape(r["status"])}" data-label="{html.escape(r["label"])}">'
            f'{cells}<td class="pic">{pic}</td><td class="text">{files}</td></tr>'
        )
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        "<title>granpiv campaign</title>"
        f"<style>{_CSS}</style></head><body>"
        f"<h1>granpiv campaign: {len(rows)} videos</h1>"
        f'<p id="counts">{n_ok} analysed, {n_bad} failed'
        f", {len(rows) - n_ok - n_bad} pending. Units: s, cm, cm/s; E0 in white px cm²/s²; "
        "t0 on each video's clock, t_jam from t0. Click a header to sort. "
        'Data: <a href="summary.csv">summary.csv</a>, '
        '<a href="summary.json">summary.json</a>.</p>'
        f'<table id="summary"><thead><tr>{head}</tr></thead><tbody>'
        + "\n".join(body)
        + f"</tbody></table><script>{_JS}</script></body></html>\n"
    )
    path = out / "index.html"
    with atomic_output(path) as tmp:
        Path(tmp).write_text(page, encoding="utf-8")
    return path

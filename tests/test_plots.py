"""Plots a person uses: the run named on each, png/pdf/svg, a perceptually uniform montage
with a colour bar in cm/s and a scale bar in cm, fit lines in the legends (issue 10)."""

from __future__ import annotations

from pathlib import Path

import pytest

from granpiv import __version__
from granpiv.cli import main

REPO = Path(__file__).resolve().parents[1]
NAMES = {"energy_linear", "energy_log", "sigma_tau", "late_decay", "P_vx", "P_vy", "montage"}
MAGIC = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("plots") / "sample.h5"
    args = ["analyze", str(REPO / "sample_frames"), "--out", str(out), "-q", "--jobs", "1"]
    assert main(args) == 0
    return out


@pytest.mark.parametrize("fmt", ["pdf", "svg"])
def test_plot_format(result, tmp_path, fmt):
    folder = tmp_path / fmt
    assert main(["report", str(result), "--plots", str(folder), "--plot-format", fmt]) == 0
    files = sorted(folder.iterdir())
    assert {p.stem for p in files} == NAMES and {p.suffix for p in files} == {f".{fmt}"}
    for p in files:
        assert p.read_bytes().startswith(MAGIC[fmt])


def test_every_plot_names_its_run_and_the_montage_is_readable(result):
    from granpiv.analysis.results import read_result
    from granpiv.figures.analysis import make_plots

    res = read_result(result)
    figs = make_plots(res)
    assert set(figs) == NAMES
    label = f"sample_frames  ·  granpiv {__version__}"  # the result's input and version
    for name, fig in figs.items():
        assert label in [t.get_text() for t in fig.texts], name
    mont = figs["montage"]
    ax = mont.axes[0]
    (im,) = ax.get_images()
    assert im.get_cmap().name == "viridis"  # perceptually uniform, not jet
    v0 = res.distributions.v0
    assert im.get_clim()[1] == pytest.approx(1.2 * v0)  # the colours are in cm/s
    assert "cm/s" in mont.axes[1].get_ylabel()  # the colour bar
    assert any(t.get_text().endswith(" cm") for t in ax.texts)  # the scale bar
    for name, want in (("sigma_tau", "fit: exponent"), ("late_decay", "gamma")):
        labels = [t.get_text() for t in figs[name].axes[0].get_legend().get_texts()]
        assert any(want in lab for lab in labels), (name, labels)
    labels = [t.get_text() for t in figs["P_vx"].axes[0].get_legend().get_texts()]
    assert any("exp. tail fit" in lab for lab in labels)

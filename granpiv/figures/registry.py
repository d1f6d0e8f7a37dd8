"""The one list of ``granpiv figures``' figures: name, number, file, data, maker, description.

Adding a figure is one :class:`FigureEntry` here and its maker (a function of the data dict
returning a :class:`matplotlib.figure.Figure`) in :mod:`granpiv.figures.paper`; the CLI's
``--only`` choices and help are generated from this list.  No heavy imports here.
"""

from __future__ import annotations

import dataclasses

#: Data items a figure can need (computed, or read from the cache, by ``make_figures``).
DATA_ITEMS = ("binary", "experiments", "ellipses")


@dataclasses.dataclass(frozen=True)
class FigureEntry:
    """One figure.

    Attributes
    ----------
    name : str
        Its ``--only`` name.
    number : int
        The paper's figure number.
    filename : str
        PNG written into the output folder.
    needs : tuple of str
        Data items (:data:`DATA_ITEMS`).
    maker : str
        Function of :mod:`granpiv.figures.paper` taking the data dict.
    description : str
        One line for the help.
    synthetic : bool
        Needs the synthetic experiments' videos or simulations (not drawn from analysed
        results alone, ``--experiments``).
    """

    name: str
    number: int
    filename: str
    needs: tuple[str, ...]
    maker: str
    description: str
    synthetic: bool = False


FIGURES: tuple[FigureEntry, ...] = (
    FigureEntry("binary", 2, "fig2_binary_collisions.png", ("binary",), "make_binary",
                "binary collisions: p and L after vs before (15 MD collisions)"),
    FigureEntry("frames", 3, "fig3_cluster_frames.png", ("experiments",), "make_frames",
                "frames of a synthetic experiment video and its MD coloured by spin", True),
    FigureEntry("energy", 4, "fig4_energy.png", ("experiments",), "make_energy",
                "E_T/E0 of the experiments (PIV); E_T, E_R of their simulations"),
    FigureEntry("montage", 5, "fig5_velocity_montage.png", ("experiments",), "make_montage",
                "one experiment's particles coloured by |v|/v0 (PIV)"),
    FigureEntry("sigma", 6, "fig6_sigma.png", ("experiments", "ellipses"), "make_sigma",
                "Sigma vs tau (experiments, simulations) and the three ellipse runs"),
    FigureEntry("decay", 7, "fig7_late_decay.png", ("experiments",), "make_decay",
                "E_T/E0 vs t - t_jam with the gamma fit and its band"),
    FigureEntry("distributions", 8, "fig8_distributions.png", ("experiments",),
                "make_distributions", "P(v_x), P(v_y) with tail fits and the one-particle floor"),
)  # fmt: skip

BY_NAME = {f.name: f for f in FIGURES}


def help_text() -> str:
    """The ``--only`` help: every figure's name, number and content."""
    return "Comma-separated figures (default: all): " + "; ".join(
        f"{f.name} (Fig. {f.number}: {f.description})" for f in FIGURES
    )

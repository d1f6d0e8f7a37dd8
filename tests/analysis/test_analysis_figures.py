"""Analysis plots: each takes ax=None and returns its figure; the montage paints speeds."""

import numpy as np
import pytest

from granpiv.figures import analysis as fa


def _calls():
    t = np.linspace(-0.05, 1.0, 50)
    e = np.where(t < 0, 1.0, 0.1 + 0.9 * np.exp(-t / 0.05))
    edges = np.linspace(-3, 3, 61)
    P = np.exp(-np.abs(0.5 * (edges[1:] + edges[:-1])) / 0.3)[None, :].repeat(2, axis=0)
    b = np.zeros((2, 40, 60), dtype=bool)
    b[:, 10:20, 10:30] = True
    u = np.full((2, 3, 4), 25.0)
    return [
        (fa.plot_energy, (t, e), {"t_jam": 0.1}),
        (fa.plot_energy, (t, e), {"log": True}),
        (
            fa.plot_sigma,
            (t / 0.1, 1 - e),
            {
                "predictions": {1.0: np.clip(t / 0.1, 0, None) ** 1.5},
                "fit": (1.5, (1.4, 1.6), 1.0),
                "fit_tau": (0.2, 0.8),
                "preferred": 1.0,
            },
        ),
        (
            fa.plot_late_decay,
            (t - 0.1, e),
            {"gamma": 1.8, "gamma_ci": (1.6, 2.0), "prefactor": 0.1, "fit_range": (0.1, 0.9)},
        ),
        (
            fa.plot_distribution,
            (edges, P, np.array([-0.01, 0.5])),
            {"floor": np.array([0.05, 0.05]), "slopes": np.array([np.nan, -3.3])},
        ),
        (
            fa.plot_montage,
            (
                b,
                u,
                0 * u,
                np.array([8.0, 24, 40, 56]),
                np.array([5.0, 20, 35]),
                50.0,
                np.array([-0.01, 0.05]),
            ),
            {},
        ),
    ]


@pytest.mark.parametrize("call", range(6))
def test_every_plot_returns_its_figure_with_or_without_ax(call):
    from matplotlib.figure import Figure

    fn, args, kw = _calls()[call]
    fig = fn(*args, **kw)
    assert isinstance(fig, Figure) and fig.axes
    host = Figure()
    ax = host.add_subplot()
    assert fn(*args, ax=ax, **kw) is host


def test_speed_image_takes_the_nearest_window_and_blanks_the_background():
    b = np.zeros((32, 64), dtype=bool)
    b[:, 0:8] = True
    b[:, 56:] = True
    u = np.array([[10.0, 20.0, 30.0, 40.0]])
    img = fa.speed_image(b, u, 0 * u, np.array([8.0, 24, 40, 56]), np.array([16.0]), 40.0)
    assert np.all(img[:, :8] == 0.25) and np.all(img[:, 56:] == 1.0)
    assert np.all(np.isnan(img[:, 8:56]))

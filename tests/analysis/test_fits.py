"""Power-law and line fits: exponents recovered, intervals honest."""

import numpy as np
import pytest

from granpiv.analysis.fits import linear_fit, log_bin, power_law_fit
from granpiv.errors import InputError

EXPONENT_TOL = 0.02
COVERAGE_RANGE = (0.90, 0.99)  # 95 % intervals over 400 noisy repeats


def test_power_law_fit_recovers_exponent_and_prefactor_of_clean_data():
    x = np.geomspace(0.1, 10, 30)
    fit = power_law_fit(x, 2.5 * x**1.5)
    assert abs(fit.exponent - 1.5) < 1e-10
    assert fit.prefactor == pytest.approx(2.5, rel=1e-10)
    assert fit.n == 30


def test_power_law_interval_covers_truth_about_95_percent_of_the_time(rng):
    x = np.geomspace(0.2, 0.8, 12)
    hits = 0
    for _ in range(400):
        y = 0.3 * x**1.5 * np.exp(0.05 * rng.standard_normal(x.size))
        lo, hi = power_law_fit(x, y).exponent_ci
        hits += lo <= 1.5 <= hi
    assert COVERAGE_RANGE[0] <= hits / 400 <= COVERAGE_RANGE[1]


def test_range_selection_and_nonpositive_points_are_dropped():
    x = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 4.0, 100.0])
    y = np.zeros_like(x)
    y[x > 0] = x[x > 0] ** -2.0
    y[-1] = -5.0
    fit = power_law_fit(x, y, x_range=(0.4, 5.0))
    assert fit.n == 4 and abs(fit.exponent + 2.0) < EXPONENT_TOL


def test_too_few_points_is_a_clear_error():
    with pytest.raises(InputError, match="2 or more"):
        power_law_fit([1.0, 2.0], [1.0, 2.0], x_range=(1.5, 3.0))


def test_log_bin_gives_each_decade_equal_weight():
    x = np.linspace(1, 1000, 100000)  # dense at large x
    bx, by = log_bin(x, x**-1.8, per_decade=5)
    assert 14 <= bx.size <= 16
    fit = power_law_fit(bx, by)
    assert abs(fit.exponent + 1.8) < EXPONENT_TOL


def test_linear_fit_matches_numpy_polyfit(rng):
    x = rng.uniform(0, 5, 50)
    y = 3 * x - 1 + rng.standard_normal(50)
    fit = linear_fit(x, y)
    slope, icpt = np.polyfit(x, y, 1)
    assert fit.slope == pytest.approx(slope) and fit.intercept == pytest.approx(icpt)
    assert fit.slope_ci[0] < fit.slope < fit.slope_ci[1]


def test_t_quantiles_are_scipys_own_in_and_beyond_the_table():
    """The tabulated quantiles (issue 17: no scipy import on analyze's path) are exactly
    scipy's, at every tabulated dof; other levels and larger dof still ask scipy."""
    from scipy.special import stdtrit

    from granpiv.analysis import _t_table
    from granpiv.analysis.fits import _t_quantile

    dofs = np.arange(1, _t_table.DOF_MAX + 1)
    want = stdtrit(dofs, 0.5 + _t_table.LEVEL / 2.0)
    got = np.array([_t_quantile(_t_table.LEVEL, int(d)) for d in dofs])
    assert np.array_equal(got, want)
    for conf, dof in ((0.95, _t_table.DOF_MAX + 1), (0.9, 7), (0.99, 3), (0.95, 2.5)):
        assert _t_quantile(conf, dof) == float(stdtrit(dof, 0.5 + conf / 2.0))
    assert _t_quantile(0.95, 0) == float("inf")


def test_linear_fit_does_not_import_scipy_at_the_default_level():
    """A fresh interpreter fitting a line at the default level loads no scipy module."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": repo}
    code = (
        "import sys, numpy as np; from granpiv.analysis.fits import linear_fit; "
        "f = linear_fit(np.arange(9.0), np.arange(9.0) ** 1.5); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))"
    )
    cmd = [sys.executable, "-c", code]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=repo, env=env)
    assert out.stdout.strip() == "[]"

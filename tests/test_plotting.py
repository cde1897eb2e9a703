import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from rlpractice.plotting import curve_band, moving_average, plot_learning_curves, save_figure


def test_moving_average_matches_direct_computation():
    y = np.array([1.0, 3.0, 5.0, 7.0])
    np.testing.assert_allclose(moving_average(y, 2), [1.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(moving_average(y, 1), y)
    with pytest.raises(ValueError, match="window"):
        moving_average(y, 0)


def test_curve_band_interpolates_runs_on_a_common_grid():
    run_a = (np.array([0.0, 10.0]), np.array([0.0, 10.0]))
    run_b = (np.array([0.0, 5.0, 20.0]), np.array([2.0, 7.0, 22.0]))
    grid, mean, low, high = curve_band([run_a, run_b], points=11)
    assert grid[0] == 0 and grid[-1] == 10  # only the range both runs cover
    np.testing.assert_allclose(low, grid)
    np.testing.assert_allclose(high, grid + 2)
    np.testing.assert_allclose(mean, grid + 1)


def test_curve_band_rejects_bad_input():
    with pytest.raises(ValueError, match="band"):
        curve_band([np.ones(3)], band="std")
    with pytest.raises(ValueError, match="at least one"):
        curve_band([])
    with pytest.raises(ValueError, match="equal-length"):
        curve_band([(np.arange(3), np.arange(4))])


def test_plot_and_save(tmp_path):
    ax = plot_learning_curves({"a": [np.arange(5.0), np.arange(5.0) + 1], "b": [np.ones(4)]})
    assert len(ax.lines) == 2 and "a (2 runs)" in [t.get_text() for t in ax.get_legend().texts]
    path = save_figure(ax.figure, tmp_path / "sub" / "curve.png")
    assert path.exists() and path.stat().st_size > 0

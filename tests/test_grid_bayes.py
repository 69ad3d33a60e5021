"""The exact grid Bayes filter of section 5.4 (studies/unobservable/grid_bayes.py) against
the Kalman filter, which is the exact Bayes filter of a linear-Gaussian system."""

from __future__ import annotations

import numpy as np
import pytest

from empc_cli.studies.unobservable.grid_bayes import KERNEL_SDS, _predict, grid_bayes_filter


def _kalman(a, b, c, var_w, var_v, m0, p0, u, y):
    mean, var = [], []
    m, p = m0, p0
    for k in range(len(y)):
        gain = p * c / (c * c * p + var_v)
        m, p = m + gain * (y[k] - c * m), (1 - gain * c) * p
        mean.append(m)
        var.append(p)
        m, p = a * m + b * u[k], a * a * p + var_w
    return np.array(mean), np.array(var)


@pytest.mark.parametrize("c", [1.0, 0.2])  # well and poorly observed
def test_linear_gaussian_grid_filter_equals_the_kalman_filter(c):
    rng = np.random.default_rng(0)
    a, b, var_w, var_v, m0, p0, steps = 0.95, 0.5, 0.01, 0.1, 0.5, 0.02, 60
    u = rng.normal(0.0, 0.3, steps)
    x, y = m0, np.empty(steps)
    for k in range(steps):
        y[k] = c * x + rng.normal(0.0, np.sqrt(var_v))
        x = a * x + b * u[k] + rng.normal(0.0, np.sqrt(var_w))
    grid = np.linspace(-6.0, 6.0, 1201)
    mean, var = grid_bayes_filter(
        lambda g, u_k: a * g + b * u_k, lambda g: c * g, var_w, var_v, m0, p0, u, y, grid
    )
    kf_mean, kf_var = _kalman(a, b, c, var_w, var_v, m0, p0, u, y)
    np.testing.assert_allclose(mean, kf_mean, atol=1e-6)
    np.testing.assert_allclose(var, kf_var, rtol=1e-4)


def test_without_information_the_posterior_is_the_propagated_prior():
    """var_v huge: the measurements say nothing, the mean follows the noise-free model."""
    u = np.full(10, 0.1)
    grid = np.linspace(-5.0, 5.0, 2001)
    mean, var = grid_bayes_filter(
        lambda g, u_k: g + u_k, lambda g: g**3, 0.01, 1e12, 0.5, 0.02, u, np.zeros(10), grid
    )
    np.testing.assert_allclose(mean, 0.5 + 0.1 * np.arange(10), atol=1e-6)
    np.testing.assert_allclose(var, 0.02 + 0.01 * np.arange(10), rtol=1e-4)


def test_a_bad_grid_is_refused():
    with pytest.raises(ValueError, match="grid"):
        grid_bayes_filter(lambda g, u: g, lambda g: g, 1, 1, 0, 1, [0.0], [0.0], np.zeros(3))


def _full_kernel_filter(f, h, var_w, var_v, m0, p0, u, y, grid):
    """The filter with the whole (grid x grid) predict kernel, no cut: the reference for
    the banded kernel of grid_bayes.py."""
    p = np.exp(-0.5 * (grid - m0) ** 2 / p0)
    p /= p.sum()
    mean = np.empty(len(y))
    for k in range(len(y)):
        p = p * np.exp(-0.5 * (y[k] - h(grid)) ** 2 / var_v)
        p /= p.sum()
        mean[k] = p @ grid
        kernel = np.exp(-0.5 * (grid[:, None] - f(grid, u[k])[None, :]) ** 2 / var_w)
        p = (kernel / kernel.sum(axis=0, keepdims=True)) @ p
    return mean


def test_the_banded_predict_kernel_gives_the_full_kernel_posterior():
    """Section 5.4's plant (5.61) on its loop's kind of records: the kernel cut at
    KERNEL_SDS sd moves the posterior mean by less than 1e-13 (cut at 6 sd: 1e-8)."""
    rng = np.random.default_rng(1)
    steps, var_w, var_v = 120, 0.01, 0.1
    u = rng.normal(0.0, 0.5, steps)
    x, y = 0.3, np.empty(steps)
    for k in range(steps):
        y[k] = x**3 + rng.normal(0.0, np.sqrt(var_v))
        x = x + (0.1 * x + 1.0) * u[k] + rng.normal(0.0, np.sqrt(var_w))
    grid = np.linspace(-5.0, 5.0, 401)
    f = lambda g, u_k: g + (0.1 * g + 1.0) * u_k  # noqa: E731
    h = lambda g: np.copysign(np.abs(g) ** 3, g)  # noqa: E731
    mean, _ = grid_bayes_filter(f, h, var_w, var_v, 0.0, 1.0, u, y, grid)
    reference = _full_kernel_filter(f, h, var_w, var_v, 0.0, 1.0, u, y, grid)
    assert np.max(np.abs(reference)) > 0.5  # a posterior that moves
    np.testing.assert_allclose(mean, reference, rtol=0, atol=1e-13)


def _every_column_predict(grid, centres, var_w, p):
    """The predict step computed on every column, those with p_j = 0 too (grid_bayes.py
    before it left them out): the bitwise reference of :func:`_predict`."""
    reach = KERNEL_SDS * np.sqrt(var_w)
    first = np.searchsorted(grid, centres - reach)
    width = int(np.max(np.searchsorted(grid, centres + reach) - first, initial=0))
    rows = first[:, None] + np.arange(width)
    on_grid = rows < grid.size
    rows = np.minimum(rows, grid.size - 1)
    kernel = np.where(on_grid, np.exp(-0.5 * (grid[rows] - centres[:, None]) ** 2 / var_w), 0.0)
    total = kernel.sum(axis=1, keepdims=True)
    total[total == 0.0] = np.inf
    weights = kernel * (p[:, None] / total)
    return np.bincount(rows.ravel(), weights=weights.ravel(), minlength=grid.size)


def test_leaving_out_the_columns_without_mass_changes_no_bit():
    """Section 5.4's grid and noise: posteriors with most of the grid at exactly 0 (as the
    filter's are after an update), centres near and beyond the grid's ends, a column band
    wider than a column's own reach (the band width is every column's): the predict step
    without the zero columns is bitwise the one over every column."""
    rng = np.random.default_rng(3)
    grid = np.linspace(-5.0, 5.0, 401)
    var_w = 0.01
    for trial in range(200):
        centre = rng.uniform(-6.0, 6.0)
        spread = rng.uniform(0.05, 3.0)
        p = np.exp(-0.5 * ((grid - centre) / spread) ** 2 * rng.uniform(1.0, 400.0))
        p[rng.random(grid.size) < 0.2] = 0.0
        if not p.any():
            continue
        p /= p.sum()
        u = rng.normal(0.0, 1.0)
        centres = grid + (0.1 * grid + 1.0) * u * rng.uniform(0.1, 2.0) * (trial % 3)
        new, reference = (
            _predict(grid, centres, var_w, p),
            _every_column_predict(grid, centres, var_w, p),
        )
        assert np.mean(p == 0.0) > 0.1
        np.testing.assert_array_equal(new, reference)

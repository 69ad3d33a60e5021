"""The exact Bayes filter of a scalar state on a grid: the best any estimator can do.

For x_{k+1} = f(x_k, u_k) + w_k, y_k = h(x_k) + v_k with Gaussian w, v (section 5.4's
(5.61)), the posterior density p(x_k | y_0..y_k) is carried on a fine uniform grid:

- update: p(x_k | y_0..y_k) ~ p(x_k | y_0..y_{k-1}) N(y_k; h(x_k), var_v)
- predict: p(x_{k+1} | y_0..y_k) = sum_j N(x_{k+1}; f(x_j, u_k), var_w) p(x_j | y_0..y_k) dx

The posterior mean is the minimum mean-square-error estimate of x_k given the measurements
and inputs, so no filter (EKF, UKF, particle filter) can have a smaller expected squared
error on the same records. Run on a loop's recorded (u, y), it says how much of the state
the measurements can reveal at all: the structural reason behind unobs-ukf-tracks.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

FloatArray = np.ndarray
# The predict kernel N(x; f(x_j, u), var_w) is cut KERNEL_SDS process-noise sd from its
# centre, where it is below exp(-KERNEL_SDS^2 / 2) = 2e-22 of its peak: the cut changes the
# posterior by less than 1e-15 (tests/test_grid_bayes.py against the full kernel) and leaves
# 2 KERNEL_SDS sd / grid step points per column (80 of section 5.4's 401): a predict step
# 0.27 ms instead of 2.3-2.9 ms for the full 401 x 401 kernel (measured under load).
KERNEL_SDS = 10.0


def grid_bayes_filter(
    f: Callable[[FloatArray, float], FloatArray],
    h: Callable[[FloatArray], FloatArray],
    var_w: float,
    var_v: float,
    prior_mean: float,
    prior_var: float,
    u: FloatArray,
    y: FloatArray,
    grid: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Posterior mean and variance of x_k given y_0..y_k (k = 0..len(y) - 1).

    ``u[k]`` is applied after ``y[k]`` is measured (the loop of core/loop.py); ``f`` and
    ``h`` take the grid (an array) and return arrays. The grid must cover the state's
    posterior mass: probability outside it is lost (renormalised).
    """
    if grid.ndim != 1 or grid.size < 3 or np.any(np.diff(grid) <= 0):
        raise ValueError("the grid must be a 1-D increasing array of at least 3 points")
    if len(u) != len(y):
        raise ValueError(f"u and y differ in length ({len(u)}, {len(y)})")
    log_p = -0.5 * (grid - prior_mean) ** 2 / prior_var  # prior of x_0, up to a constant
    p = np.exp(log_p - log_p.max())
    p /= p.sum()
    h_grid = h(grid)
    mean, var = np.empty(len(y)), np.empty(len(y))
    for k in range(len(y)):
        log_like = -0.5 * (y[k] - h_grid) ** 2 / var_v  # update with y_k
        p = p * np.exp(log_like - log_like.max())
        total = p.sum()
        if not total > 0.0:
            raise ValueError(f"the posterior left the grid at step {k}")
        p /= total
        mean[k] = float(p @ grid)
        var[k] = float(p @ (grid - mean[k]) ** 2)
        if k + 1 < len(y):  # predict with u_k: a Gaussian kernel around f(x_j, u_k)
            p = _predict(grid, f(grid, float(u[k])), var_w, p)
    return mean, var


def _predict(grid: FloatArray, centres: FloatArray, var_w: float, p: FloatArray) -> FloatArray:
    """p(x_{k+1}) on the grid: sum_j N(x; centres_j, var_w) p_j, each column j the kernel
    around ``centres[j]`` normalised over the grid points within KERNEL_SDS sd of it (a
    column with no point there loses its mass: it left the grid).

    Only the columns with mass (p_j > 0; about half of section 5.4's, the rest underflow to
    exactly 0) are computed: a column with p_j = 0 adds exact zeros to its rows, so leaving
    it out gives the same sums, bit for bit (tests/test_grid_bayes.py)."""
    reach = KERNEL_SDS * np.sqrt(var_w)
    first = np.searchsorted(grid, centres - reach)  # first grid point of each column's band
    width = int(np.max(np.searchsorted(grid, centres + reach) - first, initial=0))
    live = np.flatnonzero(p)  # the band width above is still every column's
    first, centres, p = first[live], centres[live], p[live]
    rows = first[:, None] + np.arange(width)  # (column, band): grid rows of each column
    if int(first.max(initial=0)) + width <= grid.size:  # every band inside the grid
        kernel = np.exp(-0.5 * (grid[rows] - centres[:, None]) ** 2 / var_w)
    else:
        on_grid = rows < grid.size
        rows = np.minimum(rows, grid.size - 1)
        kernel = np.where(on_grid, np.exp(-0.5 * (grid[rows] - centres[:, None]) ** 2 / var_w), 0.0)
    total = kernel.sum(axis=1, keepdims=True)
    total[total == 0.0] = np.inf  # no grid point near the centre: that mass left the grid
    weights = kernel * (p[:, None] / total)
    return np.bincount(rows.ravel(), weights=weights.ravel(), minlength=grid.size)


def unobservable_bayes_estimate(
    config: dict, u: FloatArray, y: FloatArray, points: int = 401
) -> FloatArray:
    """The exact posterior mean of section 5.4's state (5.61) from a run's records, with the
    filters' prior (x_hat0, P0) and the plant's noise variances, on a grid of ``points``
    over +-5 (every loop stays within |x| < 3.3 over seeds 0-49; 401 and 2001 points give
    the same tracking ratio to 1e-15 on seed 1, the process-noise sd is 4 grid steps)."""
    from . import model

    plant, est = config["plant"], config["estimator"]
    grid = np.linspace(-5.0, 5.0, points)
    mean, _ = grid_bayes_filter(
        lambda x, u_k: model.f(x, np.array([u_k]), 0.0),
        lambda x: model.h(x, 0.0),
        float(plant["var_w"]),
        float(plant["var_v"]),
        float(est["x_hat0"]),
        float(est["P0"]),
        u,
        y,
        grid,
    )
    return mean

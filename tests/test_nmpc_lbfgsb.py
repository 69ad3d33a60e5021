"""control.nmpc.lbfgsb: bitwise scipy's minimize(method="L-BFGS-B", jac=True) on a box."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import Bounds, minimize

from empc_cli.control import nmpc
from empc_cli.studies.unobservable.run import nmpc_cost_and_grad

Q, R, S = np.array([[2.0]]), np.array([[1.0]]), np.array([[2.0]])


def _section_54(flat_u: np.ndarray, x0: np.ndarray) -> tuple[float, np.ndarray]:
    return nmpc_cost_and_grad(flat_u, x0, Q, R, S)


def _rosenbrock(z: np.ndarray, shift: np.ndarray) -> tuple[float, np.ndarray]:
    """A non-convex test function (many line searches, bounds active at the optimum)."""
    x = z - shift
    f = float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))
    g = np.zeros_like(x)
    g[:-1] = -400.0 * x[:-1] * (x[1:] - x[:-1] ** 2) - 2.0 * (1.0 - x[:-1])
    g[1:] += 200.0 * (x[1:] - x[:-1] ** 2)
    return f, g


def _assert_same(fun, x0, arg, bounds) -> None:
    want = minimize(fun, x0, args=(arg,), jac=True, method="L-BFGS-B", bounds=bounds)
    got = nmpc.lbfgsb(fun, x0, arg, bounds)
    assert np.array_equal(got.x, want.x)  # bitwise
    assert got.fun == want.fun and type(got.fun) is type(want.fun)
    assert (got.nit, got.success) == (int(want.nit), bool(want.success))


@pytest.mark.parametrize("seed", range(6))
def test_lbfgsb_is_scipy_bitwise_on_the_section_54_nmpc(seed: int) -> None:
    # warm starts far from and near the optimum, states small and large (bounds active)
    rng = np.random.default_rng(seed)
    bounds = Bounds(np.full(10, -10.0), np.full(10, 10.0))
    for scale in (0.0, 0.1, 3.0, 30.0):
        _assert_same(_section_54, rng.normal(size=10) * scale, rng.normal(size=1) * 4, bounds)


@pytest.mark.parametrize("seed", range(4))
def test_lbfgsb_is_scipy_bitwise_on_mixed_bounds(seed: int) -> None:
    # lower only, upper only, both, none (each of setulb's nbd codes), a start outside
    rng = np.random.default_rng(10 + seed)
    lb = np.array([-np.inf, -0.5, 0.2, -np.inf, -2.0, 0.0])
    ub = np.array([np.inf, np.inf, 0.9, 0.3, 2.0, 0.0])  # the last one fixed
    _assert_same(_rosenbrock, rng.normal(size=6) * 2, rng.normal(size=6) * 0.3, Bounds(lb, ub))
    lb[0], ub[3] = np.nan, np.nan  # scipy reads a NaN bound as none
    _assert_same(_rosenbrock, rng.normal(size=6) * 2, rng.normal(size=6) * 0.3, Bounds(lb, ub))


def test_lbfgsb_counts_iterations_as_scipy_at_the_limit(monkeypatch) -> None:
    # the iteration limit: stopped there, not converged, as scipy with maxiter
    monkeypatch.setattr(nmpc, "LBFGSB_MAXITER", 3)
    x0, shift = np.full(4, -1.5), np.zeros(4)
    bounds = Bounds(np.full(4, -5.0), np.full(4, 5.0))
    got = nmpc.lbfgsb(_rosenbrock, x0, shift, bounds)
    want = minimize(
        _rosenbrock, x0, args=(shift,), jac=True, method="L-BFGS-B", bounds=bounds,
        options={"maxiter": 3},
    )  # fmt: skip
    assert np.array_equal(got.x, want.x) and (got.nit, got.success) == (3, False)


def test_lbfgsb_runs_scipy_without_the_routine_or_for_a_fixed_box(monkeypatch) -> None:
    bounds = Bounds(np.full(3, 0.25), np.full(3, 0.25))  # every variable fixed
    got = nmpc.lbfgsb(_rosenbrock, np.zeros(3), np.zeros(3), bounds)
    assert np.array_equal(got.x, np.full(3, 0.25))
    monkeypatch.setattr(nmpc, "_lbfgsb", None)
    _assert_same(_section_54, np.ones(10), np.array([0.7]), Bounds(-np.ones(10), np.ones(10)))


def test_lbfgsb_rejects_crossed_bounds_as_scipy() -> None:
    bounds = Bounds(np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="lower bound"):
        nmpc.lbfgsb(_rosenbrock, np.zeros(2), np.zeros(2), bounds)
    with pytest.raises(ValueError, match="lower bound"):
        minimize(_rosenbrock, np.zeros(2), args=(np.zeros(2),), jac=True, bounds=bounds)


def _flat_bowl(z: np.ndarray, scale: np.ndarray) -> tuple[float, np.ndarray]:
    """A bowl so flat that its gradient at 0 is 6e-6 in every entry, below gtol 1e-5."""
    return float(scale[0] * np.sum((z - 1.0) ** 2)), 2.0 * scale[0] * (z - 1.0)


def test_lbfgsb_stops_on_the_projected_gradient_as_scipy() -> None:
    bounds = Bounds(np.full(5, -3.0), np.full(5, 3.0))
    for scale in (3e-6, 3e-2):  # stopped at the start by gtol; iterated
        _assert_same(_flat_bowl, np.zeros(5), np.array([scale]), bounds)
    assert nmpc.lbfgsb(_flat_bowl, np.zeros(5), np.array([3e-6]), bounds).nit == 0


@pytest.mark.skipif(nmpc._lbfgsb is None, reason="another scipy than LBFGSB_SCIPY: minimize")
def test_lbfgsb_drives_the_routine_itself(monkeypatch) -> None:
    # under the pinned scipy the comparisons above compare the driver, not minimize twice
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("scipy's minimize called")

    monkeypatch.setattr(nmpc, "minimize", refuse)
    bounds = Bounds(np.full(10, -10.0), np.full(10, 10.0))
    assert nmpc.lbfgsb(_section_54, np.zeros(10), np.array([0.8]), bounds).success


def test_lbfgsb_runs_scipy_under_another_scipy_version() -> None:
    assert nmpc._lbfgsb_routine("1.99.0") is None and nmpc._lbfgsb_routine("1.16.2") is None
    assert nmpc._lbfgsb_routine(nmpc.LBFGSB_SCIPY + "0") is not None

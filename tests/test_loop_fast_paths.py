"""The fast paths of the closed loop and the QP wrapper agree with their general paths.

The loop writes its recorded arrays in place after step 0, skips conversions of values that
already are float arrays and sums all guarded values at once; the QP wrapper checks its data
by Python sums. Each must give what the straightforward code gives, and still stop a run
(or report a status) at a non-finite value.
"""

from __future__ import annotations

import numpy as np
import pytest

from empc_cli.control import qp
from empc_cli.control.status import Status
from empc_cli.core.loop import simulate
from empc_cli.errors import RunFailed
from empc_cli.estimation.kalman import KalmanFilter, as_matrix, as_vector

A, B, C = np.array([[1.0, 0.1], [0.0, 0.9]]), np.array([[0.0], [0.1]]), np.array([[1.0, 0.0]])


class LinearPlant:
    """x+ = A x + B u + w, y = C x + v; ``plain``: returns lists instead of float arrays."""

    def __init__(self, plain: bool = False) -> None:
        self.plain = plain

    def measure(self, x: np.ndarray, k: int, rng: np.random.Generator) -> object:
        y = C @ x + 0.01 * rng.standard_normal(1)
        return float(y[0]) if self.plain else y

    def step(self, x: np.ndarray, u: np.ndarray, k: int, rng: np.random.Generator) -> object:
        x_next = A @ x + B @ u + 0.01 * rng.standard_normal(2)
        return x_next.tolist() if self.plain else x_next


class Feedback:
    """u = -K x_hat with a cost in the info; ``plain``: u as a Python float."""

    def __init__(self, plain: bool = False, nan_cost_at: int = -1) -> None:
        self.plain, self.nan_cost_at = plain, nan_cost_at

    def control(self, x_hat: np.ndarray, k: int) -> tuple[object, dict[str, object]]:
        u = -0.5 * x_hat[0] - 0.2 * x_hat[1]
        cost = float("nan") if k == self.nan_cost_at else float(x_hat @ x_hat)
        info: dict[str, object] = {"cost": cost, "step": k}
        if k >= 3:
            info["late"] = 2.0 * k  # a key that first appears at step 3
        return (u if self.plain else np.array([u])), info


def _reference_loop(steps: int, seed: int) -> dict[str, np.ndarray]:
    """The loop written out plainly (no recorder, no fast path)."""
    rng = np.random.default_rng(seed)
    kf = KalmanFilter(A, B, C, 1e-4 * np.eye(2), np.array([[1e-4]]), np.zeros(2), np.eye(2))
    x = np.array([1.0, -0.5])
    xs, us, ys, xhs, Ps = [], [], [], [], []
    for _ in range(steps):
        y = C @ x + 0.01 * rng.standard_normal(1)
        kf.update(y)
        x_hat = np.array(kf.x_hat)
        u = np.array([-0.5 * x_hat[0] - 0.2 * x_hat[1]])
        xs.append(x.copy()), us.append(u), ys.append(y), xhs.append(x_hat), Ps.append(kf.P.copy())
        x = A @ x + B @ u + 0.01 * rng.standard_normal(2)
        kf.predict(u)
    return {"x": np.array(xs), "u": np.array(us), "y": np.array(ys), "x_hat": np.array(xhs),
            "P": np.array(Ps)}  # fmt: skip


def _run(plain: bool, steps: int = 12, seed: int = 4, **feedback: int):  # noqa: ANN202
    kf = KalmanFilter(A, B, C, 1e-4 * np.eye(2), np.array([[1e-4]]), np.zeros(2), np.eye(2))
    rng = np.random.default_rng(seed)
    plant, ctrl = LinearPlant(plain), Feedback(plain, **feedback)
    return simulate(plant, ctrl, np.array([1.0, -0.5]), steps, rng, kf)


def test_loop_records_what_a_plain_loop_computes() -> None:
    ref = _reference_loop(12, 4)
    res = _run(plain=False)
    for name in ("x", "u", "y", "x_hat"):
        np.testing.assert_array_equal(getattr(res, name), ref[name], err_msg=name)
    np.testing.assert_array_equal(res.rec.data["estimator/P"], ref["P"])


def test_loop_fast_path_equals_general_conversions() -> None:
    fast, general = _run(plain=False), _run(plain=True)  # float arrays vs floats and lists
    assert sorted(fast.rec.data) == sorted(general.rec.data)
    for name, arr in fast.rec.data.items():
        np.testing.assert_array_equal(arr, general.rec.data[name], err_msg=name)
        assert arr.dtype == general.rec.data[name].dtype, name


def test_loop_records_an_info_key_that_appears_later() -> None:
    rec = _run(plain=False).rec.data
    late = rec["controller/late"]
    assert np.isnan(late[:3]).all() and late[3:].tolist() == [2.0 * k for k in range(3, 12)]
    assert rec["controller/step"].tolist() == list(range(12))  # an int key stays int


def test_loop_stops_at_a_non_finite_cost_after_step_0() -> None:
    with pytest.raises(RunFailed, match="non-finite cost at step 5"):
        _run(plain=False, nan_cost_at=5)


class BlowUp:
    """x+ = 1e300 x: from 1e10 it overflows at step 1; ``finite_huge``: x = 1e308 (finite)."""

    def __init__(self, finite_huge: bool = False) -> None:
        self.finite_huge = finite_huge

    def measure(self, x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        return x[:1].copy()

    def step(self, x: np.ndarray, u: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        return np.full(3, 1e308) if self.finite_huge else x * 1e300


class Zero:
    def control(self, x_hat: np.ndarray, k: int) -> tuple[np.ndarray, dict[str, object]]:
        return np.zeros(1), {}


def test_loop_stops_at_an_overflowing_state_and_passes_a_huge_finite_one() -> None:
    with pytest.raises(RunFailed, match="non-finite x at step 1"):
        simulate(BlowUp(), Zero(), np.full(3, 1e10), 5, np.random.default_rng(0))
    # 3 x 1e308 sums to inf, but every value is finite: the exact check lets it pass
    res = simulate(BlowUp(finite_huge=True), Zero(), np.ones(3), 4, np.random.default_rng(0))
    assert np.isfinite(res.x).all() and res.x[-1].tolist() == [1e308] * 3


def test_as_vector_and_as_matrix_return_float_arrays_as_they_are() -> None:
    v, m = np.array([1.0, 2.0]), np.eye(2)
    assert as_vector(v) is v and as_matrix(m) is m
    for a in (3, [1, 2], np.array([[1.0, 2.0]]), np.array([1, 2], dtype=np.int32)):
        np.testing.assert_array_equal(as_vector(a), np.atleast_1d(np.asarray(a, float)).ravel())
        assert as_vector(a).dtype == np.float64 and as_vector(a).ndim == 1
    for a in (3, [1.0, 2.0], np.array([[1, 2]])):
        got = as_matrix(a)
        np.testing.assert_array_equal(got, np.atleast_2d(np.asarray(a, dtype=float)))
        assert got.dtype == np.float64 and got.ndim == 2


@pytest.mark.parametrize("nu", [3, 12])  # H of 9 entries (Python sum) and of 144 (numpy)
def test_qp_data_check_agrees_with_elementwise_check(nu: int) -> None:
    rng = np.random.default_rng(nu)
    specials = (np.nan, np.inf, -np.inf)
    for trial in range(300):
        H, g = rng.standard_normal((nu, nu)), rng.standard_normal(nu)
        lb, ub = -rng.random(nu), rng.random(nu)
        for arr in (H, g, lb, ub):  # sprinkle NaN / +-inf into some entries
            if rng.random() < 0.3:
                arr.flat[rng.integers(arr.size)] = specials[rng.integers(3)]
        exact = bool(np.isfinite(H).all() and np.isfinite(g).all() and not np.isnan([lb, ub]).any())
        assert qp._data_finite(H, g, lb, ub) == exact, (trial, H, g, lb, ub)


def test_qp_infinite_bounds_of_both_signs_are_not_nan() -> None:
    lb, ub = np.array([-np.inf, -1.0]), np.array([np.inf, 1.0])  # sum is NaN, no bound is
    res = qp.solve_box_qp(np.eye(2), np.array([1.0, 5.0]), lb, ub)
    assert res.status == Status.OPTIMAL
    np.testing.assert_allclose(res.u, [-1.0, -1.0], atol=1e-12)
    nan_bound = qp.solve_box_qp(np.eye(2), np.ones(2), np.array([np.nan, -1.0]), ub)
    assert nan_bound.status == Status.NON_FINITE and np.isnan(nan_bound.u).all()


def test_qp_objective_is_bitwise_the_matmul_expression() -> None:
    rng = np.random.default_rng(7)
    for nu in (1, 5, 30):
        M = rng.standard_normal((nu, nu))
        H, g = M @ M.T + nu * np.eye(nu), 10 * rng.standard_normal(nu)
        res = qp.solve_box_qp(H, g, -0.1, 0.1)
        assert res.ok
        assert res.obj == float(0.5 * res.u @ H @ res.u + g @ res.u)


def test_scaled_filter_gain_follows_the_inner_gain() -> None:
    from empc_cli.studies.pbr.run import ScaledFilter

    class Inner:  # replaces its gain on each update, as every filter here does
        def __init__(self) -> None:
            self.x_hat, self.P, self.gain = np.ones(2), np.eye(2), np.zeros((2, 1))

        def update(self, y: np.ndarray) -> None:
            self.gain = np.array([[y[0]], [2.0 * y[0]]])

        def predict(self, u: np.ndarray) -> None:
            pass

    scale = np.array([2.0, 5.0])
    f = ScaledFilter(Inner(), scale, z_floor=0.0)
    assert np.array_equal(f.gain, np.zeros((2, 1))) and f.gain is f.gain  # cached
    for y in (3.0, 3.0, 7.0):
        f.update(np.array([y]))
        expected = f.inner.gain * scale[:, None] / scale[1]
        np.testing.assert_array_equal(f.gain, expected)
    assert f.gain[1, 0] == pytest.approx(2.0 * 7.0 / 5.0)  # inner 2 y / 5, times 5 / 5

"""Section 5.4 experiment: model derivatives, NMPC gradient, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import check_grad

from empc_cli.control.nmpc import ShootingNMPC
from empc_cli.core.runner import EXPERIMENTS, resolve_config
from empc_cli.estimation import finite_difference_jacobian
from empc_cli.studies.unobservable import model as m
from empc_cli.studies.unobservable.run import nmpc_cost_and_grad


@pytest.mark.parametrize("seed", range(10))
def test_jacobians_match_finite_differences(seed):
    x, u, w, v = np.random.default_rng(seed).normal(size=(4, 1))
    fd = finite_difference_jacobian
    np.testing.assert_allclose(m.jac_f_x(x, u, w), fd(lambda z: m.f(z, u, w), x), atol=1e-8)
    np.testing.assert_allclose(m.jac_f_u(x, u), fd(lambda z: m.f(x, z, w), u), atol=1e-8)
    np.testing.assert_allclose(m.jac_h_x(x, v), fd(lambda z: m.h(z, v), x), atol=1e-6)


def _nmpc() -> ShootingNMPC:
    """The section 5.4 NMPC (q = 2, r = 1, F = 2 x^2, Np = 10) on the noise-free model."""
    zero = np.zeros(1)
    return ShootingNMPC(
        lambda x, u: m.f(x, u, zero),
        lambda x, u: m.jac_f_x(x, u, zero),
        m.jac_f_u,
        Q=2.0,
        R=1.0,
        S=2.0,
        horizon=10,
    )


def test_nmpc_gradient_is_the_adjoint_of_the_cost():
    nmpc = _nmpc()
    x0 = np.array([0.7])
    U = np.random.default_rng(1).normal(size=10)
    err = check_grad(
        lambda z: nmpc.cost_and_grad(z, x0)[0], lambda z: nmpc.cost_and_grad(z, x0)[1], U
    )
    assert err < 1e-5


def test_compiled_nmpc_cost_and_gradient_equal_the_python_reference():
    # the loop's compiled cost (rollout + cost_and_adjoint under numba) against the same
    # source run in Python through ShootingNMPC.cost_and_grad
    nmpc = _nmpc()
    rng = np.random.default_rng(4)
    for _ in range(20):
        U, x0 = rng.normal(size=10) * 3.0, rng.normal(size=1)
        cost, grad = nmpc.cost_and_grad(U, x0)
        cost_c, grad_c = nmpc_cost_and_grad(U, x0, nmpc.Q, nmpc.R, nmpc.S)
        assert cost_c == pytest.approx(cost, rel=1e-12)
        np.testing.assert_allclose(grad_c, grad, rtol=1e-12, atol=1e-12)


def test_nmpc_cost_and_adjoint_for_several_states_and_inputs():
    # cost_and_adjoint's loops for n = 2, m = 2 (a linear model): the cost against the
    # quadratic forms in matrix notation, the gradient against finite differences
    rng = np.random.default_rng(5)
    A, B = np.array([[1.0, 0.1], [-0.2, 0.9]]), rng.normal(size=(2, 2))
    Q, R, S = np.diag([2.0, 0.5]), np.array([[1.0, 0.2], [0.2, 0.7]]), np.diag([3.0, 1.0])
    nmpc = ShootingNMPC(lambda x, u: A @ x + B @ u, lambda x, u: A, lambda x, u: B, Q, R, S, 6, m=2)
    x0, U = np.array([0.4, -1.1]), rng.normal(size=12)
    X = [x0]
    for u in U.reshape(6, 2):
        X.append(A @ X[-1] + B @ u)
    want = sum(x @ Q @ x for x in X[:-1]) + sum(u @ R @ u for u in U.reshape(6, 2))
    want += X[-1] @ S @ X[-1]
    assert nmpc.cost_and_grad(U, x0)[0] == pytest.approx(want, rel=1e-12)
    err = check_grad(
        lambda z: nmpc.cost_and_grad(z, x0)[0], lambda z: nmpc.cost_and_grad(z, x0)[1], U
    )
    assert err < 1e-5


def test_nmpc_first_move_drives_state_to_zero():
    nmpc = _nmpc()
    u, info = nmpc.control(np.array([0.5]), 0)
    assert info["status"] == 0
    assert -0.5 < u[0] < 0  # pushes down, but weighs the input cost


def test_same_seed_same_trace_other_seed_other_trace():
    exp = EXPERIMENTS["unobservable"]
    cfg = resolve_config("unobservable", {"estimator.filter": "ekf", "run.steps": 25})
    a, b = exp.run(cfg, None), exp.run(cfg, None)
    np.testing.assert_array_equal(a.x.values, b.x.values)
    np.testing.assert_array_equal(a.x_hat.values, b.x_hat.values)
    np.testing.assert_array_equal(a.y.values, b.y.values)
    cfg2 = resolve_config(
        "unobservable", {"estimator.filter": "ekf", "run.steps": 25, "run.seed": 2}
    )
    assert not np.array_equal(exp.run(cfg2, None).y.values, a.y.values)


def test_ekf_ukf_and_pf_see_the_same_noise():
    """The PF draws from its own stream, so the plant noise is the same in all three loops."""
    exp = EXPERIMENTS["unobservable"]
    runs = {
        f: exp.run(resolve_config("unobservable", {"estimator.filter": f, "run.steps": 5}), None)
        for f in ("ekf", "ukf", "pf")
    }
    noise = {f: r.y.values[:, 0] - r.x.values[:, 0] ** 3 for f, r in runs.items()}
    steps = {
        f: np.diff(r.x.values[:, 0]) - (0.1 * r.x.values[:-1, 0] + 1) * r.u.values[:-1, 0]
        for f, r in runs.items()
    }  # w_k recovered from (5.61a)
    for f in ("ukf", "pf"):
        np.testing.assert_allclose(noise["ekf"], noise[f], atol=1e-12)
        np.testing.assert_allclose(steps["ekf"], steps[f], atol=1e-12)
    assert runs["pf"].groups["estimator"]["step_time_s"].shape == (5,)


def test_pf_loop_deterministic_for_a_seed():
    exp = EXPERIMENTS["unobservable"]
    cfg = resolve_config("unobservable", {"estimator.filter": "pf", "run.steps": 8})
    a, b = exp.run(cfg, None), exp.run(cfg, None)
    np.testing.assert_array_equal(a.x_hat.values, b.x_hat.values)
    cfg2 = resolve_config("unobservable", {"estimator.filter": "pf", "run.steps": 8, "run.seed": 2})
    assert not np.array_equal(exp.run(cfg2, None).x_hat.values, a.x_hat.values)


def test_compiled_ekf_equals_the_generic_ekf():
    # ekf_update / ekf_predict (one compiled call each) against ExtendedKalmanFilter on the
    # same model, along states and inputs of both signs and a missing measurement: 1e-12
    from empc_cli.studies.unobservable.run import make_filter

    est = resolve_config("unobservable", {"estimator.filter": "ekf"})["estimator"]
    fast, ref = make_filter(est), make_filter(est, compiled_ekf=False)
    assert type(fast).__name__ == "CompiledEkf"
    rng = np.random.default_rng(4)
    for k in range(60):
        y = np.array([np.nan]) if k % 7 == 3 else rng.normal(0.0, 2.0, 1)
        u = rng.uniform(-1.0, 1.0, 1)
        for f in (fast, ref):
            f.update(y)
            f.predict(u)
        for name in ("x_hat", "P", "gain"):
            want = getattr(ref, name)
            np.testing.assert_allclose(getattr(fast, name), want, rtol=1e-12, atol=1e-14)

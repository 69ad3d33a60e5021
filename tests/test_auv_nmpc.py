"""C7: SQP nonlinear MPC of the AUV against scipy on the same NLP, against C3, fallback."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from empc_cli.control.condensed import condense
from empc_cli.control.qp import QPResult, solve_box_qp
from empc_cli.control.status import Status
from empc_cli.core.config import load_spec, spec_path
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv.mpc import AuvMpc, MpcSettings, ltv_along_plan
from empc_cli.studies.auv.nmpc import (
    ARMIJO_C1,
    MIN_STEP,
    AuvNmpc,
    SqpSettings,
    nonlinear_cost,
)


@pytest.fixture(scope="module")
def spec() -> dict:
    return load_spec(spec_path("auv"))


@pytest.fixture(scope="module")
def params(spec: dict) -> auv.AuvParams:
    return auv.AuvParams.from_spec(spec)


def settings(spec: dict, **changes: object) -> MpcSettings:
    return MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": "C3", **changes}})


def state(params: auv.AuvParams, w=0.0, q=0.0, theta=0.0, kappa=0.0, x_f=0.0) -> np.ndarray:
    return np.array([params.surge_speed_m_s, w, q, theta, kappa, x_f])


def test_qp_cost_equals_nonlinear_cost_at_the_linearisation_point(spec, params) -> None:
    """The SQP subproblem matches J at the iterate (the Armijo slope relies on it)."""
    s = settings(spec)
    nmpc = AuvNmpc(params, s, SqpSettings(5, 1e-6))
    x_hat = state(params, w=0.1, q=0.03, theta=-0.3, kappa=8.0)
    plan = 0.4 * np.sin(np.arange(s.horizon) / 3.0)
    model = ltv_along_plan(x_hat, plan, params, s.sample_time_s)[0]
    qp = condense(model.A, model.B, x_hat[1:], nmpc.Q, nmpc.R, nmpc.S, c=model.c)
    assert qp.cost(plan) == pytest.approx(nmpc.cost(x_hat, plan), rel=1e-10)


def test_one_full_sqp_iteration_is_c3(spec, params) -> None:
    """Linearise along the shifted plan + one QP = C3; over 5 closed-loop steps."""
    s = settings(spec)
    c3, c7 = AuvMpc(params, s), AuvNmpc(params, s, SqpSettings(1, 1e-6), line_search=False)
    x = state(params, theta=-0.2, kappa=30.0)
    for k in range(5):
        u3, _ = c3.control(x, k)
        u7, info = c7.control(x, k)
        np.testing.assert_allclose(c7.plan, c3.plan, atol=1e-12)
        assert info["iterations"] == 1
        x = auv.euler_step(x, u3[0], s.sample_time_s, params)


@pytest.mark.parametrize(
    "x_kw", [{"kappa": 3.0, "theta": 0.2}, {"kappa": -2.0, "w": 0.2, "q": -0.1}]
)
def test_c7_matches_scipy_on_a_small_horizon(spec, params, x_kw) -> None:
    """Np = 6: the SQP optimum equals scipy's (L-BFGS-B, bounds, multi-start) on J."""
    s = settings(spec, horizon=6)
    nmpc = AuvNmpc(params, s, SqpSettings(50, 1e-9))
    x_hat = state(params, **x_kw)
    nmpc.control(x_hat, 0)
    J7 = nmpc.cost(x_hat, nmpc.plan)
    bounds = [(-s.beta_max_rad, s.beta_max_rad)] * s.horizon
    best = min(
        (
            minimize(
                lambda U: nonlinear_cost(x_hat, U, nmpc.Q, nmpc.S, nmpc.R, params, 0.2),
                start,
                method="L-BFGS-B",
                bounds=bounds,
                options={"ftol": 1e-14, "gtol": 1e-10, "maxiter": 2000},
            )
            for start in (np.zeros(6), np.full(6, 0.4), np.full(6, -0.4))
        ),
        key=lambda r: r.fun,
    )
    assert J7 <= best.fun * (1 + 1e-6)
    np.testing.assert_allclose(nmpc.plan, best.x, atol=2e-3)


def test_sqp_never_increases_the_cost_of_the_warm_start(spec, params) -> None:
    s = settings(spec)
    nmpc = AuvNmpc(params, s, SqpSettings(5, 1e-6))
    x_hat = state(params, theta=-0.4, kappa=100.0)
    warm = np.append(nmpc.plan[1:], 0.0)
    _, info = nmpc.control(x_hat, 0)
    assert info["cost"] <= nmpc.cost(x_hat, warm)
    assert np.all(np.abs(nmpc.plan) <= s.beta_max_rad)


def test_failed_first_qp_applies_the_shifted_previous_plan(spec, params, monkeypatch) -> None:
    s = settings(spec)
    nmpc = AuvNmpc(params, s, SqpSettings(5, 1e-6))
    nmpc.plan = np.linspace(0.1, 0.3, s.horizon)
    failed = QPResult(np.full(s.horizon, np.nan), Status.SOLVER_ERROR, 0.0, 0, np.nan)
    monkeypatch.setattr(nmpc, "solve_qp", lambda *a, **kw: failed)
    u, info = nmpc.control(state(params, kappa=20.0), 0)
    assert info["status"] == Status.FALLBACK and info["qp_status"] == int(Status.SOLVER_ERROR)
    assert u[0] == pytest.approx(np.linspace(0.1, 0.3, s.horizon)[1])
    assert nmpc.plan[-1] == 0.0


def test_converges_near_the_target(spec, params) -> None:
    nmpc = AuvNmpc(params, settings(spec), SqpSettings(10, 1e-6))
    _, info = nmpc.control(state(params, kappa=1.0), 0)
    assert info["status"] == Status.OPTIMAL


def reference_sqp(nmpc: AuvNmpc, x_hat: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, int]:
    """The SQP of the nmpc module docstring in plain numpy (ltv_along_plan + condense, cold
    DAQP, nonlinear_cost at every point): the plan and the SQP iterations."""
    p, s, sqp = nmpc.p, nmpc.s, nmpc.sqp

    def J(plan: np.ndarray) -> float:
        return nonlinear_cost(x_hat, plan, nmpc.Q, nmpc.S, nmpc.R, p, s.sample_time_s)

    iterations = 0
    for _ in range(sqp.max_iterations):
        model = ltv_along_plan(x_hat, U, p, s.sample_time_s)[0]
        qp = condense(model.A, model.B, x_hat[1:], nmpc.Q, nmpc.R, nmpc.S, c=model.c)
        result = solve_box_qp(qp.H, qp.g, nmpc.lb, nmpc.ub)
        assert result.ok
        iterations += 1
        d, step, slope = result.u - U, 1.0, float((qp.H @ U + qp.g) @ (result.u - U))
        while step >= MIN_STEP and J(U + step * d) > J(U) + ARMIJO_C1 * step * slope:
            step *= 0.5
        if step < MIN_STEP:
            break
        U = U + step * d
        if step * np.max(np.abs(d)) <= sqp.step_tol_rad:
            break
    return U, iterations


@pytest.mark.parametrize("kernel", [True, False])
def test_sqp_is_the_plain_numpy_sqp(spec, params, kernel, monkeypatch) -> None:
    """C7's SQP (one compiled call per iterate, the line search's full step reused as the
    next QP's models, warm-started DAQP) against the same algorithm in plain numpy from the
    same warm start, along a descent: the same iterations and plan to 1e-8."""
    from empc_cli.studies.auv import model_casadi

    if kernel and not model_casadi.condensed.BACKWARD_KERNEL_BUILT:
        pytest.skip("control._condense is not built")
    monkeypatch.setattr(model_casadi.condensed, "BACKWARD_KERNEL_BUILT", kernel)
    nmpc = AuvNmpc(params, settings(spec), SqpSettings(10, 1e-4))
    # a hard start: the iteration limit, shorter steps (backtracking) and convergence
    x_hat = state(params, w=0.3, q=-0.1, theta=0.4, kappa=-30.0)
    for k in range(6):
        warm = np.append(nmpc.plan[1:], 0.0)
        _, info = nmpc.control(x_hat, k)
        plan, iterations = reference_sqp(nmpc, x_hat, warm)
        assert info["iterations"] == iterations
        np.testing.assert_allclose(nmpc.plan, plan, rtol=0, atol=1e-8)
        x_hat = auv.euler_step(x_hat, nmpc.plan[0], 0.2, params)


def test_bad_sqp_settings() -> None:
    with pytest.raises(ValueError, match="max_iterations"):
        SqpSettings(0, 1e-6)
    with pytest.raises(ValueError, match="step_tol_rad"):
        SqpSettings(3, 0.0)


def test_c7_closed_loop_run_records_the_sqp() -> None:
    from empc_cli.core.runner import EXPERIMENTS, resolve_config

    exp = EXPERIMENTS["auv"]
    config = resolve_config("auv", {**exp.cases["C7-offset20"], "run.duration_s": 2.0})
    trace = exp.run(config, None)
    ctl = trace.groups["controller"]
    assert trace.case == "C7-offset20" and trace.steps == 10
    assert np.all(ctl["iterations"] >= 1) and np.all(np.isin(ctl["status"], (0, 1)))
    assert np.all(np.abs(trace.u.values) <= 0.5)

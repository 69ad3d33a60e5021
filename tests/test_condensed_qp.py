"""Condensed MPC QP (thesis eqs 3.42-3.48) and the box-QP solver layer."""

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from empc_cli.control import qp as qp_module
from empc_cli.control.condensed import cond_hessian, cond_hessians, condense, lti_sequence
from empc_cli.control.qp import (
    ClarabelBoxQP,
    CvxpyDppBoxQP,
    DaqpBoxQP,
    Status,
    daqp_kernel,
    solve_box_qp,
    solve_box_qp_cvxpy,
)

NP, N, M = 12, 4, 2
U_MAX = 0.5


def ltv_problem(seed: int = 0) -> dict:
    """Affine LTV MPC problem whose optimum hits the input bounds."""
    rng = np.random.default_rng(seed)
    A = np.eye(N) + 0.15 * rng.standard_normal((NP, N, N))
    B = rng.standard_normal((NP, N, M))
    c = 0.1 * rng.standard_normal((NP, N))
    L = rng.standard_normal((N, N))
    return dict(
        A=A,
        B=B,
        c=c,
        x0=3.0 * rng.standard_normal(N),
        Q=L @ L.T + 0.1 * np.eye(N),
        R=np.linspace(0.5, 2.0, NP),  # one scalar weight per step
        S=5.0 * np.eye(N),
        x_ref=0.2 * rng.standard_normal((NP + 1, N)),
        u_ref=0.1 * rng.standard_normal((NP, M)),
    )


def direct_mpc(p: dict) -> tuple[np.ndarray, float]:
    """Non-condensed MPC (3.30): states are variables, the dynamics equality constraints."""
    X = cp.Variable((NP + 1, N))
    U = cp.Variable((NP, M))
    cost = cp.quad_form(X[NP] - p["x_ref"][NP], p["S"])
    constraints = [X[0] == p["x0"], cp.abs(U) <= U_MAX]
    for j in range(NP):
        cost += cp.quad_form(X[j] - p["x_ref"][j], p["Q"])
        cost += p["R"][j] * cp.sum_squares(U[j] - p["u_ref"][j])
        constraints.append(X[j + 1] == p["A"][j] @ X[j] + p["B"][j] @ U[j] + p["c"][j])
    problem = cp.Problem(cp.Minimize(cost), constraints)
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    assert problem.status == cp.OPTIMAL
    return U.value.ravel(), problem.value


@pytest.fixture(scope="module")
def ltv_qp():
    p = ltv_problem()
    return p, condense(**p, u_min=-U_MAX, u_max=U_MAX)


def test_prediction_matches_step_by_step_simulation(ltv_qp):
    p, qp = ltv_qp
    U = np.random.default_rng(1).standard_normal((NP, M))
    x, X = p["x0"], []
    for j in range(NP):
        x = p["A"][j] @ x + p["B"][j] @ U[j] + p["c"][j]
        X.append(x)
    np.testing.assert_allclose(qp.states(U.ravel()), np.array(X), rtol=1e-12, atol=1e-12)


def test_condensed_matches_direct_formulation(ltv_qp):
    p, qp = ltv_qp
    u_direct, cost_direct = direct_mpc(p)
    n_active = np.sum(np.abs(u_direct) > U_MAX - 1e-6)
    assert 0 < n_active < NP * M  # some, not all, bounds active
    res = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub)
    assert res.status == Status.OPTIMAL
    np.testing.assert_allclose(res.u, u_direct, atol=1e-6)
    assert qp.cost(res.u) == pytest.approx(cost_direct, rel=1e-6, abs=1e-6)
    assert res.obj + qp.const == pytest.approx(qp.cost(res.u), rel=1e-12)


@pytest.mark.parametrize("method", ["daqp", "clarabel"])
def test_solvers_agree_with_cvxpy_oracle(ltv_qp, method):
    _, qp = ltv_qp
    oracle = solve_box_qp_cvxpy(qp.H, qp.g, qp.lb, qp.ub)
    res = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub, method=method)
    assert oracle.status == res.status == Status.OPTIMAL
    np.testing.assert_allclose(res.u, oracle.u, atol=1e-6)
    assert res.obj == pytest.approx(oracle.obj, rel=1e-6, abs=1e-6)
    assert res.iterations > 0 and res.solve_time_s > 0


def test_cvxpy_dpp_is_dpp_and_agrees(ltv_qp):
    _, qp = ltv_qp
    dpp = CvxpyDppBoxQP(qp.g.size)
    assert dpp.problem.is_dpp()
    oracle = solve_box_qp_cvxpy(qp.H, qp.g, qp.lb, qp.ub)
    for scale in (1.0, 0.3):  # re-solve with new data
        res = dpp.solve(qp.H, scale * qp.g, qp.lb, qp.ub)
        assert res.status == Status.OPTIMAL
    np.testing.assert_allclose(dpp.solve(qp.H, qp.g, qp.lb, qp.ub).u, oracle.u, atol=1e-6)


@pytest.mark.parametrize("Np", [1, 2, 7, 30])
def test_unconstrained_lti_with_dare_terminal_weight_is_lqr(Np):
    rng = np.random.default_rng(3)
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.2], [0.1, -0.3, 0.9]])
    B = np.array([[0.0, 0.1], [0.2, 0.0], [0.05, 0.3]])
    Q, R = np.diag([1.0, 0.5, 2.0]), np.array([[0.7, 0.1], [0.1, 1.3]])
    S = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    x0 = rng.standard_normal(3)
    qp = condense(*lti_sequence(A, B, Np), x0, Q, R, S)
    U = np.linalg.solve(qp.H, -qp.g)
    np.testing.assert_allclose(U[:2], -K @ x0, atol=1e-8)
    # the cost includes the stage cost of x_0, so the optimum is the LQR cost-to-go
    assert qp.cost(U) == pytest.approx(x0 @ S @ x0, rel=1e-8)
    res = solve_box_qp(qp.H, qp.g, -np.inf, np.inf)
    np.testing.assert_allclose(res.u, U, atol=1e-8)


def test_clarabel_update_agrees_with_oracle(ltv_qp):
    _, qp = ltv_qp
    solver = ClarabelBoxQP()
    for scale in (0.3, 1.0):  # the second call goes through update()
        res = solver.solve(qp.H, scale * qp.g, qp.lb, qp.ub)
        oracle = solve_box_qp_cvxpy(qp.H, scale * qp.g, qp.lb, qp.ub)
        assert res.status == Status.OPTIMAL
        np.testing.assert_allclose(res.u, oracle.u, atol=1e-6)


def test_cond_hessian_equals_numpy_cond(ltv_qp):
    _, qp = ltv_qp
    assert cond_hessian(qp.H) == pytest.approx(np.linalg.cond(qp.H, 2), rel=1e-9)
    assert cond_hessian(np.diag([1.0, -1.0])) == np.inf


SOLVES = [
    lambda H, g, lb, ub: solve_box_qp(H, g, lb, ub, method="daqp"),
    lambda H, g, lb, ub: solve_box_qp(H, g, lb, ub, method="clarabel"),
    solve_box_qp_cvxpy,
    lambda H, g, lb, ub: CvxpyDppBoxQP(g.size).solve(H, g, lb, ub),
    lambda H, g, lb, ub: ClarabelBoxQP().solve(H, g, lb, ub),
    lambda H, g, lb, ub: DaqpBoxQP(lb, ub).solve(H, g),
]
SOLVE_IDS = ["daqp", "clarabel", "cvxpy", "cvxpy-dpp", "clarabel-update", "daqp-workspace"]


@pytest.mark.parametrize("solve", SOLVES, ids=SOLVE_IDS)
def test_nan_data_gives_status_4(solve):
    g = np.array([1.0, np.nan, 0.0])
    res = solve(np.eye(3), g, -np.ones(3), np.ones(3))
    assert res.status == Status.NON_FINITE == 4
    assert not res.ok and np.isnan(res.u).all()


@pytest.mark.parametrize("solve", SOLVES, ids=SOLVE_IDS)
def test_infeasible_box_is_not_optimal(solve):
    lb, ub = np.array([-1.0, 1.0, -1.0]), np.array([1.0, -1.0, 1.0])  # lb > ub in entry 1
    res = solve(np.eye(3), np.ones(3), lb, ub)
    assert res.status != Status.OPTIMAL and not res.ok
    assert np.isnan(res.u).all() and np.isnan(res.obj)


@pytest.mark.parametrize("method", ["daqp", "clarabel"])
def test_infeasible_box_reported_as_infeasible(method):
    res = solve_box_qp(np.eye(2), np.ones(2), [0.0, 1.0], [1.0, 0.0], method=method)
    assert res.status == Status.INFEASIBLE


def test_daqp_warm_start_same_optimum_fewer_iterations(ltv_qp):
    """A warm start from the optimal active set ends at the cold optimum in fewer iterations;
    a wrong start (every bound active at the wrong side) still ends at the optimum."""
    _, qp = ltv_qp
    cold = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub)
    assert cold.ok and np.count_nonzero(cold.active) > 0  # the optimum hits the bounds
    np.testing.assert_array_equal(cold.active == 1, cold.u >= qp.ub - 1e-12)
    warm = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub, active=cold.active)
    assert warm.ok and warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.u, cold.u, atol=1e-12)
    np.testing.assert_array_equal(warm.active, cold.active)
    wrong = np.where(cold.active == 1, 3, 1).astype(np.intc)
    res = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub, active=wrong)
    assert res.ok
    np.testing.assert_allclose(res.u, cold.u, atol=1e-10)


def test_cond_hessians_is_cond_hessian_per_matrix(ltv_qp):
    _, qp = ltv_qp
    stack = np.stack([qp.H, np.diag([1.0, -1.0] * (NP * M // 2)), np.full_like(qp.H, np.nan)])
    batch = cond_hessians(stack)
    assert batch[0] == cond_hessian(qp.H) and batch[1] == np.inf and np.isnan(batch[2])


def test_daqp_box_qp_agrees_with_solve_box_qp(ltv_qp):
    """A new H: bitwise solve_box_qp's result; the same H again (the daqp.Model workspace,
    factorised once): the same optimum to round-off, warm started or cold, with new g."""
    _, qp = ltv_qp
    solver = DaqpBoxQP(qp.lb, qp.ub)
    first = solver.solve(qp.H, qp.g)
    reference = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub)
    np.testing.assert_array_equal(first.u, reference.u)
    assert first.obj == reference.obj and first.iterations == reference.iterations
    for scale, active in ((0.5, None), (1.0, first.active), (0.7, first.active)):
        res = solver.solve(qp.H.copy(), scale * qp.g, active)  # equal by value: workspace
        oracle = solve_box_qp(qp.H, scale * qp.g, qp.lb, qp.ub, active=active)
        assert res.ok and oracle.ok
        np.testing.assert_allclose(res.u, oracle.u, rtol=0, atol=1e-12)
        assert res.obj == pytest.approx(oracle.obj, rel=1e-12)
        np.testing.assert_array_equal(res.active, oracle.active)
    H2 = qp.H + np.eye(qp.g.size)  # a new H again: daqp.solve, bitwise
    np.testing.assert_array_equal(solver.solve(H2, qp.g).u, solve_box_qp(H2, qp.g, qp.lb, qp.ub).u)


def test_daqp_box_qp_recovers_after_a_failure(ltv_qp):
    """A non-convex H is a SOLVER_ERROR, twice (the workspace path too); NaN data is
    NON_FINITE; the next good QP is solved as by a fresh solver."""
    _, qp = ltv_qp
    solver = DaqpBoxQP(qp.lb, qp.ub)
    bad = -np.eye(qp.g.size)
    for _ in range(2):
        res = solver.solve(bad, qp.g)
        assert res.status == Status.SOLVER_ERROR and np.isnan(res.u).all()
    nan_g = qp.g.copy()
    nan_g[3] = np.nan
    assert solver.solve(qp.H, nan_g).status == Status.NON_FINITE
    for _ in range(2):
        res = solver.solve(qp.H, qp.g)
        assert res.ok
        np.testing.assert_allclose(res.u, solve_box_qp(qp.H, qp.g, qp.lb, qp.ub).u, atol=1e-12)
    with pytest.raises(ValueError, match="need H"):
        solver.solve(qp.H[:2, :2], qp.g[:2])


def _same_result(a, b) -> bool:
    """Bitwise the same QPResult (NaN equal to NaN)."""
    both_none = a.active is None and b.active is None
    return (
        a.status == b.status
        and a.iterations == b.iterations
        and np.array_equal(a.u, b.u, equal_nan=True)
        and (a.obj == b.obj or (np.isnan(a.obj) and np.isnan(b.obj)))
        and (both_none or np.array_equal(a.active, b.active))
    )


@pytest.mark.skipif(not daqp_kernel(), reason="DaqpBoxQP's C kernel not built or another daqp")
def test_daqp_box_qp_kernel_is_the_python_path_bitwise(ltv_qp):
    """The C kernel of DaqpBoxQP (DAQP's C functions called directly) gives bitwise the
    results of its Python path (daqp.solve / daqp.Model) on one sequence of calls: new H,
    repeated H (the workspace), warm starts right and wrong, a non-convex H, NaN data, an
    infeasible warm-started box (the cold retry's iterations), and the recovery after them."""
    _, qp = ltv_qp
    nu = qp.g.size
    cold = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub)
    wrong = np.where(cold.active == 1, 3, 1).astype(np.intc)
    nan_g = qp.g.copy()
    nan_g[2] = np.nan
    H2 = qp.H + np.eye(nu)
    calls = [
        (qp.H, qp.g, None),
        (qp.H.copy(), 0.5 * qp.g, None),  # equal by value: the workspace
        (qp.H, qp.g, cold.active),
        (qp.H, 0.7 * qp.g, wrong),
        (H2, qp.g, cold.active),  # a new H
        (H2, qp.g, wrong),
        (-np.eye(nu), qp.g, None),  # non-convex: SOLVER_ERROR
        (-np.eye(nu), qp.g, cold.active),  # again (the workspace path), warm
        (qp.H, nan_g, None),
        (np.full((nu, nu), np.inf), qp.g, None),
        (qp.H, qp.g, None),
        (qp.H, qp.g, cold.active),
    ]
    kernel, python = DaqpBoxQP(qp.lb, qp.ub), DaqpBoxQP(qp.lb, qp.ub)
    python._state = None  # the Python path
    for k, (H, g, active) in enumerate(calls):
        a, b = kernel.solve(H, g, active), python.solve(H, g, active)
        assert _same_result(a, b), f"call {k}: {a} != {b}"
    assert not kernel.solve(qp.H, nan_g).ok
    lb, ub = qp.lb.copy(), qp.ub.copy()
    lb[1], ub[1] = 1.0, -1.0  # lb > ub: infeasible, warm started, then cold
    kernel, python = DaqpBoxQP(lb, ub), DaqpBoxQP(lb, ub)
    python._state = None
    for active in (None, cold.active, cold.active):
        a, b = kernel.solve(qp.H, qp.g, active), python.solve(qp.H, qp.g, active)
        assert a.status == Status.INFEASIBLE and _same_result(a, b)


@pytest.mark.skipif(not daqp_kernel(), reason="DaqpBoxQP's C kernel not built or another daqp")
def test_daqp_box_qp_kernel_takes_any_layout(ltv_qp):
    """A Fortran-ordered H, a strided g and an int64 warm start are copied, not misread."""
    _, qp = ltv_qp
    reference = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub)
    strided_g = np.repeat(qp.g, 2)[::2]
    res = DaqpBoxQP(qp.lb, qp.ub).solve(np.asfortranarray(qp.H), strided_g)
    assert _same_result(res, reference)
    warm = reference.active.astype(np.int64)
    res = DaqpBoxQP(qp.lb, qp.ub).solve(qp.H, qp.g, warm)
    assert res.ok and np.array_equal(res.active, reference.active)


def test_daqp_box_qp_python_path_without_the_bound_daqp(monkeypatch, ltv_qp):
    """Another daqp than the kernel's (no daqp-0.11.0.dist-info next to the module): the
    Python path, with the same results."""
    _, qp = ltv_qp
    reference = DaqpBoxQP(qp.lb, qp.ub).solve(qp.H, qp.g)
    daqp_kernel.cache_clear()
    monkeypatch.setattr(qp_module.os.path, "isdir", lambda path: False)
    try:
        assert not daqp_kernel()
        solver = DaqpBoxQP(qp.lb, qp.ub)
        assert solver._state is None
        assert _same_result(solver.solve(qp.H, qp.g), reference)
    finally:
        monkeypatch.undo()
        daqp_kernel.cache_clear()


def test_daqp_box_qp_non_finite_solution_is_status_4():
    """DAQP warm started at an infinite bound reports optimal with a NaN solution: status 4
    (non-finite solution) on both paths, never an optimal NaN."""
    n = 4
    lb, ub = -np.ones(n), np.full(n, np.inf)
    warm = np.ones(n, dtype=np.intc)  # every upper (infinite) bound active
    kernel, python = DaqpBoxQP(lb, ub), DaqpBoxQP(lb, ub)
    python._state = None
    for solver in (kernel, python):
        res = solver.solve(np.eye(n), np.ones(n), warm)
        assert res.status == Status.NON_FINITE and np.isnan(res.u).all() and res.active is None
        assert solver.solve(np.eye(n), np.ones(n)).ok  # cold: the optimum


@pytest.mark.skipif(not daqp_kernel(), reason="DaqpBoxQP's C kernel not built or another daqp")
def test_solve_box_qp_kernel_is_its_python_path_bitwise(monkeypatch, ltv_qp):
    """solve_box_qp(method="daqp") by the C kernel (a new state per call) gives bitwise the
    results of its Python path (daqp.solve and the Python checks) on: the AUV QP, new g,
    warm starts right and wrong, scalar and infinite bounds, a non-convex H, NaN and inf
    data, a NaN bound, lb > ub (infeasible, warm then cold), a solution at an infinite bound
    (non-finite), and the PE-MPC's small QPs on random data."""
    _, qp = ltv_qp
    nu = qp.g.size
    cold = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub)
    wrong = np.where(cold.active == 1, 3, 1).astype(np.intc)
    nan_g, nan_lb, crossed = qp.g.copy(), qp.lb.copy(), qp.lb.copy()
    nan_g[2], nan_lb[3], crossed[1] = np.nan, np.nan, 1.0
    inf = np.full(nu, np.inf)
    calls = [
        (qp.H, qp.g, qp.lb, qp.ub, None),
        (qp.H, 0.5 * qp.g, qp.lb, qp.ub, cold.active),
        (qp.H, 0.7 * qp.g, qp.lb, qp.ub, wrong),
        (qp.H, qp.g, -0.1, 0.1, None),
        (qp.H, qp.g, -inf, inf, None),
        (qp.H, qp.g, -inf, qp.ub, wrong),
        (-np.eye(nu), qp.g, qp.lb, qp.ub, None),
        (qp.H, nan_g, qp.lb, qp.ub, None),
        (np.full((nu, nu), np.inf), qp.g, qp.lb, qp.ub, None),
        (qp.H, qp.g, nan_lb, qp.ub, None),
        (qp.H, qp.g, crossed, -crossed, cold.active),
        (np.eye(nu), np.ones(nu), -np.ones(nu), inf, np.ones(nu, dtype=np.intc)),
    ]
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 5):
        for _ in range(20):
            M = rng.normal(size=(n, n))
            H = M @ M.T + 0.1 * np.eye(n)
            calls.append((H, rng.normal(size=n) * 3, -rng.random(n), rng.random(n), None))
    kernel = [solve_box_qp(H, g, lb, ub, active=a) for H, g, lb, ub, a in calls]
    monkeypatch.setattr(qp_module, "daqp_kernel", lambda: False)
    python = [solve_box_qp(H, g, lb, ub, active=a) for H, g, lb, ub, a in calls]
    for k, (a, b) in enumerate(zip(kernel, python, strict=True)):
        assert _same_result(a, b), f"call {k}: {a} != {b}"
    statuses = {r.status for r in python}
    assert {Status.OPTIMAL, Status.NON_FINITE, Status.INFEASIBLE, Status.SOLVER_ERROR} <= statuses

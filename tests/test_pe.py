"""PE constraint of chapter 4: Schur coefficients vs eigenvalues, sign cases, QP split, RLS."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from empc_cli.control.pe import (
    VERTEX_ALPHA,
    PECoefficients,
    Side,
    SignCase,
    _cholesky,
    _eigh,
    _solve,
    feasible_set,
    lag_regressors,
    omega_minus_rho,
    rescue_vertex,
    schur_coefficients,
    solve_pe_qp,
)
from empc_cli.control.qp import solve_box_qp
from empc_cli.estimation.rls import RLS


def _full_matrix(u_past: np.ndarray, u: float, n: int, P: int, rho0: float) -> np.ndarray:
    """Omega_k - rho0 I (4.23) built directly from the input sequence."""
    seq = np.append(u_past, u)[::-1]  # seq[i] = u_{k-i}
    phis = np.array([seq[j : j + n] for j in range(P)])
    return omega_minus_rho(phis, rho0)


@pytest.mark.parametrize("seed", range(40))
def test_scalar_test_agrees_with_eigenvalues(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    P = int(rng.integers(n, n + 6))
    rho0 = float(rng.uniform(0.2, 3.0))
    u_past = rng.normal(scale=rng.uniform(0.5, 2.5), size=P + n + 3)
    z, past = lag_regressors(u_past, n, P)
    c = schur_coefficients(z, past, rho0)
    grid = np.linspace(-6, 6, 801)
    lam = np.array([np.linalg.eigvalsh(_full_matrix(u_past, u, n, P, rho0))[0] for u in grid])
    decided = np.abs(lam) > 1e-9
    if not c.d_positive:  # (4.25) fails: no u makes Omega_k - rho0 I positive definite
        assert (lam[decided] < 0).all()
        return
    q = c.alpha * grid**2 + 2 * c.beta * grid + c.gamma
    np.testing.assert_array_equal((q > 0)[decided], (lam > 0)[decided])


def test_printed_beta_differs_from_the_schur_complement():
    """(4.28b) as printed, -sum u_{k-j} z'D^-1 z, is not the coefficient that agrees."""
    rng = np.random.default_rng(3)
    u_past = rng.normal(size=12)
    n, P, rho0 = 3, 5, 0.5
    z, past = lag_regressors(u_past, n, P)
    c = schur_coefficients(z, past, rho0)
    assert c.d_positive
    D = np.outer(z, z) + past[:, 1:].T @ past[:, 1:] - rho0 * np.eye(n - 1)
    printed = -past[:, 0].sum() * (z @ np.linalg.solve(D, z))
    assert abs(printed - c.beta) > 1e-3


def test_negative_alpha_case_occurs_and_is_the_interval():
    found = 0
    for seed in range(400):
        rng = np.random.default_rng(seed)
        u_past = rng.normal(size=10)
        z, past = lag_regressors(u_past, 3, 4)
        c = schur_coefficients(z, past, 0.3)
        if not c.d_positive or c.alpha >= 0:
            continue
        fs = feasible_set(c, -50.0, 50.0)
        if fs.case != SignCase.INTERVAL:
            continue
        found += 1
        lo, hi = fs.roots
        for u, inside in ((0.5 * (lo + hi), True), (hi + 0.1, False), (lo - 0.1, False)):
            lam = np.linalg.eigvalsh(_full_matrix(u_past, u, 3, 4, 0.3))[0]
            assert (lam > 0) == inside
    assert found > 0


def _random_qp(rng: np.random.Generator, nv: int) -> tuple[np.ndarray, np.ndarray]:
    M = rng.normal(size=(nv + 2, nv))
    return M.T @ M + 0.1 * np.eye(nv), rng.normal(size=nv) * 3


@pytest.mark.parametrize("seed", range(15))
def test_split_matches_brute_force_over_the_first_move(seed):
    """Best of the PE QPs = minimum over u_0 in the PE set of the QP with u_0 fixed."""
    rng = np.random.default_rng(100 + seed)
    H, g = _random_qp(rng, 6)
    lb, ub = -np.full(6, 2.0), np.full(6, 2.0)
    u_past = rng.normal(size=10)
    z, past = lag_regressors(u_past, 3, 5)
    c = schur_coefficients(z, past, float(rng.uniform(0.5, 2.5)))
    if not c.d_positive:
        pytest.skip("D not positive definite for this history")
    fs = feasible_set(c, -2.0, 2.0)
    sol = solve_pe_qp(H, g, lb, ub, fs, fallback_u0=0.0)

    def fixed(u0: float) -> float:
        lo, hi = lb.copy(), ub.copy()
        lo[0] = hi[0] = u0
        return solve_box_qp(H, g, lo, hi).obj

    if fs.empty:
        assert sol.fallback
        return
    best = min(
        minimize_scalar(fixed, bounds=(a, b), method="bounded", options={"xatol": 1e-9}).fun
        if b > a
        else fixed(a)
        for a, b, _ in fs.intervals
    )
    grid_best = min(fixed(u) for u in np.linspace(-2, 2, 401) if fs_contains(fs, u))
    assert sol.result.obj <= best + 1e-7
    assert sol.result.obj <= grid_best + 1e-7
    assert fs_contains(fs, float(sol.result.u[0]), tol=1e-9)


def fs_contains(fs, u: float, tol: float = 0.0) -> bool:
    return any(a - tol <= u <= b + tol for a, b, _ in fs.intervals)


def test_feasible_set_sign_cases():
    ext = feasible_set(PECoefficients(1.0, 0.0, -1.0, True), -5, 5)  # u^2 - 1
    assert ext.case == SignCase.EXTERIOR and ext.roots == (-1.0, 1.0)
    assert [s for *_, s in ext.intervals] == [Side.UPPER, Side.LOWER]
    inter = feasible_set(PECoefficients(-1.0, 0.0, 1.0, True), -5, 5)  # 1 - u^2
    assert inter.case == SignCase.INTERVAL and inter.intervals[0][:2] == (-1.0, 1.0)
    assert feasible_set(PECoefficients(1.0, 0.0, 1.0, True), -5, 5).full_box
    assert feasible_set(PECoefficients(-1.0, 0.0, -1.0, True), -5, 5).empty
    narrow = feasible_set(PECoefficients(1.0, 0.0, -100.0, True), -5, 5)  # roots at +-10
    assert narrow.empty


# Inputs u_0..u_8 of the base example (P = 3, N = 3, rho0 = 2.5; every seed, the loop is
# noise-free before the first model update). Omega_8 sits on rho0 I, D is nearly singular,
# |alpha| ~ 6e8 and beta^2 - alpha gamma cancels to 0.0; the feasible u_9 form an interval
# of width ~5e-9 around u* = -beta / alpha. It was a fallback step.
BOUNDARY_HISTORY = [0.0, 0.0, 0.0, 0.0, 1.5811388300841895, 0.7420776796375377]
BOUNDARY_HISTORY += [-0.6164293357086092, 1.2541334068866818, 1.0139584658526983]


def test_boundary_interval_from_the_vertex_form_is_exact():
    P, N, rho0 = 3, 3, 2.5
    z, past = lag_regressors(BOUNDARY_HISTORY, N, P)
    c = schur_coefficients(z, past, rho0)
    assert c.alpha < -1e8 and c.beta**2 - c.alpha * c.gamma <= 0.0  # the naive test: empty
    fs = feasible_set(c, -5.0, 5.0)
    assert fs.case == SignCase.INTERVAL and 0 < fs.roots[1] - fs.roots[0] < 1e-8
    u = np.array(BOUNDARY_HISTORY)
    lam = [np.linalg.eigvalsh(_full_matrix(u, r, N, P, rho0))[0] for r in fs.roots]
    assert max(abs(x) for x in lam) < 1e-12  # both roots on Omega_9 = rho0 I
    assert np.linalg.eigvalsh(_full_matrix(u, c.vertex, N, P, rho0))[0] > 1e-10


def _reference_coefficients(z, past, rho0: float) -> PECoefficients:
    """(4.25)-(4.28) with numpy's general calls (np.outer, cholesky, solve, eigh), vertex form
    always computed: the form schur_coefficients had before its 1x1 scalars."""
    z, past = np.asarray(z, dtype=float), np.asarray(past, dtype=float)
    a, b = past[:, 0], past[:, 1:]
    s, c = float(a @ a), b.T @ a
    D = np.outer(z, z) + b.T @ b - rho0 * np.eye(z.size)
    try:
        L = np.linalg.cholesky(D)
    except np.linalg.LinAlgError:
        return PECoefficients(np.nan, np.nan, np.nan, False)
    wz, wc = np.linalg.solve(L, z), np.linalg.solve(L, c)
    alpha, beta, gamma = 1.0 - wz @ wz, -(wz @ wc), s - rho0 - wc @ wc
    lam, V = np.linalg.eigh(D)
    zeta, kappa = V.T @ z, V.T @ c
    u_star = (zeta @ (kappa / lam)) / (1.0 - zeta @ (zeta / lam))
    w = zeta * u_star + kappa
    q_star = u_star * u_star + s - rho0 - w @ (w / lam)
    return PECoefficients(alpha, beta, gamma, True, u_star, q_star)


@pytest.mark.parametrize("n_lags", [2, 3, 4])
def test_coefficients_match_the_general_numpy_form(n_lags: int):
    """The scalar 1x1 path (N = 2) and the cheaper D of schur_coefficients give the general
    form's alpha, beta, gamma; the vertex form where alpha < VERTEX_ALPHA, NaN elsewhere;
    D not positive definite reported alike. Random histories, some near rho0 I."""
    rng = np.random.default_rng(13)
    counts = {"not_pd": 0, "vertex": 0, "plain": 0}
    for _ in range(800):
        P = int(rng.integers(2, 19))
        z, past = lag_regressors(rng.normal(size=P + n_lags), n_lags, P)
        rho0 = float(rng.uniform(0.05, 1.0) * np.linalg.eigvalsh(omega_minus_rho(past, 0.0))[-1])
        new, ref = schur_coefficients(z, past, rho0), _reference_coefficients(z, past, rho0)
        assert new.d_positive == ref.d_positive
        if not ref.d_positive:
            counts["not_pd"] += 1
            continue
        for key in ("alpha", "beta", "gamma"):
            assert getattr(new, key) == pytest.approx(getattr(ref, key), rel=1e-14, abs=1e-300)
        if ref.alpha < VERTEX_ALPHA:
            counts["vertex"] += 1
            assert (new.vertex, new.q_vertex) == pytest.approx((ref.vertex, ref.q_vertex), 1e-14)
        else:
            counts["plain"] += 1
            assert np.isnan(new.vertex) and np.isnan(new.q_vertex)
    assert min(counts.values()) >= 5, counts  # every branch exercised


@pytest.mark.parametrize("gufuncs", [True, False])
@pytest.mark.parametrize("size", [1, 2, 3, 5])
def test_linalg_gufuncs_give_numpy_linalgs_numbers(size: int, gufuncs: bool, monkeypatch):
    """_cholesky, _solve, _eigh are np.linalg.cholesky, solve, eigh without the wrapper:
    bitwise the same results, None where np.linalg.cholesky raises; likewise on the public
    functions, the fallback where numpy lacks its private gufuncs."""
    import empc_cli.control.pe as pe

    if not gufuncs:
        for name in ("cholesky_lo", "eigh_lo", "solve1"):
            monkeypatch.setattr(pe, name, None)
    rng = np.random.default_rng(size)
    failed = 0
    for _ in range(200):
        A = rng.normal(size=(size, size))
        D = A @ A.T - rng.uniform(0.0, 1.0) * np.eye(size)  # some not positive definite
        b = rng.normal(size=size)
        try:
            L_ref = np.linalg.cholesky(D)
        except np.linalg.LinAlgError:
            failed += 1
            assert _cholesky(D) is None
            continue
        L = _cholesky(D)
        assert np.array_equal(L, L_ref)
        assert np.array_equal(_solve(L, b), np.linalg.solve(L, b))
        lam, V = _eigh(D)
        lam_ref, V_ref = np.linalg.eigh(D)
        assert np.array_equal(lam, lam_ref) and np.array_equal(V, V_ref)
    assert 10 < failed < 190


def test_set_empty_only_by_rounding_is_rescued_at_the_vertex():
    """Without the vertex form (coefficients alone) the set of BOUNDARY_HISTORY is empty;
    rescue_vertex finds u* = -beta / alpha with Omega_9 - rho0 I > 0."""
    u_past = BOUNDARY_HISTORY
    P, N, rho0 = 3, 3, 2.5
    z, past = lag_regressors(u_past, N, P)
    c_full = schur_coefficients(z, past, rho0)
    c = PECoefficients(c_full.alpha, c_full.beta, c_full.gamma, True)
    fs = feasible_set(c, -5.0, 5.0)
    assert fs.case == SignCase.EMPTY and c.alpha < -1e8
    u_star = -c.beta / c.alpha
    assert np.linalg.eigvalsh(_full_matrix(np.array(u_past), u_star, N, P, rho0))[0] > 0.0
    rescued = rescue_vertex(fs, c, z, past, rho0)
    assert rescued.case == SignCase.INTERVAL and rescued.intervals == ((u_star, u_star, Side.NONE),)
    # no rescue when the vertex is infeasible (rho0 raised) or outside the bounds
    c_hi = schur_coefficients(z, past, rho0 + 1e-3)
    c_hi = PECoefficients(c_hi.alpha, c_hi.beta, c_hi.gamma, True)
    fs_hi = feasible_set(c_hi, -5.0, 5.0)
    assert fs_hi.empty and rescue_vertex(fs_hi, c_hi, z, past, rho0 + 1e-3) is fs_hi
    fs_out = feasible_set(c, 0.0, 5.0)
    assert rescue_vertex(fs_out, c, z, past, rho0) is fs_out


def test_rls_recovers_theta_exactly_from_noiseless_data():
    rng = np.random.default_rng(7)
    theta = np.array([0.03, 0.28, 0.63])
    rls = RLS(np.zeros(3), 1e6 * np.eye(3))
    for _ in range(40):
        phi = rng.normal(size=3)
        rls.update(phi, phi @ theta)
    np.testing.assert_allclose(rls.theta, theta, atol=1e-6)
    P_before = rls.P.copy()
    rls.reset_covariance()
    assert np.allclose(rls.P, 1e6 * np.eye(3)) and not np.allclose(P_before, rls.P)

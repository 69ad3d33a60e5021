"""PE constraint of chapter 4: Schur coefficients vs eigenvalues, sign cases, QP split, RLS."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from empc_cli.control.pe import (
    DECISION_RTOL,
    VERTEX_ALPHA,
    PECoefficients,
    Side,
    SignCase,
    feasible_set,
    lag_regressors,
    omega_minus_rho,
    schur_coefficients,
    solve_pe_qp,
    symmetric_eig,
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


def _reference_coefficients(z, past, rho0: float) -> PECoefficients:
    """(4.25)-(4.28) with numpy's general calls (LAPACK eigvalsh, cholesky, solve), D
    positive definite by the same margin, vertex form always computed."""
    z, past = np.asarray(z, dtype=float), np.asarray(past, dtype=float)
    a, b = past[:, 0], past[:, 1:]
    s, c = float(a @ a), b.T @ a
    D = np.outer(z, z) + b.T @ b - rho0 * np.eye(z.size)
    margin = DECISION_RTOL * (rho0 + float(np.sum(past**2)) + float(z @ z))
    if not np.linalg.eigvalsh(D)[0] > margin:
        return PECoefficients(np.nan, np.nan, np.nan, False, margin=margin)
    L = np.linalg.cholesky(D)
    wz, wc = np.linalg.solve(L, z), np.linalg.solve(L, c)
    alpha, beta, gamma = 1.0 - wz @ wz, -(wz @ wc), s - rho0 - wc @ wc
    lam, V = np.linalg.eigh(D)
    zeta, kappa = V.T @ z, V.T @ c
    u_star = (zeta @ (kappa / lam)) / (1.0 - zeta @ (zeta / lam))
    w = zeta * u_star + kappa
    q_star = u_star * u_star + s - rho0 - w @ (w / lam)
    return PECoefficients(alpha, beta, gamma, True, u_star, q_star, margin)


@pytest.mark.parametrize("n_lags", [2, 3, 4])
def test_coefficients_match_the_general_numpy_form(n_lags: int):
    """Jacobi's eigenbasis (no BLAS) gives LAPACK's alpha, beta, gamma to rounding times the
    condition of D; the vertex form where alpha < VERTEX_ALPHA, NaN elsewhere; D not
    positive definite (to the margin) reported alike. Random histories, some near rho0 I."""
    rng = np.random.default_rng(13)
    counts = {"not_pd": 0, "vertex": 0, "plain": 0}
    for _ in range(800):
        P = int(rng.integers(2, 19))
        z, past = lag_regressors(rng.normal(size=P + n_lags), n_lags, P)
        rho0 = float(rng.uniform(0.05, 1.0) * np.linalg.eigvalsh(omega_minus_rho(past, 0.0))[-1])
        new, ref = schur_coefficients(z, past, rho0), _reference_coefficients(z, past, rho0)
        assert new.margin == pytest.approx(ref.margin, rel=1e-14)
        lam = np.linalg.eigvalsh(
            np.outer(z, z) + past[:, 1:].T @ past[:, 1:] - rho0 * np.eye(z.size)
        )
        if abs(lam[0] - ref.margin) < 1e-9 * abs(lam[-1]):
            continue  # D on the margin itself: either answer is right to rounding
        assert new.d_positive == ref.d_positive
        if not ref.d_positive:
            counts["not_pd"] += 1
            continue
        rel = 1e-12 * lam[-1] / lam[0]  # rounding times cond(D), on the terms' scale
        scale = 2.0 + abs(ref.alpha) + abs(ref.beta) + abs(ref.gamma) + ref.margin / DECISION_RTOL
        for key in ("alpha", "beta", "gamma"):
            assert getattr(new, key) == pytest.approx(getattr(ref, key), abs=rel * scale)
        if ref.alpha < VERTEX_ALPHA:
            counts["vertex"] += 1
            assert new.vertex == pytest.approx(ref.vertex, rel=rel)
            assert new.q_vertex == pytest.approx(ref.q_vertex, rel=rel, abs=rel * ref.margin)
        else:
            counts["plain"] += 1
            assert np.isnan(new.vertex) and np.isnan(new.q_vertex)
    assert min(counts.values()) >= 5, counts  # every branch exercised


@pytest.mark.parametrize("size", [1, 2, 3, 5])
def test_symmetric_eig_is_lapacks_decomposition(size: int):
    """Jacobi's eigenvalues are LAPACK's to rounding, its eigenvectors orthonormal and
    diagonalising, its values ascending; exact on a diagonal matrix."""
    rng = np.random.default_rng(size)
    for _ in range(100):
        A = rng.normal(size=(size, size))
        D = A @ A.T - rng.uniform(0.0, 1.0) * np.eye(size)
        lam, V = symmetric_eig(D)
        ref = np.linalg.eigvalsh(D)
        scale = np.abs(ref).max()
        np.testing.assert_allclose(lam, ref, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(V.T @ V, np.eye(size), atol=1e-13)
        np.testing.assert_allclose(V @ np.diag(lam) @ V.T, D, atol=1e-13 * scale)
        assert (np.diff(lam) >= 0).all()
    d = np.array([3.0, -1.0, 2.0][:size] + [0.5] * max(0, size - 3))
    lam, V = symmetric_eig(np.diag(d))
    assert list(lam) == sorted(d)


def _jacobi_numpy(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cyclic Jacobi of :func:`symmetric_eig` in numpy's elementwise column and row
    operations (its implementation before it moved to Python floats)."""
    A = np.array(D, dtype=float)
    n = A.shape[0]
    V = np.eye(n)
    for _sweep in range(60):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                if abs(apq) <= 1e-18 * (abs(A[p, p]) + abs(A[q, q])) or apq == 0.0:
                    A[p, q] = A[q, p] = 0.0
                    continue
                rotated = True
                tau = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = np.copysign(1.0, tau) / (abs(tau) + np.sqrt(1.0 + tau * tau))
                cos = 1.0 / np.sqrt(1.0 + t * t)
                sin = t * cos
                Ap, Aq = A[:, p].copy(), A[:, q].copy()
                A[:, p], A[:, q] = cos * Ap - sin * Aq, sin * Ap + cos * Aq
                Ap, Aq = A[p, :].copy(), A[q, :].copy()
                A[p, :], A[q, :] = cos * Ap - sin * Aq, sin * Ap + cos * Aq
                A[p, q] = A[q, p] = 0.0
                Vp, Vq = V[:, p].copy(), V[:, q].copy()
                V[:, p], V[:, q] = cos * Vp - sin * Vq, sin * Vp + cos * Vq
        if not rotated:
            break
    lam = np.diagonal(A).copy()
    order = np.argsort(lam, kind="stable")
    return lam[order], V[:, order]


@pytest.mark.parametrize("size", [1, 2, 3, 4, 6])
def test_symmetric_eig_is_bitwise_the_numpy_elementwise_jacobi(size: int):
    """The Python-float Jacobi gives the very bits of the same rotations in numpy arrays
    (the PE-MPC traces depend on the last bit, control/pe.py): full rank, rank one, with
    zero off-diagonal pairs, scales 1e-12 to 1e12."""
    rng = np.random.default_rng(100 + size)
    for i in range(300):
        B = rng.normal(size=(size, size)) * 10.0 ** rng.uniform(-12, 12)
        D = np.outer(B[0], B[0]) if i % 5 == 0 else B + B.T
        if i % 7 == 0 and size > 1:
            D[0, -1] = D[-1, 0] = 0.0
        for got, ref in zip(symmetric_eig(D), _jacobi_numpy(D), strict=True):
            assert got.dtype == ref.dtype and got.shape == ref.shape
            assert got.tobytes() == ref.tobytes(), D


# From rest the first PE move is u_4 = sqrt(rho0) (u^2 - rho0 >= 0 with nothing before it),
# so Omega_4 = rho0 I exactly and the next blocks D are singular or their Schur
# coefficients zero in exact arithmetic: computed, they come out +-1e-16, the sign set by
# the summation order (the BLAS kernel). Base example, P = 3, rho0 = 2.5.
FROM_REST = [0.0, 0.0, 0.0, 0.0, float(np.sqrt(2.5)), 0.7420776796375377, -0.6164293357086092]


def _decisions(u_past, n: int, P: int, rho0: float):
    z, past = lag_regressors(u_past, n, P)
    c = schur_coefficients(z, past, rho0)
    if not c.d_positive:
        return ("D not PD",)
    fs = feasible_set(c, -5.0, 5.0)
    return (fs.case, len(fs.intervals), fs.full_box)


def _ulp_moves(n: int, steps: int):
    """The from-rest history and 20 copies with each past input moved by a few ulps either
    way, as a different BLAS kernel moves them."""
    u = np.array(FROM_REST[:steps])
    rng = np.random.default_rng(steps * 10 + n)
    return u, [u + rng.integers(-4, 5, size=u.size) * np.spacing(np.abs(u)) for _ in range(20)]


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("steps", [5, 6, 7])
def test_decisions_do_not_hinge_on_the_last_bit(n: int, steps: int):
    """Every decision on the from-rest history (lags PD or not, sign case, intervals) is
    the same under ulp moves of the past inputs."""
    u, moved = _ulp_moves(n, steps)
    base = _decisions(u, n, 3, 2.5)
    assert all(_decisions(m, n, 3, 2.5) == base for m in moved)


def test_exact_zero_tests_would_hinge_on_the_last_bit(monkeypatch):
    """The same moves with the margin set to zero (the exact tests as printed) change some
    decisions (measured: 26 of the 120 moves): the test above can fail."""
    import empc_cli.control.pe as pe

    monkeypatch.setattr(pe, "DECISION_RTOL", 0.0)
    changed = 0
    for n in (2, 3):
        for steps in (5, 6, 7):
            u, moved = _ulp_moves(n, steps)
            base = _decisions(u, n, 3, 2.5)
            changed += sum(_decisions(m, n, 3, 2.5) != base for m in moved)
    assert changed > 0


def _exact_quadratic(z, past, rho0: float):
    """alpha, beta, gamma of (4.28) in exact rational arithmetic from the floats given
    (fractions.Fraction), for a 2x2 D: the reference the floating-point forms are judged by."""
    from fractions import Fraction as F

    z = [F(float(v)) for v in z]
    rows = [[F(float(v)) for v in r] for r in past]
    a, b = [r[0] for r in rows], [r[1:] for r in rows]
    r0 = F(rho0)
    s = sum(x * x for x in a)
    c = [sum(a[j] * b[j][i] for j in range(len(a))) for i in range(2)]
    D = [
        [z[i] * z[k] + sum(bj[i] * bj[k] for bj in b) - (r0 if i == k else 0) for k in range(2)]
        for i in range(2)
    ]
    det = D[0][0] * D[1][1] - D[0][1] * D[1][0]
    inv = [[D[1][1] / det, -D[0][1] / det], [-D[1][0] / det, D[0][0] / det]]

    def quad(x, y):
        return sum(x[i] * inv[i][k] * y[k] for i in range(2) for k in range(2))

    return 1 - quad(z, z), -quad(z, c), s - r0 - quad(c, c), D


def _near_singular(lam_over_sigma: float):
    """z, past, rho0 of a history (P = 4, N = 3) whose D has lambda_min = the given share
    of sigma (rho0 chosen for it)."""
    rng = np.random.default_rng(5)
    z, past = lag_regressors(rng.normal(size=7), 3, 4)
    G = np.outer(z, z) + past[:, 1:].T @ past[:, 1:]
    sigma = float(np.sum(past**2) + z @ z + G.trace())
    return z, past, float(np.linalg.eigvalsh(G)[0] - lam_over_sigma * sigma)


def test_below_the_margin_the_discriminant_is_unresolvable_and_d_is_refused():
    """lambda_min(D) = 1e-15 sigma: in exact arithmetic D > 0, but the exact discriminant
    beta^2 - alpha gamma is < 1e-12 of its terms, which double precision cannot resolve (the
    old exact-zero tests decided such sets empty or not by rounding). The margin refuses
    this D on every machine, and the lag rule drops to fewer lags."""
    from fractions import Fraction as F

    z, past, rho0 = _near_singular(1e-15)
    alpha, beta, gamma, D = _exact_quadratic(z, past, rho0)
    assert D[0][0] * D[1][1] - D[0][1] ** 2 > 0 and D[0][0] > 0  # exactly PD
    disc = beta * beta - alpha * gamma
    assert abs(disc) < F(1, 10**12) * (beta * beta + abs(alpha * gamma))
    assert not schur_coefficients(z, past, rho0).d_positive


def test_vertex_form_and_roots_are_exact_on_the_margins_edge():
    """lambda_min(D) = 3e-8 sigma (thirty margins: D is PD on every machine), alpha ~ -1e6:
    the interval feasible_set returns is the exact one: its centre agrees with the rational
    reference, its ends are the exact roots of q + margin, q > 0 inside, < 0 outside."""
    from fractions import Fraction as F

    z, past, rho0 = _near_singular(3e-8)
    c = schur_coefficients(z, past, rho0)
    assert c.d_positive and c.alpha < -1e5
    alpha, beta, gamma, _ = _exact_quadratic(z, past, rho0)
    fs = feasible_set(c, -50.0, 50.0)
    assert fs.case == SignCase.INTERVAL
    lo, hi = fs.roots
    assert float(-beta / alpha) == pytest.approx(0.5 * (lo + hi), rel=1e-9)

    def q(u):
        u = F(u)
        return alpha * u * u + 2 * beta * u + gamma

    # the ends are the roots of q + margin to rounding times cond(D) ~ 1e8 (alpha's own
    # relative accuracy, ~7e-10 here: the data's, not the form's)
    q_star = gamma - beta * beta / alpha
    for end in (lo, hi):
        assert abs(q(end) + F(c.margin)) <= F(1, 10**8) * q_star
    half = (hi - lo) / 2
    assert q(0.5 * (lo + hi)) > 0 and q(lo - half) < 0 and q(hi + half) < 0


def test_a_tie_between_the_pe_qps_goes_to_the_larger_first_move():
    """The symmetric problem (g = 0, bounds and PE set symmetric): both QPs have the same
    cost; the upper one wins whichever order the intervals come in, and whichever of the
    two costs rounding makes smaller."""
    H = np.array([[2.0, 0.3], [0.3, 1.0]])
    g = np.zeros(2)
    lb, ub = np.full(2, -5.0), np.full(2, 5.0)
    ext = feasible_set(PECoefficients(1.0, 0.0, -2.5, True), -5.0, 5.0)  # |u| >= sqrt(2.5)
    for intervals in (ext.intervals, ext.intervals[::-1]):
        fs = type(ext)(ext.case, ext.roots, intervals, False, ext.bounds)
        sol = solve_pe_qp(H, g, lb, ub, fs, fallback_u0=0.0)
        assert sol.result.u[0] == pytest.approx(np.sqrt(2.5)) and sol.active == Side.UPPER
    # a real cost difference still decides: a gradient favouring negative u picks the lower
    sol = solve_pe_qp(H, np.array([0.1, 0.0]), lb, ub, ext, fallback_u0=0.0)
    assert sol.result.u[0] < 0 and sol.active == Side.LOWER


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

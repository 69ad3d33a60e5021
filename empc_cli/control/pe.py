"""Persistence-of-excitation constraint of PE-MPC (thesis section 4.2, eqs 4.22-4.30).

The sufficient-richness condition (4.22)-(4.23) at time k,

    Omega_k - rho0 I = sum_{j=0}^{P-1} phi_{k-j} phi_{k-j}' - rho0 I > 0,

depends on the decision variable only through the first entry ``u`` of the newest
regressor ``phi_k = [u; z]`` (``z`` already known). Partition the matrix as
``[[u^2 + s - rho0, u z' + c'], [u z + c, D]]`` with, over the P - 1 older regressors
``phi_{k-j} = [a_j; b_j]`` (j = 1..P-1),

    s = sum a_j^2,   c = sum a_j b_j,   D = z z' + sum b_j b_j' - rho0 I.

By Theorem 4.1.2 (Schur complement, 4.25-4.26) the matrix is positive definite iff
``D > 0`` and

    alpha u^2 + 2 beta u + gamma > 0,
    alpha = 1 - z' D^-1 z,  beta = -z' D^-1 c,  gamma = s - rho0 - c' D^-1 c.

This is (4.27)-(4.28) with a corrected (4.28b): the printed beta multiplies the sum of
past inputs by ``z' D^-1 z`` instead of taking ``z' D^-1 c`` (docs/deviations.md, chapter 4).
For PE on N input lags, ``z = [u_{k-1}, ..., u_{k-N+1}]`` and ``phi_{k-j}`` are the input
lag vectors (4.24); the same form covers any regressor whose only unknown entry is ``u``
(e.g. the ARMA regressor ``[u_k, y_k]`` of (4.35) one step ahead).

The scalar constraint has four sign cases (:class:`SignCase`); its feasible set, cut to
the input bounds, is a union of at most two closed intervals (closed: (4.18) itself uses
``rho0 I <= Omega``). PE-MPC solves one box QP per interval, with the first move bounded
to it, and keeps the best (:func:`solve_pe_qp`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.control.qp import QPResult, solve_box_qp

FloatArray = NDArray[np.float64]


class SignCase(IntEnum):
    """Shape of ``{u : alpha u^2 + 2 beta u + gamma >= 0}`` (trace ``pe/case_code``)."""

    WARMUP = 0  # first P + 1 steps: plain MPC, no PE constraint (section 4.3.1)
    EVERYTHING = 1  # alpha > 0, no real roots (or alpha = beta = 0, gamma > 0)
    EXTERIOR = 2  # alpha > 0, real roots: u <= low root or u >= high root
    INTERVAL = 3  # alpha < 0, real roots: low root <= u <= high root
    EMPTY = 4  # alpha < 0 without real roots (or alpha = beta = 0, gamma <= 0)
    LINEAR = 5  # alpha = 0 exactly, beta != 0: a half line


class Side(IntEnum):
    """Which QP of the PE split was chosen (trace ``pe/active``)."""

    NONE = 0  # one QP over the whole input box (no PE restriction within the bounds)
    UPPER = 1  # QP of the branch u_k >= high root chosen (INTERVAL: upper half)
    LOWER = 2  # QP of the branch u_k <= low root chosen (INTERVAL: lower half)


@dataclass(frozen=True)
class PECoefficients:
    alpha: float
    beta: float
    gamma: float
    d_positive: bool  # trailing block D > 0 (4.25); without it no u makes Omega PD
    # Vertex u* = -beta / alpha and q(u*) = gamma - beta^2 / alpha, evaluated in the
    # eigenbasis of D (no cancellation; see feasible_set). NaN when not computed (alpha >=
    # VERTEX_ALPHA, or D singular to rounding).
    vertex: float = float("nan")
    q_vertex: float = float("nan")


# feasible_set reads the vertex form only when alpha < VERTEX_ALPHA (D ill conditioned
# along z); schur_coefficients computes it only then.
VERTEX_ALPHA = -1.0


def schur_coefficients(z: ArrayLike, past: ArrayLike, rho0: float) -> PECoefficients:
    """alpha, beta, gamma of (4.27)-(4.28) from the known part ``z`` (n-1,) of the newest
    regressor and the ``P - 1`` older regressors ``past`` (P-1, n), decision slot first.

    The vertex form is computed only when ``alpha < VERTEX_ALPHA`` (NaN otherwise). For a
    1x1 ``D`` the Cholesky factor and the solves are the scalars ``sqrt(D)`` and ``z /
    sqrt(D)``, as LAPACK computes them (same numbers, without numpy's per-call overhead).
    """
    z = np.asarray(z, dtype=float).ravel()
    past = np.asarray(past, dtype=float).reshape(-1, z.size + 1)
    a, b = past[:, 0], past[:, 1:]
    s = float(a @ a)
    if z.size == 0:  # one lag: the constraint is u^2 + s - rho0 >= 0
        return PECoefficients(1.0, 0.0, s - rho0, True)
    c = b.T @ a
    D = z[:, None] * z + b.T @ b  # (4.25): z z' + sum b_j b_j' - rho0 I
    D.flat[:: z.size + 1] -= rho0
    nan = float("nan")
    if z.size == 1:
        d = float(D[0, 0])
        if not d > 0.0:  # (LAPACK's Cholesky also fails on NaN)
            return PECoefficients(nan, nan, nan, False)
        sqrt_d = math.sqrt(d)
        wz, wc = float(z[0]) / sqrt_d, float(c[0]) / sqrt_d
        alpha, beta, gamma = 1.0 - wz * wz, -(wz * wc), s - rho0 - wc * wc
    else:
        L = _cholesky(D)
        if L is None:
            return PECoefficients(nan, nan, nan, False)
        wz, wc = _solve(L, z), _solve(L, c)
        alpha, beta, gamma = 1.0 - wz @ wz, -(wz @ wc), s - rho0 - wc @ wc
    if not alpha < VERTEX_ALPHA:
        return PECoefficients(alpha, beta, gamma, True)
    # The same quadratic in the eigenbasis of D = V diag(lam) V': q(u) = u^2 + s - rho0
    # - sum_i (zeta_i u + kappa_i)^2 / lam_i. Near the boundary lam_1 ~ 1e-9 and the
    # 1/lam_1 parts of beta^2 and alpha gamma cancel, but at the vertex the lam_1 term
    # zeta_1 u* + kappa_1 is itself O(lam_1) and is formed before dividing: accurate.
    lam, V = _eigh(D)
    if lam[0] <= 0.0:  # Cholesky passed, eigh rounds to singular: no vertex form
        return PECoefficients(alpha, beta, gamma, True)
    zeta, kappa = V.T @ z, V.T @ c
    alpha_e = 1.0 - zeta @ (zeta / lam)
    if alpha_e == 0.0:
        return PECoefficients(alpha, beta, gamma, True)
    u_star = (zeta @ (kappa / lam)) / alpha_e
    w = zeta * u_star + kappa
    q_star = u_star * u_star + s - rho0 - w @ (w / lam)
    return PECoefficients(alpha, beta, gamma, True, float(u_star), float(q_star))


# np.linalg.cholesky, solve and eigh of a float64 matrix through the gufuncs they call,
# without their per-call type, shape and error-state handling (~5-8 us of the 7-10 us each
# at 2x2): the same LAPACK calls, so the same numbers (tests/test_pe.py checks bitwise).
# numpy.linalg._umath_linalg is private: where a numpy lacks it, the public functions.
try:
    from numpy.linalg._umath_linalg import cholesky_lo, eigh_lo, solve1
except ImportError:  # pragma: no cover - numpy 1.26 and 2.x have them
    cholesky_lo = eigh_lo = solve1 = None


def _cholesky(D: FloatArray) -> FloatArray | None:
    """Lower Cholesky factor of ``D``; None when ``D`` is not positive definite (or NaN)."""
    if cholesky_lo is None:
        try:
            L = np.linalg.cholesky(D)
        except np.linalg.LinAlgError:
            return None
    else:
        with np.errstate(all="ignore"):  # a failed factor comes back NaN and flags invalid
            L = cholesky_lo(D, signature="d->d")
    return None if math.isnan(L[-1, -1]) else L


def _solve(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A^-1 b`` for a nonsingular ``A`` (LAPACK gesv, as np.linalg.solve)."""
    if solve1 is None:
        return np.linalg.solve(A, b)
    with np.errstate(all="ignore"):
        return solve1(A, b, signature="dd->d")


def _eigh(D: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Ascending eigenvalues and eigenvectors of the symmetric ``D`` (as np.linalg.eigh)."""
    if eigh_lo is None:
        return tuple(np.linalg.eigh(D))
    with np.errstate(all="ignore"):
        return eigh_lo(D, signature="d->dd")


def lag_regressors(u_past: ArrayLike, n: int, P: int) -> tuple[FloatArray, FloatArray]:
    """``z`` and ``past`` of :func:`schur_coefficients` for PE on ``n`` input lags (4.24).

    ``u_past`` holds the applied inputs, oldest first, newest ``u_{k-1}`` last; it needs at
    least ``P + n - 2`` entries.
    """
    u = np.asarray(u_past, dtype=float).ravel()
    need = P + n - 2
    if u.size < need:
        raise ValueError(f"need {need} past inputs for P={P}, n={n}, got {u.size}")
    rev = u[::-1]  # rev[i] = u_{k-1-i}
    z = rev[: n - 1]
    past = np.array([rev[j - 1 : j - 1 + n] for j in range(1, P)])  # phi_{k-j}
    return z, past.reshape(P - 1, n)


def omega_minus_rho(phis: ArrayLike, rho0: float) -> FloatArray:
    """``sum phi phi' - rho0 I`` over the rows of ``phis`` (4.23), the reference test."""
    phis = np.atleast_2d(np.asarray(phis, dtype=float))
    return phis.T @ phis - rho0 * np.eye(phis.shape[1])


@dataclass(frozen=True)
class FeasibleSet:
    """PE feasible set of the first move cut to ``[u_min, u_max]``."""

    case: SignCase
    roots: tuple[float, float]  # (low, high); NaN where there is none
    intervals: tuple[tuple[float, float, Side], ...]  # closed intervals with their branch
    full_box: bool  # the PE constraint excludes nothing within the bounds: one plain QP
    bounds: tuple[float, float] = (-np.inf, np.inf)  # (u_min, u_max) the set was cut to

    @property
    def empty(self) -> bool:
        return not self.intervals


def _roots(alpha: float, beta: float, gamma: float, disc: float) -> tuple[float, float]:
    """Real roots of alpha u^2 + 2 beta u + gamma (disc > 0), sorted, without cancellation."""
    q = -(beta + math.copysign(math.sqrt(disc), beta))  # q != 0 since disc > 0
    r1, r2 = q / alpha, gamma / q
    return (min(r1, r2), max(r1, r2))


def feasible_set(c: PECoefficients, u_min: float, u_max: float) -> FeasibleSet:
    """The four sign cases of the scalar PE constraint, intersected with the input bounds."""
    alpha, beta, gamma = c.alpha, c.beta, c.gamma
    nan = float("nan")
    disc = beta * beta - alpha * gamma
    pieces: list[tuple[float, float, Side]]
    if alpha < VERTEX_ALPHA and math.isfinite(c.q_vertex):
        # z' D^-1 z > 2: D is ill conditioned along z (the boundary Omega_{k-1} ~ rho0 I),
        # alpha, beta, gamma ~ 1/lambda_min(D) and beta^2 - alpha gamma cancels (seen: 0.0
        # computed, O(1) exact; the roots of a 1e-9-wide interval off by ~1e-9, so the
        # applied u_k violated Omega_k >= rho0 I). The vertex form has no cancellation:
        # q(u) = alpha (u - u*)^2 + q(u*), feasible |u - u*| <= sqrt(q(u*) / -alpha).
        if c.q_vertex < 0.0:
            case, roots, pieces = SignCase.EMPTY, (nan, nan), []
        else:
            half = math.sqrt(c.q_vertex / -alpha)
            lo, hi = roots = (c.vertex - half, c.vertex + half)
            case = SignCase.INTERVAL
            pieces = [(max(lo, u_min), min(hi, u_max), Side.NONE)]
    elif alpha == 0.0:
        if beta == 0.0:
            case, roots = (SignCase.EVERYTHING if gamma > 0 else SignCase.EMPTY), (nan, nan)
            pieces = [(u_min, u_max, Side.NONE)] if gamma > 0 else []
        else:
            r = -gamma / (2.0 * beta)
            case = SignCase.LINEAR
            if beta > 0:
                roots, pieces = (nan, r), [(max(r, u_min), u_max, Side.UPPER)]
            else:
                roots, pieces = (r, nan), [(u_min, min(r, u_max), Side.LOWER)]
    elif disc <= 0.0:
        case = SignCase.EVERYTHING if alpha > 0 else SignCase.EMPTY
        roots = (nan, nan)
        pieces = [(u_min, u_max, Side.NONE)] if alpha > 0 else []
    else:
        lo, hi = roots = _roots(alpha, beta, gamma, disc)
        if alpha > 0:
            case = SignCase.EXTERIOR
            pieces = [(max(hi, u_min), u_max, Side.UPPER), (u_min, min(lo, u_max), Side.LOWER)]
        else:
            case = SignCase.INTERVAL
            pieces = [(max(lo, u_min), min(hi, u_max), Side.NONE)]
    kept = tuple(p for p in pieces if p[0] <= p[1])
    full = len(kept) == 1 and kept[0][0] == u_min and kept[0][1] == u_max
    if full:
        kept = ((u_min, u_max, Side.NONE),)  # the roots lie outside the bounds
    return FeasibleSet(case, roots, kept, full, (u_min, u_max))


def rescue_vertex(
    fs: FeasibleSet, c: PECoefficients, z: ArrayLike, past: ArrayLike, rho0: float
) -> FeasibleSet:
    """An EMPTY set that is only empty by rounding, replaced by the feasible vertex.

    On the boundary ``Omega_{k-1} ~ rho0 I`` the block D is nearly singular: alpha, beta and
    gamma grow like ``1 / lambda_min(D)`` (1e8-1e15) while ``beta^2 - alpha gamma`` stays of
    order one, so the discriminant cancels to <= 0 and the sign cases call the set empty
    although a tiny interval around the vertex ``u* = -beta / alpha`` is feasible (seen:
    lambda_min(Omega_k(u*)) - rho0 = +2e-9 with the computed discriminant exactly 0). The
    vertex itself is accurate, so it is checked on the full matrix (4.23): if
    ``Omega_k(u*) - rho0 I > 0`` the set is the point ``[u*, u*]``; otherwise ``fs``.
    """
    if not fs.empty or not c.d_positive or not c.alpha < 0:
        return fs
    u_star = -c.beta / c.alpha
    if not (fs.bounds[0] <= u_star <= fs.bounds[1]):
        return fs
    z = np.asarray(z, dtype=float).ravel()
    phis = np.vstack([np.concatenate([[u_star], z]), np.asarray(past, dtype=float)])
    if np.linalg.eigvalsh(omega_minus_rho(phis, rho0))[0] <= 0.0:
        return fs
    return FeasibleSet(
        SignCase.INTERVAL, (u_star, u_star), ((u_star, u_star, Side.NONE),), False, fs.bounds
    )


def shift_set(fs: FeasibleSet, offset: float) -> FeasibleSet:
    """``fs`` computed for ``v = u - offset``, moved back to ``u`` (roots, intervals, bounds).

    Used when the excitation condition is read on a deviation of the input (spec
    ``pe_signal``): the regressors hold ``u_i - offset`` and the feasible set of ``v_k`` is
    cut to ``[u_min - offset, u_max - offset]``.
    """
    if offset == 0.0:
        return fs
    roots = (fs.roots[0] + offset, fs.roots[1] + offset)
    intervals = tuple((lo + offset, hi + offset, side) for lo, hi, side in fs.intervals)
    bounds = (fs.bounds[0] + offset, fs.bounds[1] + offset)
    return FeasibleSet(fs.case, roots, intervals, fs.full_box, bounds)


@dataclass(frozen=True)
class PESolution:
    result: QPResult  # the chosen QP (or the fallback QP with u_0 fixed)
    active: Side  # branch chosen (trace pe/active); NONE when one QP covered the bounds
    binding: bool  # the chosen u_0 lies on a PE root
    n_qp: int
    status_upper: int  # QP of the branch on/above the high root; -1 when not solved
    status_lower: int  # QP of the branch on/below the low root; -1 when not solved
    fallback: bool
    u_upper: float = float("nan")  # first move of the upper-branch QP (NaN: not solved / failed)
    u_lower: float = float("nan")  # first move of the lower-branch QP


def _chosen_side(u0: float, side: Side, fs: FeasibleSet) -> Side:
    """Branch of the chosen QP; in the INTERVAL case the half of the interval u_0 lies in."""
    if fs.full_box or side != Side.NONE:
        return side
    return Side.UPPER if u0 >= 0.5 * (fs.roots[0] + fs.roots[1]) else Side.LOWER


def _on_root(u0: float, roots: tuple[float, float]) -> bool:
    tol = 1e-7 * (1.0 + abs(u0))
    return any(math.isfinite(r) and abs(u0 - r) <= tol for r in roots)


def solve_pe_qp(
    H: ArrayLike,
    g: ArrayLike,
    lb: ArrayLike,
    ub: ArrayLike,
    fs: FeasibleSet,
    fallback_u0: float,
    method: str = "daqp",
) -> PESolution:
    """Best of one box QP per PE interval (first move bounded to it): (4.31d) as two QPs.

    When the PE set is empty within the bounds (boundary degeneracy: Omega_{k-1} ~ rho0 I)
    the first move is fixed to ``fallback_u0`` (``u_{k-P}`` of Theorem 4.2.2, clipped to
    the bounds), the rest of the horizon is optimised and the result is flagged.
    """
    lb = np.array(lb, dtype=float)
    ub = np.array(ub, dtype=float)
    status = {Side.UPPER: -1, Side.LOWER: -1}
    first = {Side.UPPER: float("nan"), Side.LOWER: float("nan")}
    best: tuple[QPResult, Side] | None = None
    for lo, hi, side in fs.intervals:
        lb_i, ub_i = lb.copy(), ub.copy()
        lb_i[0], ub_i[0] = lo, hi
        res = solve_box_qp(H, g, lb_i, ub_i, method=method)
        if side in status:
            status[side] = int(res.status)
            if res.ok:
                first[side] = float(res.u[0])
        if res.ok and (best is None or res.obj < best[0].obj):
            best = (res, side)
    n_qp = len(fs.intervals)
    if best is None:
        u0 = float(np.clip(fallback_u0, lb[0], ub[0]))
        lb[0] = ub[0] = u0
        res = solve_box_qp(H, g, lb, ub, method=method)
        return PESolution(
            res,
            Side.NONE,
            False,
            n_qp + 1,
            status[Side.UPPER],
            status[Side.LOWER],
            True,
            first[Side.UPPER],
            first[Side.LOWER],
        )
    res, side = best
    u0 = float(res.u[0])
    return PESolution(
        res,
        _chosen_side(u0, side, fs),
        _on_root(u0, fs.roots),
        n_qp,
        status[Side.UPPER],
        status[Side.LOWER],
        False,
        first[Side.UPPER],
        first[Side.LOWER],
    )

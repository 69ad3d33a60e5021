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
    d_positive: bool  # trailing block D > 0 (4.25) by the margin; else no u makes Omega PD
    # Vertex u* = -beta / alpha and q(u*) = gamma - beta^2 / alpha, evaluated in the
    # eigenbasis of D (no cancellation; see feasible_set). NaN when not computed (alpha >=
    # VERTEX_ALPHA).
    vertex: float = float("nan")
    q_vertex: float = float("nan")
    # The decision margin DECISION_RTOL * sigma of this step (sigma: rho0 plus the squared
    # entries of the known regressors): D counts as positive definite when lambda_min(D) >
    # margin, and feasible_set accepts u with q(u) >= -margin.
    margin: float = 0.0


# feasible_set reads the vertex form only when alpha < VERTEX_ALPHA (D ill conditioned
# along z); schur_coefficients computes it only then.
VERTEX_ALPHA = -1.0

# Every decision of the PE split compares a computed quantity with a margin, never with an
# exact 0 (docs/deviations.md, chapter 4, "decisions to a margin"). The loop lives on the
# boundary Omega_k ~ rho0 I (the optimal first move lies on a PE root), so quantities that are
# zero in exact arithmetic recur every step, lambda_min(D) and gamma among them; computed,
# they are +-1e-16 with a sign set by the BLAS kernel's summation order, and a sign flip
# chose another lag count, case or QP (another trajectory on another CPU). The margin is
# DECISION_RTOL times the step's scale sigma, 1e6-1e7 times the rounding error of these
# quantities (~ P eps sigma), and it changes the constraint by a relative 1e-9 only.
DECISION_RTOL = 1e-9


def schur_coefficients(z: ArrayLike, past: ArrayLike, rho0: float) -> PECoefficients:
    """alpha, beta, gamma of (4.27)-(4.28) from the known part ``z`` (n-1,) of the newest
    regressor and the ``P - 1`` older regressors ``past`` (P-1, n), decision slot first.

    ``D`` counts as positive definite (4.25) only when ``lambda_min(D) > margin``
    (:data:`DECISION_RTOL`); ``D^-1`` is applied in the eigenbasis of ``D`` (for a 1x1 ``D``
    the scalar itself). The vertex form is computed only when ``alpha < VERTEX_ALPHA`` (NaN
    otherwise).
    """
    z = np.asarray(z, dtype=float).ravel()
    past = np.asarray(past, dtype=float).reshape(-1, z.size + 1)
    a, b = past[:, 0], past[:, 1:]
    s = float(_einsum("i,i->", a, a))
    sigma = rho0 + float(_einsum("ij,ij->", past, past)) + float(_einsum("i,i->", z, z))
    margin = DECISION_RTOL * sigma
    nan = float("nan")
    if z.size == 0:  # one lag: the constraint is u^2 + s - rho0 >= 0
        return PECoefficients(1.0, 0.0, s - rho0, True, margin=margin)
    c = _einsum("ji,j->i", b, a)
    D = z[:, None] * z + _einsum("ki,kj->ij", b, b)  # (4.25): z z' + sum b_j b_j' - rho0 I
    D.flat[:: z.size + 1] -= rho0
    if z.size == 1:
        lam, zeta, kappa = D[0], z, c  # the 1x1 D is its own eigenvalue
    else:
        lam, V = symmetric_eig(D)
        zeta, kappa = _einsum("ji,j->i", V, z), _einsum("ji,j->i", V, c)
    if not lam[0] > margin:  # (also False on NaN)
        return PECoefficients(nan, nan, nan, False, margin=margin)
    # (4.28) with D^-1 = V diag(1 / lam) V'
    alpha = 1.0 - float(_einsum("i,i->", zeta, zeta / lam))
    beta = -float(_einsum("i,i->", zeta, kappa / lam))
    gamma = s - rho0 - float(_einsum("i,i->", kappa, kappa / lam))
    if not alpha < VERTEX_ALPHA:
        return PECoefficients(alpha, beta, gamma, True, margin=margin)
    # The same quadratic in the eigenbasis: q(u) = u^2 + s - rho0 - sum_i (zeta_i u +
    # kappa_i)^2 / lam_i. Near the boundary lam_1 is small and the 1/lam_1 parts of beta^2
    # and alpha gamma cancel, but at the vertex the lam_1 term zeta_1 u* + kappa_1 is itself
    # O(lam_1) and is formed before dividing: accurate.
    u_star = -beta / alpha
    w = zeta * u_star + kappa
    q_star = u_star * u_star + s - rho0 - float(_einsum("i,i->", w, w / lam))
    return PECoefficients(alpha, beta, gamma, True, u_star, q_star, margin)


# Same numbers under every BLAS: the PE-MPC loop is sensitive to its initial conditions (a
# 1e-17 difference grows ~1.3x per step: fir-regulation seed 0 under two OpenBLAS kernels,
# 1e-17 at step 16, 1e-9 at step 86, with no decision flipped), so its arithmetic must
# not depend on the BLAS kernel the CPU selects. numpy's matmul and dot call BLAS, whose
# kernels sum in different orders; einsum (without ``optimize``) never calls BLAS, so the
# products here and in the chapter-4 loop are einsum's, and the eigenproblem is Jacobi's
# (below), not LAPACK's. ``c_einsum`` is what ``np.einsum`` calls without ``optimize`` (the
# same kernel, the same numbers), without its Python dispatch (~0.7 us of a ~1.5 us call at
# these 1-10 entry sizes; ~4,000 calls per PE-MPC run).
try:
    from numpy._core.multiarray import c_einsum as einsum_no_blas
except ImportError:  # numpy without the private module: the public wrapper
    einsum_no_blas = np.einsum
_einsum = einsum_no_blas


def symmetric_eig(D: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Ascending eigenvalues and orthonormal eigenvectors (columns) of the symmetric ``D``.

    Cyclic Jacobi rotations (Golub & Van Loan, Algorithm 8.5.3) in elementwise arithmetic:
    no BLAS or LAPACK call, so the same numbers on every CPU; a 2x2 ``D`` takes one
    rotation. Each rotation sets its off-diagonal pair to exactly zero; sweeps stop when
    every off-diagonal entry is below ``eps`` times its diagonal pair's scale.
    """
    # In Python floats, row lists: the same IEEE operations in the same order as numpy's
    # elementwise ones (a product, then a sum: no fused multiply-add either way), ~5x faster
    # at these 2x2-4x4 sizes than a numpy call per row or column.
    A = np.array(D, dtype=float).tolist()
    n = len(A)
    V = np.eye(n).tolist()
    for _sweep in range(60):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p][q]
                if abs(apq) <= 1e-18 * (abs(A[p][p]) + abs(A[q][q])) or apq == 0.0:
                    A[p][q] = A[q][p] = 0.0
                    continue
                rotated = True
                tau = (A[q][q] - A[p][p]) / (2.0 * apq)
                t = math.copysign(1.0, tau) / (abs(tau) + math.sqrt(1.0 + tau * tau))
                cos = 1.0 / math.sqrt(1.0 + t * t)
                sin = t * cos
                for row in A:  # A <- J' A J, J the (p, q) rotation: columns, then rows
                    ap, aq = row[p], row[q]
                    row[p], row[q] = cos * ap - sin * aq, sin * ap + cos * aq
                Ap, Aq = A[p], A[q]
                A[p] = [cos * a - sin * b for a, b in zip(Ap, Aq, strict=True)]
                A[q] = [sin * a + cos * b for a, b in zip(Ap, Aq, strict=True)]
                A[p][q] = A[q][p] = 0.0
                for row in V:
                    vp, vq = row[p], row[q]
                    row[p], row[q] = cos * vp - sin * vq, sin * vp + cos * vq
        if not rotated:
            break
    lam = np.array([A[i][i] for i in range(n)])
    order = np.argsort(lam, kind="stable")
    return lam[order], np.array(V).reshape(n, n)[:, order]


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
    """The four sign cases of the scalar PE constraint ``q(u) >= -margin``, intersected with
    the input bounds.

    Decisions to a margin (:data:`DECISION_RTOL`): ``q(u) = alpha u^2 + 2 beta u + gamma``
    may fall ``c.margin`` below zero, so by the Schur complement ``lambda_min(Omega_k) >=
    rho0 - margin``; ``alpha`` counts as zero when ``|alpha| <= DECISION_RTOL (1 + z' D^-1
    z)``, its own rounding scale. A quantity that is zero in exact arithmetic (a tangent
    root, a structurally singular direction) is thereby classified alike on every machine.
    """
    alpha, beta = c.alpha, c.beta
    gamma = c.gamma + c.margin
    nan = float("nan")
    pieces: list[tuple[float, float, Side]]
    if alpha < VERTEX_ALPHA and math.isfinite(c.q_vertex):
        # z' D^-1 z > 2: D is ill conditioned along z (the boundary Omega_{k-1} ~ rho0 I),
        # alpha, beta, gamma ~ 1/lambda_min(D) and beta^2 - alpha gamma cancels (seen: 0.0
        # computed, O(1) exact; the roots of a 1e-9-wide interval off by ~1e-9, so the
        # applied u_k violated Omega_k >= rho0 I). The vertex form has no cancellation:
        # q(u) = alpha (u - u*)^2 + q(u*), feasible |u - u*| <= sqrt(q(u*) / -alpha).
        q_star = c.q_vertex + c.margin
        if q_star < 0.0:
            case, roots, pieces = SignCase.EMPTY, (nan, nan), []
        else:
            half = math.sqrt(q_star / -alpha)
            lo, hi = roots = (c.vertex - half, c.vertex + half)
            case = SignCase.INTERVAL
            pieces = [(max(lo, u_min), min(hi, u_max), Side.NONE)]
    elif abs(alpha) <= DECISION_RTOL * (2.0 - alpha):  # alpha = 1 - z' D^-1 z counts as 0
        if beta == 0.0:
            case, roots = (SignCase.EVERYTHING if gamma >= 0 else SignCase.EMPTY), (nan, nan)
            pieces = [(u_min, u_max, Side.NONE)] if gamma >= 0 else []
        else:
            r = -gamma / (2.0 * beta)
            case = SignCase.LINEAR
            if beta > 0:
                roots, pieces = (nan, r), [(max(r, u_min), u_max, Side.UPPER)]
            else:
                roots, pieces = (r, nan), [(u_min, min(r, u_max), Side.LOWER)]
    else:
        disc = beta * beta - alpha * gamma
        if disc <= 0.0:
            case = SignCase.EVERYTHING if alpha > 0 else SignCase.EMPTY
            roots = (nan, nan)
            pieces = [(u_min, u_max, Side.NONE)] if alpha > 0 else []
        else:
            lo, hi = roots = _roots(alpha, beta, gamma, disc)
            if alpha > 0:
                case = SignCase.EXTERIOR
                pieces = [
                    (max(hi, u_min), u_max, Side.UPPER),
                    (u_min, min(lo, u_max), Side.LOWER),
                ]
            else:
                case = SignCase.INTERVAL
                pieces = [(max(lo, u_min), min(hi, u_max), Side.NONE)]
    kept = tuple(p for p in pieces if p[0] <= p[1])
    full = len(kept) == 1 and kept[0][0] == u_min and kept[0][1] == u_max
    if full:
        kept = ((u_min, u_max, Side.NONE),)  # the roots lie outside the bounds
    return FeasibleSet(case, roots, kept, full, (u_min, u_max))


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


def _better(new: QPResult, best: QPResult) -> bool:
    """Whether ``new`` replaces ``best`` among the PE QPs (4.31d).

    The lower cost wins unless the costs agree to DECISION_RTOL relative (a tie: from rest
    the zero-set-point problem is symmetric under u -> -u, so its two PE QPs tie exactly and
    rounding picked the winner). A tie goes to the larger first move: the thesis leaves the
    choice open; any fixed rule makes it machine independent, and this one also does not
    depend on the order in which the intervals are solved (docs/deviations.md, chapter 4).
    """
    tol = DECISION_RTOL * (1.0 + abs(new.obj) + abs(best.obj))
    if abs(new.obj - best.obj) <= tol:
        return float(new.u[0]) > float(best.u[0])
    return new.obj < best.obj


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
        if res.ok and (best is None or _better(res, best[0])):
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

"""Single-shooting nonlinear MPC, problem (2.16), solved with scipy.

    min_U  F(x_Np) + sum_{j=0}^{Np-1} g(x_j, u_j),   g = x'Qx + u'Ru,  F = x'Sx
    s.t.   x_{j+1} = f(x_j, u_j) (noise replaced by its zero mean),  u_j in U (a box)

The gradient comes from the adjoint (backward) recursion, so L-BFGS-B needs one forward and
one backward sweep per iteration. Each solve is warm-started from the previous solution
shifted by one step, the last move repeated.

:func:`cost_and_adjoint` (the cost and the backward sweep, plain loops) is the one
implementation: :meth:`ShootingNMPC.cost_and_grad` runs it in Python on the model's
callables; a model may pass ``cost_and_grad``, the same source compiled with numba along its
own rollout (studies/unobservable/run.py), which takes the per-iteration cost from ~200 us of
interpreter work to a few us.

:func:`lbfgsb` is scipy's ``minimize(..., method="L-BFGS-B", jac=True)`` for a box: the same
L-BFGS-B routine of scipy (``setulb``) driven by the same reverse-communication loop, the same
arguments and the same evaluations, without the wrappers around them (``ScalarFunction``,
``MemoizeJac``, the bounds' conversions: ~1.4 ms of a ~2 ms solve of the section 5.4 NMPC, a
few us of work per iteration). Bitwise scipy's result (tests/test_nmpc_lbfgsb.py). The
routine is private to scipy: it is called only under the scipy version whose loop this
repeats (:data:`LBFGSB_SCIPY`, the version requirements.lock pins); scipy's ``minimize``
runs with any other, where the routine is not found, for an all-fixed box, and as the tests'
reference.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from types import ModuleType
from typing import NamedTuple

import numpy as np
import scipy
from numba.extending import register_jitable
from scipy.optimize import Bounds, minimize

from empc_cli.control.status import Status, StepResult

# The scipy whose _minimize_lbfgsb loop lbfgsb repeats (its C L-BFGS-B of 1.15 on, the
# setulb arguments of 1.17): with any other version lbfgsb runs scipy's minimize itself.
LBFGSB_SCIPY = "1.17."


def _lbfgsb_routine(version: str) -> ModuleType | None:
    """scipy's module of the L-BFGS-B routine (``setulb``) under :data:`LBFGSB_SCIPY`; None
    under another version or where it is not found."""
    if not version.startswith(LBFGSB_SCIPY):
        return None
    try:
        from scipy.optimize import _lbfgsb
    except ImportError:
        return None
    return _lbfgsb


_lbfgsb = _lbfgsb_routine(scipy.__version__)

Dynamics = Callable[[np.ndarray, np.ndarray], np.ndarray]
Jacobian = Callable[[np.ndarray, np.ndarray], np.ndarray]
# (flat U, x0) -> (cost, gradient) of (2.16a), e.g. compiled for one model
CostAndGrad = Callable[[np.ndarray, np.ndarray], tuple[float, np.ndarray]]


@register_jitable
def _quadratic(v: np.ndarray, M: np.ndarray) -> float:
    """v' M v, summed in row order."""
    total = 0.0
    for i in range(v.size):
        for k in range(v.size):
            total += v[i] * M[i, k] * v[k]
    return total


@register_jitable
def cost_and_adjoint(
    X: np.ndarray,
    U: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    S: np.ndarray,
) -> tuple[float, np.ndarray]:
    """Cost (2.16a) of the rollout X (Np + 1, n) under U (Np, m) and its gradient dJ/dU
    (flat) by the adjoint recursion, A[j] = df/dx, B[j] = df/du at (x_j, u_j)."""
    horizon, n, m = U.shape[0], X.shape[1], U.shape[1]
    state_cost, input_cost = 0.0, 0.0
    for j in range(horizon):
        state_cost += _quadratic(X[j], Q)
        input_cost += _quadratic(U[j], R)
    cost = state_cost + input_cost + _quadratic(X[horizon], S)
    lam = np.zeros(n)  # dJ/dx_Np = 2 S x_Np
    for i in range(n):
        for k in range(n):
            lam[i] += 2.0 * S[i, k] * X[horizon, k]
    grad = np.zeros((horizon, m))
    for j in range(horizon - 1, -1, -1):
        nxt = np.zeros(n)
        for a in range(m):  # 2 R u_j + B_j' lam
            for b in range(m):
                grad[j, a] += 2.0 * R[a, b] * U[j, b]
            for i in range(n):
                grad[j, a] += B[j, i, a] * lam[i]
        for a in range(n):  # 2 Q x_j + A_j' lam
            for b in range(n):
                nxt[a] += 2.0 * Q[a, b] * X[j, b]
            for i in range(n):
                nxt[a] += A[j, i, a] * lam[i]
        lam = nxt
    return cost, grad.ravel()


# scipy's defaults of minimize(method="L-BFGS-B") (scipy.optimize._lbfgsb_py._minimize_lbfgsb)
LBFGSB_MAXCOR, LBFGSB_MAXLS = 10, 20
LBFGSB_FACTR = 2.2204460492503131e-09 / np.finfo(float).eps  # ftol / eps
LBFGSB_PGTOL = 1e-5  # gtol
LBFGSB_MAXITER = LBFGSB_MAXFUN = 15000
_CONVERGED = 4  # setulb's task codes: 1 new iteration, 3 evaluate f and g at x, 4 converged
_NEW_X, _FG = 1, 3


class LbfgsbResult(NamedTuple):
    """What :meth:`ShootingNMPC.control` reads of scipy's ``OptimizeResult``."""

    x: np.ndarray
    fun: float
    nit: int
    success: bool


def lbfgsb(
    fun_and_grad: CostAndGrad,
    x0: np.ndarray,
    x_arg: np.ndarray,
    bounds: Bounds,
) -> LbfgsbResult:
    """``minimize(fun_and_grad, x0, args=(x_arg,), jac=True, method="L-BFGS-B",
    bounds=bounds)`` with scipy's default options, bitwise: x0 clipped to the box, f and g
    evaluated at it, then ``setulb`` called in a loop with the same workspace; f and g are
    evaluated again when it asks at a point that differs from the last one evaluated (the
    memo of scipy's ``ScalarFunction``; the same count of evaluations for ``maxfun``)."""
    lb, ub = np.asarray(bounds.lb, dtype=float), np.asarray(bounds.ub, dtype=float)
    x0 = np.asarray(x0, dtype=float).ravel()
    n = x0.size
    if _lbfgsb is None or lb.shape != (n,) or ub.shape != (n,) or np.all(lb == ub):
        res = minimize(fun_and_grad, x0, args=(x_arg,), jac=True, method="L-BFGS-B", bounds=bounds)
        # an all-fixed box: scipy's result has no iteration count (none was made)
        return LbfgsbResult(res.x, res.fun, int(res.get("nit", 0)), bool(res.success))
    # scipy's round trip through old-style bounds: a NaN bound is no bound (None, then inf)
    lb, ub = np.where(lb > -np.inf, lb, -np.inf), np.where(ub < np.inf, ub, np.inf)
    if np.any(lb > ub):
        raise ValueError("LBFGSB - one of the lower bounds is greater than an upper bound.")
    m = LBFGSB_MAXCOR
    low, up = np.where(np.isinf(lb), 0.0, lb), np.where(np.isinf(ub), 0.0, ub)
    # nbd: 0 unbounded, 1 lower only, 2 both, 3 upper only (scipy's bounds_map)
    nbd = np.where(np.isinf(lb), np.where(np.isinf(ub), 0, 3), np.where(np.isinf(ub), 1, 2))
    nbd = nbd.astype(np.int32)

    def evaluate(point: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = fun_and_grad(np.copy(point), x_arg)  # scipy passes a copy
        if not np.isscalar(value):
            value = np.asarray(value).item()
        if type(grad) is not np.ndarray or not grad.ndim:  # np.atleast_1d, without its call
            grad = np.atleast_1d(grad)
        return value, grad

    x_eval = np.array(np.clip(x0, lb, ub), dtype=float)  # ScalarFunction's x, a copy
    f_eval, g_eval = evaluate(x_eval)  # its initial evaluation
    nfev = 1
    x = np.array(x_eval, dtype=np.float64)
    f: float | np.ndarray = np.array(0.0)
    g = np.zeros(n)
    wa = np.zeros(2 * m * n + 5 * n + 11 * m * m + 8 * m)
    iwa = np.zeros(3 * n, dtype=np.int32)
    task, ln_task = np.zeros(2, dtype=np.int32), np.zeros(2, dtype=np.int32)
    lsave, isave = np.zeros(4, dtype=np.int32), np.zeros(44, dtype=np.int32)
    dsave = np.zeros(29)
    iterations = 0
    setulb = _lbfgsb.setulb
    while True:
        g = g.astype(np.float64)
        setulb(m, x, low, up, nbd, f, g, LBFGSB_FACTR, LBFGSB_PGTOL, wa, iwa, task, lsave,
               isave, dsave, LBFGSB_MAXLS, ln_task)  # fmt: skip
        if task[0] == _FG:
            # np.array_equal(x, x_eval) (same shape: the elementwise test), without its call
            if not (x == x_eval).all():
                x_eval = np.array(x, dtype=float)
                f_eval, g_eval = evaluate(x_eval)
                nfev += 1
            f, g = f_eval, g_eval
        elif task[0] == _NEW_X:
            iterations += 1
            if iterations >= LBFGSB_MAXITER:
                task[0], task[1] = 5, 504
            elif nfev > LBFGSB_MAXFUN:
                task[0], task[1] = 5, 502
        else:
            break
    return LbfgsbResult(x, f, iterations, bool(task[0] == _CONVERGED))  # type: ignore[arg-type]


class ShootingNMPC:
    """NMPC (2.16) for a model ``f(x, u)`` with Jacobians ``jac_x``, ``jac_u``.

    ``cost_and_grad``, optional: the model's compiled evaluation of
    :meth:`ShootingNMPC.cost_and_grad` (same numbers; used by :meth:`control`).
    """

    def __init__(
        self,
        f: Dynamics,
        jac_x: Jacobian,
        jac_u: Jacobian,
        Q: np.ndarray,
        R: np.ndarray,
        S: np.ndarray,
        horizon: int,
        u_min: float = -np.inf,
        u_max: float = np.inf,
        m: int = 1,
        cost_and_grad: CostAndGrad | None = None,
    ) -> None:
        self.f, self.jac_x, self.jac_u = f, jac_x, jac_u
        self.Q, self.R, self.S = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (Q, R, S))
        self.horizon, self.m = horizon, m
        # built once: given [(lo, hi)] * n, minimize converts the list to a Bounds on every
        # call (~10 us per step of the unobservable loop); the same lb, ub either way
        self.bounds = Bounds(np.full(horizon * m, float(u_min)), np.full(horizon * m, float(u_max)))
        self.plan = np.zeros((horizon, m))
        self._objective = self.cost_and_grad if cost_and_grad is None else cost_and_grad

    def cost_and_grad(self, flat_u: np.ndarray, x0: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost of (2.16a) and its gradient w.r.t. the input sequence (adjoint method)."""
        U = flat_u.reshape(self.horizon, self.m)
        X = np.empty((self.horizon + 1, x0.size))
        A = np.empty((self.horizon, x0.size, x0.size))
        B = np.empty((self.horizon, x0.size, self.m))
        X[0] = x0
        for j in range(self.horizon):
            X[j + 1] = self.f(X[j], U[j])
            A[j], B[j] = self.jac_x(X[j], U[j]), self.jac_u(X[j], U[j])
        cost, grad = cost_and_adjoint(X, U, A, B, self.Q, self.R, self.S)
        return float(cost), grad

    def control(self, x_hat: np.ndarray, k: int) -> tuple[np.ndarray, dict[str, object]]:
        warm = np.vstack([self.plan[1:], self.plan[-1:]])  # shifted previous solution
        start = time.perf_counter()
        res = lbfgsb(self._objective, warm.ravel(), np.asarray(x_hat, float), self.bounds)
        elapsed = time.perf_counter() - start
        if np.all(np.isfinite(res.x)) and np.isfinite(res.fun):
            self.plan = res.x.reshape(self.horizon, self.m)
            # scipy's failure: the returned iterate is still used
            status = Status.OPTIMAL if res.success else Status.INACCURATE
        else:
            self.plan = warm  # non-finite cost or iterate: the shifted previous plan
            status = Status.NON_FINITE
        cost = float(res.fun) if np.isfinite(res.fun) else np.nan
        step = StepResult(self.plan[0].copy(), status, cost, elapsed)
        return step.u, step.record(iterations=int(res.nit))

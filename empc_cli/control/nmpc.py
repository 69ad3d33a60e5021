"""Single-shooting nonlinear MPC, problem (2.16), solved with scipy.

    min_U  F(x_Np) + sum_{j=0}^{Np-1} g(x_j, u_j),   g = x'Qx + u'Ru,  F = x'Sx
    s.t.   x_{j+1} = f(x_j, u_j) (noise replaced by its zero mean),  u_j in U (a box)

The gradient comes from the adjoint (backward) recursion, so L-BFGS-B needs one forward and
one backward sweep per iteration. Each solve is warm-started from the previous solution
shifted by one step, the last move repeated.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize

from empc_cli.control.status import Status, StepResult

Dynamics = Callable[[np.ndarray, np.ndarray], np.ndarray]
Jacobian = Callable[[np.ndarray, np.ndarray], np.ndarray]


class ShootingNMPC:
    """NMPC (2.16) for a model ``f(x, u)`` with Jacobians ``jac_x``, ``jac_u``."""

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
    ) -> None:
        self.f, self.jac_x, self.jac_u = f, jac_x, jac_u
        self.Q, self.R, self.S = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (Q, R, S))
        self.horizon, self.m = horizon, m
        lo = None if np.isneginf(u_min) else u_min
        hi = None if np.isposinf(u_max) else u_max
        self.bounds = [(lo, hi)] * (horizon * m)
        self.plan = np.zeros((horizon, m))

    def cost_and_grad(self, flat_u: np.ndarray, x0: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost of (2.16a) and its gradient w.r.t. the input sequence (adjoint method)."""
        U = flat_u.reshape(self.horizon, self.m)
        X = np.empty((self.horizon + 1, x0.size))
        X[0] = x0
        for j in range(self.horizon):
            X[j + 1] = self.f(X[j], U[j])
        Xs, Q, R = X[:-1], self.Q, self.R
        cost = (
            np.einsum("ji,ik,jk->", Xs, Q, Xs)
            + np.einsum("ji,ik,jk->", U, R, U)
            + X[-1] @ self.S @ X[-1]
        )
        grad = np.empty_like(U)
        lam = 2.0 * self.S @ X[-1]  # dJ/dx_Np
        for j in range(self.horizon - 1, -1, -1):
            grad[j] = 2.0 * R @ U[j] + self.jac_u(X[j], U[j]).T @ lam
            lam = 2.0 * Q @ X[j] + self.jac_x(X[j], U[j]).T @ lam
        return float(cost), grad.ravel()

    def control(self, x_hat: np.ndarray, k: int) -> tuple[np.ndarray, dict[str, object]]:
        warm = np.vstack([self.plan[1:], self.plan[-1:]])  # shifted previous solution
        start = time.perf_counter()
        res = minimize(
            self.cost_and_grad,
            warm.ravel(),
            args=(np.asarray(x_hat, float),),
            jac=True,
            method="L-BFGS-B",
            bounds=self.bounds,
        )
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

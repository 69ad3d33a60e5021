"""C7 (beyond the thesis): nonlinear MPC of the AUV by sequential quadratic programming.

Same problem as C3 of section 3.3, solved to (near) optimality instead of by one QP: cost
(3.30) with Q = diag(0, 0, Q_c, 1, 0) (3.29), constant R = R_c, terminal weight S, horizon
Np, |beta| <= beta_max, but the predicted states come from the nonlinear Euler model (3.27)
rolled out from the estimate, not from a linearisation. The NLP in U = (beta_0..beta_Np-1)

    J(U) = z_0' Q z_0 + sum_{i=1}^{Np-1} z_i' Q z_i + z_Np' S z_Np + R_c sum_i beta_i^2,
    x_{i+1} = x_i + delta f(x_i, beta_i, 0)  (3.27),  z_i = x_i[1:]

is solved by a Gauss-Newton SQP of our own (no IPOPT: the NLP has box constraints only, so
each SQP subproblem is exactly the C3 condensed box QP). The rollout, its Jacobians, the
condensed QP (H, g, const) along it and J(U) are evaluated by the compiled model of
``studies/auv/model_casadi.py`` (the same expressions as ``models.auv``; ``nonlinear_cost`` and
``ltv_along_plan`` with ``condense`` are the test oracles):

1. iterate U^0 = the previous plan shifted by one with 0 appended (3.35), as C3;
2. linearise the Euler model along the rollout of U^j (section 3.2.3, (3.36), (3.28)),
   condense (3.42)-(3.48), solve the box QP (as C3: ``DaqpBoxQP``) -> U_qp;
3. direction d = U_qp - U^j (feasible: the box is convex); backtracking line search
   t = 1, 1/2, ... on the true J with the Armijo condition
   J(U^j + t d) <= J(U^j) + c_1 t grad q(U^j)' d, where grad q = H U^j + g of the QP, which
   equals grad J at U^j (the QP matches J to first order there);
4. stop when max |t d| <= ``step_tol_rad`` (converged) or after ``max_iterations``.

Evaluations (``model_casadi.IterateQp``): one compiled call at an iterate gives J and the
affine models along its rollout (which the C kernel condenses into the QP). J(U^0) and the
full step's J(U^j + d) come from that call, so an accepted full step (about two thirds of
the iterations in a descent from 100 m) has its next QP's models already. The shorter steps
t < 1, and a full step no QP can follow (the last iteration, or max |d| <= ``step_tol_rad``),
use the cheaper cost-only rollout; a point accepted at t < 1 is evaluated again for its
models (the same values). The iterates are the plain SQP's (tests/test_auv_nmpc.py: a numpy
SQP as the oracle, to 1e-8; closed loops bitwise those of the separate model and cost calls
before, docs/performance.md).

With ``max_iterations = 1`` and no line search the first iterate is the C3 plan exactly
(tests/test_auv_nmpc.py). Status codes (recorded per step under ``controller/``):
0 = converged; 1 = iteration limit, line-search failure or a later QP failure: the last
accepted iterate (cost never above the warm start's) is applied; 5 = fallback as C1-C6: the
first QP failed, the shifted previous plan is applied. Times as in ``mpc``
(``line_search_time_s`` includes the full step's call, which also gives the next QP's models;
``linearise_time_s`` the other model calls and the condensing); ``iterations``
counts SQP iterations, ``qp_iterations`` the solver's. Each QP is warm started (DAQP) from
the optimal active bounds of the previous one (at the first iteration: the previous step's
last, shifted by one as the plan). cond(H) of each step's first QP (as C3's) is computed
after the loop, as for C1-C6 (:meth:`AuvNmpc.hessian_conditions`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from empc_cli.control.condensed import CondensedQP, condensed_from_flat
from empc_cli.control.qp import DaqpBoxQP
from empc_cli.control.status import Status, StepResult

from . import model as auv
from .mpc import (
    Array,
    AuvMpc,
    MpcSettings,
    conditions_of,
    shifted,
    stage_weight,
    terminal_weight,
)

ARMIJO_C1 = 1e-4
MIN_STEP = 1.0 / 64  # smallest line-search step tried before giving up


@dataclass(frozen=True)
class SqpSettings:
    """SQP limits of C7 (the [nmpc] table of experiments/auv.toml)."""

    max_iterations: int
    step_tol_rad: float

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError(f"[nmpc].max_iterations must be >= 1, got {self.max_iterations}")
        if not self.step_tol_rad > 0.0:
            raise ValueError(f"[nmpc].step_tol_rad must be positive, got {self.step_tol_rad}")


def nonlinear_cost(
    x_hat: ArrayLike, plan: ArrayLike, Q: Array, S: Array, R: float, p: auv.AuvParams, dt: float
) -> float:
    """J(U) above: the cost (3.30) of ``plan`` along the nonlinear Euler rollout (3.27)."""
    plan = np.asarray(plan, dtype=float)
    x = np.asarray(x_hat, dtype=float)
    z0 = x[1:]
    total = float(z0 @ Q @ z0 + R * plan @ plan)
    for i, beta in enumerate(plan):
        x = auv.euler_step(x, beta, dt, p)
        z = x[1:]
        total += float(z @ (S if i == plan.size - 1 else Q) @ z)
    return total


class AuvNmpc:
    """C7: ``control(x_hat, k)`` like :class:`~empc_cli.studies.auv.mpc.AuvMpc`."""

    def __init__(
        self, p: auv.AuvParams, s: MpcSettings, sqp: SqpSettings, line_search: bool = True
    ) -> None:
        self.p, self.s, self.sqp, self.line_search = p, s, sqp, line_search
        self.Q = stage_weight(s)
        self.S = terminal_weight(p, s)
        self.R = s.input_weight  # constant R_c, as C3
        self.plan = np.zeros(s.horizon)
        self.lb = np.full(s.horizon, -s.beta_max_rad)
        self.ub = np.full(s.horizon, s.beta_max_rad)
        self._hessians: list[Array] = []  # H of the first QP of every step
        self._active: np.ndarray | None = None  # optimal active bounds of the last QP
        self._daqp = DaqpBoxQP(self.lb, self.ub) if s.qp_solver == "daqp" else None
        from . import (
            model_casadi as auv_casadi,  # imports CasADi (~1 s): only when used
        )

        # Compiled model (studies/auv/model_casadi.py): the condensed LTV QP along a plan and
        # J(U); the numpy ltv_along_plan + condense and nonlinear_cost are their test oracles.
        dt = s.sample_time_s
        weights = (tuple(map(tuple, self.Q)), tuple(map(tuple, self.S)))
        # The iterate's J(U) and QP from one call (IterateQp); the cheaper cost-only function
        # for the line search's shorter steps.
        self._iterate = auv_casadi.IterateQp(p, dt, s.horizon, weights, self.R)
        cost = auv_casadi.native_of(auv_casadi.rollout_cost, p, dt, s.horizon, *weights, self.R)
        self._cost = auv_casadi.Evaluator(cost)

    def cost(self, x_hat: Array, plan: Array) -> float:
        """J(U) of :func:`nonlinear_cost`, by the compiled rollout."""
        return float(self._cost(x_hat, plan)[0])

    def compiled_qp(self, x_hat: Array, plan: Array) -> Array:
        """[vec H; g; const] of the condensed LTV QP along ``plan`` (3.36), (3.28), (3.42)."""
        self._iterate.cost(x_hat, plan)
        return self._iterate.qp()

    def condensed_qp(self, x_hat: Array, plan: Array, flat: Array | None = None) -> CondensedQP:
        """The SQP subproblem at ``plan``: C3's condensed QP (3.43)-(3.48) along it."""
        flat = self.compiled_qp(x_hat, plan) if flat is None else flat
        return condensed_from_flat(flat, self.lb, self.ub, x_hat[1:])

    # the configured solver on a QP (DAQP: one DaqpBoxQP for the run, warm started), as C3's
    solve_qp = AuvMpc.solve_qp

    def hessian_conditions(self, steps: np.ndarray | None = None) -> Array:
        """cond(H) (3.40) of the first QP of every ``control`` call so far, in call order;
        with ``steps`` (a mask over the calls) those calls' only, NaN at the others."""
        return conditions_of(self._hessians, steps)  # the list as it is: no stack of 1,000 H

    def control(self, x_hat: ArrayLike, k: int) -> tuple[Array, dict[str, float | int]]:
        """Rudder angle beta_k (1,) and the step's ``info``; never raises on solver failure."""
        t0 = time.perf_counter()
        x_hat = np.asarray(x_hat, dtype=float)
        U = shifted(self.plan)  # (3.35)
        t1 = time.perf_counter()
        J = self._iterate.cost(x_hat, U)  # J(U) and the models along U: one call
        lin_t = time.perf_counter() - t1
        at_U = True  # the iterate's models are U's
        status, qp_status, qp_iters, sqp_iters = Status.INACCURATE, 0, 0, 0
        asm_t = solve_t = search_t = 0.0
        active = None if self._active is None else shifted(self._active)  # as (3.35)
        for j in range(self.sqp.max_iterations):
            t1 = time.perf_counter()
            if not at_U:
                self._iterate.cost(x_hat, U)
            flat = self._iterate.qp()  # (3.36), (3.28), (3.42)-(3.48)
            t2 = time.perf_counter()
            qp = condensed_from_flat(flat, self.lb, self.ub, x_hat[1:])
            t3 = time.perf_counter()
            result = self.solve_qp(qp, active)
            active = result.active  # warm start of the next QP (None after a failure)
            lin_t, asm_t = lin_t + t2 - t1, asm_t + t3 - t2
            solve_t += result.solve_time_s
            qp_status, qp_iters = int(result.status), qp_iters + result.iterations
            if j == 0:  # diagnostic of the first QP, as C3's cond(H)
                self._hessians.append(qp.H)
            if not result.ok:
                if j == 0:
                    status = Status.FALLBACK
                break
            sqp_iters += 1
            d = result.u - U
            d_max = float(np.abs(d).max())
            t4 = time.perf_counter()
            step, accepted = 1.0, not self.line_search
            trial = U + d
            # the full step by the iterate's call (its models serve the next QP if accepted),
            # unless no QP follows it (the last iteration, or the step stops the SQP however
            # short it is); shorter steps by the cost alone
            last = j + 1 == self.sqp.max_iterations or d_max <= self.sqp.step_tol_rad
            J_new = self.cost(x_hat, trial) if last else self._iterate.cost(x_hat, trial)
            if self.line_search:
                slope = float((qp.H @ U + qp.g) @ d)  # = grad J(U)' d
                while step >= MIN_STEP:
                    if step < 1.0:
                        trial = U + step * d
                        J_new = self.cost(x_hat, trial)
                    if J_new <= J + ARMIJO_C1 * step * slope:
                        accepted = True
                        break
                    step *= 0.5
            search_t += time.perf_counter() - t4
            if not accepted:
                break  # no decrease along the QP direction: keep U
            U, J, at_U = trial, J_new, step == 1.0 and not last
            if step * d_max <= self.sqp.step_tol_rad:
                status = Status.OPTIMAL
                break
        self._active = active
        # guards round-off only: U is in the box (np.clip's values, ~4x faster)
        self.plan = np.minimum(np.maximum(U, self.lb), self.ub)
        if (self.plan != U).any():
            J = self.cost(x_hat, self.plan)
        outcome = StepResult(self.plan[:1].copy(), status, J, solve_t)
        info = outcome.record(
            qp_status=qp_status,
            weight_R=self.R,
            iterations=sqp_iters,
            qp_iterations=qp_iters,
            linearise_time_s=lin_t,
            assemble_time_s=asm_t,
            line_search_time_s=search_t,
        )
        info["step_time_s"] = time.perf_counter() - t0
        return outcome.u, info

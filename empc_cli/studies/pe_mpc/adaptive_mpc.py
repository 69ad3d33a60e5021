"""Adaptive PE-MPC of chapter 4: output MPC (4.31)/(4.32)/(4.33), RLS, PE split (4.27).

Models are ``x+ = A x + B u, y = C x`` with scalar ``u`` and ``y``:

- FIR (2.12)/(4.31b), strictly causal: ``y_k = theta' [u_{k-1}, ..., u_{k-N}]``, state the
  past N inputs (``A`` the shift, ``B = e_1``, ``C = theta'``): :func:`fir_model`.
- ARMA (4.34): ``y_k = a y_{k-1} + b u_{k-1}`` read as ``A_hat = a``, ``B_hat = b`` (the
  printed ``-A_hat`` contradicts estimates converging to (1, 0.5)): :func:`arma_model`.

Cost over ``y_{k+1} ... y_{k+Np}`` and ``u_k ... u_{k+Np-1}``::

    J = 1/2 sum_j Q (y_{k+j+1} - y_s)^2 + R v_j^2,   v_j = u_{k+j} (4.31a) or
                                                      v_j = u_{k+j} - u_{k+j-1} (4.32, 4.33a)

condensed into ``1/2 U' H U + g' U + const``. ``delta_u_first = False`` (a reading of
(4.32) tested in docs/deviations.md, not the default) drops the first move's term
``R (u_k - u_{k-1})^2``, so the cost no longer ties ``u_k`` to the applied ``u_{k-1}``.
``H`` is built when the model changes (every model update), ``g`` each step.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.control.pe import (
    Side,
    SignCase,
    einsum_no_blas,
    feasible_set,
    schur_coefficients,
    shift_set,
    solve_pe_qp,
)
from empc_cli.control.qp import solve_box_qp
from empc_cli.control.status import StepResult
from empc_cli.estimation.rls import RLS

FloatArray = NDArray[np.float64]
Model = tuple[FloatArray, FloatArray, FloatArray]


def fir_model(theta: ArrayLike) -> Model:
    """State-space form of the strictly causal FIR model with coefficients ``theta``."""
    theta = np.asarray(theta, dtype=float).ravel()
    n = theta.size
    A = np.eye(n, k=-1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    return A, B, theta[None, :]


def arma_model(theta: ArrayLike) -> Model:
    """``x+ = a x + b u, y = x`` from ``theta = [a, b]`` (4.34)."""
    a, b = np.asarray(theta, dtype=float).ravel()
    return np.array([[a]]), np.array([[b]]), np.array([[1.0]])


class OutputMPC:
    """Condensed output-tracking MPC with a penalty on ``u`` or on ``delta u``."""

    def __init__(
        self, horizon: int, Q: float, R: float, delta_u: bool, delta_u_first: bool = True
    ) -> None:
        self.Np, self.Q, self.R, self.delta_u = int(horizon), float(Q), float(R), delta_u
        self.delta_u_first = delta_u_first
        M = np.eye(self.Np)
        if delta_u:
            M -= np.eye(self.Np, k=-1)  # v = M U - e_1 u_prev
            if not delta_u_first:
                M[0] = 0.0  # (4.32) read from j = 1: no term on u_k - u_{k-1}
        self.M = M
        self._RMt = self.R * M.T  # R M' of g, fixed by the settings
        self.H = np.zeros((self.Np, self.Np))
        self.Phi = np.zeros((self.Np, 1))

    def set_model(self, A: ArrayLike, B: ArrayLike, C: ArrayLike) -> None:
        """Prediction ``Y = Phi x0 + Gamma U`` and the Hessian for a new model."""
        A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C))
        Np = self.Np
        self.Phi = np.zeros((Np, A.shape[0]))
        markov = np.zeros(Np)  # C A^i B
        Ai = np.eye(A.shape[0])
        for i in range(Np):  # einsum, not matmul: no BLAS (control/pe.py)
            markov[i] = einsum_no_blas("i,ij,j->", C[0], Ai, B[:, 0])
            Ai = einsum_no_blas("ij,jk->ik", A, Ai)
            self.Phi[i] = einsum_no_blas("i,ij->j", C[0], Ai)  # C A^{i+1}
        self.Gamma = np.array(
            [[markov[i - j] if j <= i else 0.0 for j in range(Np)] for i in range(Np)]
        )
        self._QGt = self.Q * self.Gamma.T  # Q Gamma' of g, fixed until the next model
        self.H = einsum_no_blas("ij,jk->ik", self._QGt, self.Gamma)
        self.H += einsum_no_blas("ij,jk->ik", self._RMt, self.M)

    def linear_term(self, x0: ArrayLike, y_s: float, u_prev: float) -> tuple[FloatArray, float]:
        """``g`` and the constant of the cost for state ``x0``, set-point and last input."""
        e = einsum_no_blas("ij,j->i", self.Phi, np.asarray(x0, dtype=float)) - y_s
        d = np.zeros(self.Np)
        if self.delta_u and self.delta_u_first:
            d[0] = u_prev
        g = einsum_no_blas("ij,j->i", self._QGt, e) - einsum_no_blas("ij,j->i", self._RMt, d)
        # g = (Q Gamma') e - (R M') d
        return g, 0.5 * (self.Q * einsum_no_blas("i,i->", e, e) + self.R * d[0] * d[0])


@dataclass(frozen=True)
class PESettings:
    P: int  # backwards-looking excitation horizon
    n_lags: int  # N, dimension of the excited regressor
    rho0: float  # SRC level (4.22)
    regressor: str  # "inputs": N input lags (4.24); "arma": the RLS regressor [u_k, y_k]
    # Input entries of the regressors (a reading tested in docs/deviations.md): "input" u_i
    # as (4.22)-(4.24) write it; "steady" u_i - u_s, u_s = y_s / (model DC gain) of the
    # current model and set-point; "mean" u_i minus the mean of the past inputs in Omega_k.
    signal: str = "input"


class AdaptivePEMPC:
    """Dynamic state feedback of section 4.2: RLS + occasionally updated model + PE split.

    Call :meth:`observe` with ``y_k`` before :meth:`control` (the run wires it through the
    plant's measurement). Per step: RLS update, model update every ``update_every`` steps
    (covariance reset if asked), PE coefficients from the past inputs, one QP or the split.

    While the trailing block D (4.25) is not positive definite no first move can make
    ``Omega_k > rho0 I``. Rule (docs/deviations.md): the exact test is applied to the largest
    ``n <= N`` leading regressor entries whose D is positive definite (to the decision
    margin of :data:`~empc_cli.control.pe.DECISION_RTOL`), with ``n`` growing by at most one
    per step (``pe/lags``). An empty PE set gives the fallback u_k = u_{k-P}.
    """

    def __init__(
        self,
        mpc: OutputMPC,
        model_of: Callable[[FloatArray], Model],
        rls: RLS,
        rls_regressor: Callable[[list[float], list[float]], FloatArray | None],
        theta_model0: ArrayLike,
        update_every: int,
        reset_on_update: bool,
        setpoint: Callable[[int], float],
        u_min: float,
        u_max: float,
        pe: PESettings | None,
        on_model_update: Callable[[FloatArray], None] | None = None,
        qp_method: str = "daqp",
    ) -> None:
        self.mpc, self.model_of, self.rls = mpc, model_of, rls
        self.rls_regressor = rls_regressor
        self.theta_model = np.array(theta_model0, dtype=float)
        self.update_every, self.reset_on_update = int(update_every), reset_on_update
        self.setpoint, self.u_min, self.u_max = setpoint, float(u_min), float(u_max)
        self.pe, self.on_model_update, self.qp_method = pe, on_model_update, qp_method
        self.u_hist: list[float] = []
        self.y_hist: list[float] = []
        self._y = float("nan")
        self._lags = 0
        self._lb, self._ub = np.full(mpc.Np, self.u_min), np.full(mpc.Np, self.u_max)
        mpc.set_model(*model_of(self.theta_model))

    def observe(self, y: ArrayLike) -> None:
        self._y = float(np.asarray(y).ravel()[0])

    def _adapt(self, k: int) -> bool:
        self.y_hist.append(self._y)
        phi = self.rls_regressor(self.u_hist, self.y_hist)
        if phi is not None:
            self.rls.update(phi, self._y)
        if k == 0 or k % self.update_every:
            return False
        self.theta_model = self.rls.theta.copy()
        self.mpc.set_model(*self.model_of(self.theta_model))
        if self.reset_on_update:
            self.rls.reset_covariance()
        if self.on_model_update is not None:
            self.on_model_update(self.theta_model)
        return True

    def _offset(self, k: int) -> float:
        """What ``pe.signal`` subtracts from each input entry of the regressors."""
        sig = self.pe.signal
        if sig == "input":
            return 0.0
        if sig == "steady":  # steady-state input of the current model: y_s / sum(Markov)
            return self.setpoint(k) / float(np.sum(self.mpc.Gamma[:, 0]))
        P, n = self.pe.P, self.pe.n_lags  # "mean": past inputs that enter Omega_k
        return float(np.mean(self.u_hist[-(P + n - 2) :]))

    def _rows(self, n: int, offset: float = 0.0) -> FloatArray:
        """Regressors ``phi_{k-j}``, j = 0..P-1, decision slot first, first ``n`` entries;
        input entries minus ``offset``."""
        P, u, y = self.pe.P, self.u_hist, self.y_hist
        k = len(u)  # u_hist holds u_0 .. u_{k-1}; phi_k has u_k, the decision, as 0
        if self.pe.regressor == "inputs":  # phi_i = [u_i, ..., u_{i-n+1}] (4.24)
            ext = np.zeros(P + n - 1)  # ext[m] = u_{k-m} - offset, ext[0] = 0 (u_k)
            ext[1:] = u[k - (P + n - 2) :][::-1]
            ext[1:] -= offset
            return ext[np.add.outer(np.arange(P), np.arange(n))]  # rows[j, lag] = ext[j + lag]
        rows = np.zeros((P, 2))  # phi_i = [u_i, y_i], i = k, k-1, ..., k-P+1
        rows[1:, 0] = u[k - P + 1 :][::-1]
        rows[1:, 0] -= offset
        rows[:, 1] = y[k - P + 1 :][::-1]  # y_hist holds y_0 .. y_k
        # C-contiguous as the other branch: BLAS sums a strided column in another order,
        # and schur_coefficients' dot products would differ in their last bits
        return np.ascontiguousarray(rows[:, :n])

    def _pe_set(self, k: int):
        pe = self.pe
        if pe is None or k < pe.P + 1 or len(self.u_hist) < pe.P + pe.n_lags - 2:
            return None, None, 0  # warm-up: plain MPC for the first P + 1 steps (4.3.1)
        n = min(self._lags + 1, pe.n_lags)
        off = self._offset(k)
        while True:
            rows = self._rows(n, off)
            c = schur_coefficients(rows[0, 1:], rows[1:], pe.rho0)
            if c.d_positive or n == 1:
                break
            n -= 1
        self._lags = n
        fs = feasible_set(c, self.u_min - off, self.u_max - off)
        return c, shift_set(fs, off), n

    def control(self, x_hat: ArrayLike, k: int) -> tuple[FloatArray, dict[str, object]]:
        t0 = time.perf_counter()
        updated = self._adapt(k)
        u_prev = self.u_hist[-1] if self.u_hist else 0.0
        y_s = self.setpoint(k)
        g, const = self.mpc.linear_term(x_hat, y_s, u_prev)
        lb, ub = self._lb, self._ub  # the solvers copy them
        c, fs, lags = self._pe_set(k)
        nan = float("nan")
        if fs is None or fs.full_box:
            res = solve_box_qp(self.mpc.H, g, lb, ub, method=self.qp_method)
            active, binding, n_qp, st_up, st_lo, fallback = Side.NONE, False, 1, -1, -1, False
            u_up = u_lo = nan
        else:
            sol = solve_pe_qp(
                self.mpc.H, g, lb, ub, fs, self.u_hist[-self.pe.P], method=self.qp_method
            )
            res, active, binding, n_qp = sol.result, sol.active, sol.binding, sol.n_qp
            st_up, st_lo, fallback = sol.status_upper, sol.status_lower, sol.fallback
            u_up, u_lo = sol.u_upper, sol.u_lower
        u0 = float(res.u[0]) if res.ok else float(np.clip(u_prev, self.u_min, self.u_max))
        self.u_hist.append(u0)
        u = np.array([u0])
        info: dict[str, object] = {
            "pe.alpha": nan if c is None else c.alpha,
            "pe.beta": nan if c is None else c.beta,
            "pe.gamma": nan if c is None else c.gamma,
            "pe.roots": np.array([nan, nan] if c is None else fs.roots),
            "pe.case_code": int(SignCase.WARMUP if c is None else fs.case),
            "pe.lags": lags,
            "pe.active": int(active),
            "pe.binding": int(binding),
            "pe.n_qp": n_qp,
            "pe.status_upper": st_up,
            "pe.status_lower": st_lo,
            "pe.fallback": int(fallback),
            "pe.u_upper": u_up,
            "pe.u_lower": u_lo,
            **StepResult(u, res.status, res.obj + const, time.perf_counter() - t0).record(),
            "ad.theta_hat": self.rls.theta.copy(),
            "ad.theta_model": self.theta_model.copy(),
            "ad.model_update": int(updated),
            "setpoint": y_s,
        }
        return u, info

"""MPC controllers C1-C6 of thesis chapter 3 (section 3.3) for the AUV of eqs (3.1)-(3.19).

One class, :class:`AuvMpc`, covers the six controllers as (prediction model) x (input weight):

=====  ===========  ====================================
id     model        input weight R in (3.30)
=====  ===========  ====================================
C1     LTI          constant R_c
C2     LTI          state dependent a kappa_hat_k^2 + b
C3     LTV          constant R_c
C4     LTV          state dependent
C5     LTV-LTI      constant R_c
C6     LTV-LTI      state dependent
=====  ===========  ====================================

Prediction state ``z = [w, q, theta, kappa, x_f]``: the surge u is held (section 3.3) at the
value in the estimate (u0 for the EKF); its column of the Euler Jacobian goes into the affine
term. Cost (3.30) with ``Q = diag(0, 0, Q_c, 1, 0)`` (weight 1 on y = kappa and Q_c on theta,
(3.29); the thesis prints no Q (3.31)), references zero (3.32), R held over the horizon
(computed once per step, (3.34)). Two readings of printed equations are options of [mpc]
(docs/deviations.md, chapter 3; tableS3_6): the terminal weight ``S`` (``terminal_weight``:
``"Q"``, the last block of Qhat (3.45) as printed, or ``"dare"``, the DARE solution of the LTI
Euler model over (w, q, theta, kappa) with that Q and R = R_c, x_f row and column zero; the
same S for all six controllers) and Bhat (``input_matrix``: ``"3.42"``, the blocks
A^(i-j) B the model gives, or ``"3.44"``, the printed sums of powers, Bhat (3.42) T with T
lower-triangular ones, :func:`printed_input_matrix`, still multiplying the input sequence as
(3.42) and (3.49) print). Euler discretisation (3.27)-(3.28), |beta| <= beta_max.

Prediction models:

- LTI: Euler model at the trim point (u0, 0, 0, 0, 0, 0; beta = 0) (3.21)-(3.23); its
  prediction matrices (3.42), Hessian part and eigenvalues are computed once, so per step only
  R(k) and the initial state change.
- LTV (algorithm of section 3.2.3): the previous optimal plan shifted by one with 0 appended
  (3.35; the thesis's choice, rather than repeating the last move), the nonlinear Euler model
  rolled out along it from the current estimate (3.36), Euler Jacobians along that trajectory
  with the affine Taylor term (3.28). At k = 0 the "previous plan" is all zeros.
- LTV-LTI: Euler Jacobians with affine term at (x_hat_k, beta_{k-1}) (beta_{-1} = 0), held
  over the horizon.

The condensed QP (3.42)-(3.48) of LTV and LTV-LTI comes whole (H, g, constant) from the
compiled model ``studies/auv/model_casadi.py`` (``ltv_qp`` / ``held_qp``: rollout and affine
models by CasADi, condensed by the backward recursion of the C kernel ``control/_condense.c``,
or all by CasADi where that kernel is not built; the numpy :func:`ltv_along_plan`,
:func:`affine_at` and :func:`empc_cli.control.condensed.condense` are its test oracle), that
of LTI from the
precomputed LTI data; it is solved by the ``qp_solver``: DAQP (the default) through one
:class:`empc_cli.control.qp.DaqpBoxQP` per controller (the input box set once), Clarabel
through :func:`empc_cli.control.qp.solve_box_qp`.

Per-step ``info`` (recorded by the closed loop under ``controller/``):

- ``status``: 0 = the optimal QP solution was applied; 5 = fallback: the QP solve was not
  optimal and the shifted previous plan (3.35) was applied instead (its first move; that plan
  is then the "previous plan" of the next step). ``qp_status``: the solver's
  :class:`~empc_cli.control.status.Status` (0 optimal, 1 inaccurate, 2 infeasible, 3 solver
  error, 4 non-finite data or solution). The applied input is always finite and in bounds.
- The solver (DAQP) starts from the previous step's optimal active bounds shifted by one, as
  the plan (3.35) (``DaqpBoxQP``'s warm start: same optimum, fewer iterations).
- ``cost``: (3.30) of the applied plan under this step's QP, constant included (the optimal
  cost unless status is 5); ``weight_R``: R(k); ``iterations``: solver iterations.
- Times (s, ``time.perf_counter``): ``linearise_time_s`` (for LTV and LTV-LTI: rollout,
  Jacobians and the whole condensed QP (3.42)-(3.48), H, g and the constant, by the compiled
  model of ``studies/auv/model_casadi.py``; 0 for LTI), ``assemble_time_s`` (the
  rest: the QP object from that call's output; for LTI the QP from its precomputed data),
  ``solve_time_s`` (the solver call), ``step_time_s`` (the whole ``control`` call).

The condition number of H (3.43), a diagnostic the control does not need, is not computed
in the step: the controller keeps each step's H (LTV, LTV-LTI) or R(k) (LTI) and
:meth:`AuvMpc.hessian_conditions` gives cond(H) of every step after the loop, in one batch
(``condensed.cond_hessians``: the C kernel's two extreme eigenvalues, or a batched
``eigvalsh``; NaN where H is not finite, inf where it is not positive definite). The run
records it as ``controller/cond_hessian`` with the batch's time
spread over the steps as ``controller/cond_time_s`` (studies/auv/run.py).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.control.condensed import (
    CondensedQP,
    Prediction,
    cond_hessians,
    condensed_from_flat,
    lti_sequence,
    prediction_matrices,
    weight_root,
)
from empc_cli.control.qp import DaqpBoxQP, QPResult, solve_box_qp
from empc_cli.control.status import Status, StepResult

from . import CONTROLLERS, NONLINEAR_CONTROLLER
from . import model as auv

Array = NDArray[np.float64]

QP_SOLVERS = ("daqp", "clarabel")
TERMINAL_WEIGHTS = ("Q", "dare")  # readings of S (docs/deviations.md, chapter 3)
INPUT_MATRICES = ("3.42", "3.44")  # readings of Bhat (docs/deviations.md, chapter 3)
N_PRED = auv.N_STATES - 1  # prediction state [w, q, theta, kappa, x_f]


@dataclass(frozen=True)
class MpcSettings:
    """The [mpc] table of experiments/auv.toml."""

    controller: str  # C1..C6
    horizon: int  # Np
    sample_time_s: float  # delta
    beta_max_rad: float  # |beta| <= beta_max
    kappa_weight: float  # weight on y^2 = kappa^2 in (3.29)
    theta_weight: float  # Q_c in (3.29)
    input_weight: float  # R_c: constant R (C1, C3, C5) and the R of the DARE for S
    weight_a: float  # a of (3.34)
    weight_b: float  # b of (3.34)
    qp_solver: str  # "daqp" or "clarabel"
    terminal_weight: str  # S: "Q" (the last block of Qhat (3.45)) or "dare"
    input_matrix: str  # Bhat: "3.42" (the model's A^(i-j) B) or "3.44" (as printed)

    def __post_init__(self) -> None:
        if self.controller not in (*CONTROLLERS, NONLINEAR_CONTROLLER):
            choices = ", ".join((*CONTROLLERS, NONLINEAR_CONTROLLER))
            raise ValueError(f"[mpc].controller must be one of {choices}, got {self.controller!r}")
        for name, choices in (
            ("qp_solver", QP_SOLVERS),
            ("terminal_weight", TERMINAL_WEIGHTS),
            ("input_matrix", INPUT_MATRICES),
        ):
            if getattr(self, name) not in choices:
                raise ValueError(
                    f"[mpc].{name} must be one of {choices}, got {getattr(self, name)!r}"
                )
        if self.horizon < 1:
            raise ValueError(f"[mpc].horizon must be at least 1, got {self.horizon}")
        for name in ("sample_time_s", "beta_max_rad", "input_weight", "weight_b"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"[mpc].{name} must be positive, got {getattr(self, name)}")
        for name in ("kappa_weight", "theta_weight", "weight_a"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"[mpc].{name} must be non-negative, got {getattr(self, name)}")

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> MpcSettings:
        """Read the [mpc] table; ValueError naming the key when one is missing or bad."""
        table = spec.get("mpc")
        if not isinstance(table, Mapping):
            raise ValueError("missing table [mpc]")
        names = cls.__dataclass_fields__
        unknown = sorted(set(table) - set(names))
        if unknown:
            raise ValueError(f"unknown key [mpc].{unknown[0]}")
        values: dict[str, Any] = {}
        for name, fld in names.items():
            if name not in table:
                raise ValueError(f"missing key [mpc].{name}")
            value = table[name]
            kind = {"int": int, "float": float, "str": str}[str(fld.type)]
            ok = isinstance(value, str) if kind is str else _is_number(value, kind is int)
            if not ok:
                raise ValueError(f"[mpc].{name} must be a {fld.type}, got {value!r}")
            values[name] = kind(value)
        return cls(**values)

    @property
    def model(self) -> str:
        """Prediction model: "lti", "ltv", "ltv-lti" or "nonlinear" (C7)."""
        if self.controller == NONLINEAR_CONTROLLER:
            return "nonlinear"
        return CONTROLLERS[self.controller][0]

    @property
    def state_dependent(self) -> bool:
        """True for the state-dependent input weight (3.34) (C2, C4, C6); C7 uses R_c."""
        if self.controller == NONLINEAR_CONTROLLER:
            return False
        return CONTROLLERS[self.controller][1] == "state"


def _is_number(value: object, integer: bool) -> bool:
    if isinstance(value, bool):
        return False
    if integer:
        return isinstance(value, int)
    return isinstance(value, int | float) and bool(np.isfinite(value))


def stage_weight(s: MpcSettings) -> Array:
    """Q of (3.30) on [w, q, theta, kappa, x_f]: (3.29) as diag(0, 0, Q_c, 1, 0)."""
    return np.diag([0.0, 0.0, s.theta_weight, s.kappa_weight, 0.0])


@dataclass(frozen=True)
class AffineModel:
    """Euler prediction model z+ = A_i z + B_i beta + c_i, i = 0..Np-1 (3.28), on 5 states."""

    A: Array  # (Np, 5, 5)
    B: Array  # (Np, 5, 1)
    c: Array  # (Np, 5)


def _reduce(a_d: Array, b_d: Array, c_d: Array, surge: Array) -> AffineModel:
    """Drop the held surge from the 6-state affine Euler model: its column joins c."""
    c = c_d[..., 1:] + a_d[..., 1:, auv.U] * surge[..., None]
    return AffineModel(a_d[..., 1:, 1:], b_d[..., 1:, None], c)


def ltv_along_plan(
    x_hat: ArrayLike, plan: ArrayLike, p: auv.AuvParams, dt: float
) -> tuple[AffineModel, Array]:
    """LTV model of section 3.2.3: Euler rollout (3.36) of ``plan`` from ``x_hat``, Jacobians
    (3.28) with the affine term along it. Returns the model and the rollout (Np + 1, 6)."""
    plan = np.asarray(plan, dtype=float)
    rollout = np.empty((plan.size + 1, auv.N_STATES))
    rollout[0] = x_hat
    for i, beta in enumerate(plan):
        rollout[i + 1] = auv.euler_step(rollout[i], beta, dt, p)
    a_d, b_d, c_d = auv.euler_jacobians(rollout[:-1], plan, dt, p)
    return _reduce(a_d, b_d, c_d, rollout[:-1, auv.U]), rollout


def affine_at(x: ArrayLike, beta: float, p: auv.AuvParams, dt: float, horizon: int) -> AffineModel:
    """Euler model (3.28) with affine term at one point (x, beta), held over the horizon."""
    x = np.asarray(x, dtype=float)
    one = _reduce(*auv.euler_jacobians(x, np.asarray(beta), dt, p), x[auv.U])
    A, B = lti_sequence(one.A, one.B, horizon)
    return AffineModel(A, B, np.broadcast_to(one.c, (horizon, N_PRED)))


def terminal_weight(p: auv.AuvParams, s: MpcSettings) -> Array:
    """S of (3.30): Q, the last block of Qhat (3.45) (``terminal_weight = "Q"``); or
    (``"dare"``) the DARE of the trim Euler model over (w, q, theta, kappa) with Q and
    R = R_c, x_f block 0."""
    if s.terminal_weight == "Q":
        return stage_weight(s)
    from scipy.linalg import solve_discrete_are  # ~0.15 s to import: only for this reading

    x_trim, beta_trim = auv.trim(p)
    lti = affine_at(x_trim, beta_trim, p, s.sample_time_s, 1)
    sub = slice(0, N_PRED - 1)  # w, q, theta, kappa
    A4, B4 = lti.A[0, sub, sub], lti.B[0, sub]
    S = np.zeros((N_PRED, N_PRED))
    S[sub, sub] = solve_discrete_are(A4, B4, stage_weight(s)[sub, sub], [[s.input_weight]])
    return S


def increments(horizon: int) -> Array:
    """T (Np, Np), ones on and below the diagonal: Bhat (3.44) = Bhat (3.42) T, block (i, j)
    = sum_{l=0}^{i-j} A^l B for LTI (sum over the blocks (i, j..i) of (3.42) for LTV)."""
    return np.tril(np.ones((horizon, horizon)))


def printed_input_matrix(flat: Array, R: float, horizon: int) -> Array:
    """[vec H; g; const] of the condensed QP with Bhat (3.44) = Bhat (3.42) T in place of
    Bhat (3.42), from that of (3.42) condensed with R = 0 (``flat``, H = 2 Gamma' Qhat
    Gamma): H = T' H T + 2 R I (3.43) (symmetrised), g = T' g (3.47); the decision variable
    stays the input sequence (3.42), (3.49), and the constant is unchanged (a fresh array)."""
    n = horizon * horizon
    H0 = flat[:n].reshape(horizon, horizon)
    TH = np.cumsum(H0[::-1], axis=0)[::-1]  # T' H0: row i = sum of rows i..Np-1
    H = np.cumsum(TH[:, ::-1], axis=1)[:, ::-1]  # (T' H0) T
    H = 0.5 * (H + H.T)
    H.flat[:: horizon + 1] += 2.0 * R
    out = np.empty_like(flat)
    out[:n] = H.ravel()
    out[n : n + horizon] = np.cumsum(flat[n : n + horizon][::-1])[::-1]  # T' g
    out[n + horizon :] = flat[n + horizon :]
    return out


def conditions_of(hessians: list[Array], steps: np.ndarray | None) -> Array:
    """``cond_hessians`` of the list (no stack is formed), or of the matrices where the mask
    ``steps`` is True (NaN at the others: each matrix's value is computed on its own, so the
    chosen ones are the same numbers)."""
    if steps is None:
        return cond_hessians(hessians)
    out = np.full(len(hessians), np.nan)
    chosen = np.flatnonzero(steps)
    out[chosen] = cond_hessians([hessians[i] for i in chosen])
    return out


def shifted(values: np.ndarray) -> np.ndarray:
    """``values`` shifted by one with 0 appended, as the plan (3.35) (np.append's result,
    without its overhead): the warm start of the next step (plan, or DAQP's active bounds)."""
    out = np.empty_like(values)
    out[:-1], out[-1] = values[1:], 0
    return out


class _LtiData:
    """Everything of the LTI condensed QP that does not change between steps: the weighted
    rows ``L' [Gamma | Phi | w]`` (W_i = L_i L_i', ``weight_root``), so that the cost is
    |L' (e + Gamma U)|^2 + z0' Q z0 with e = Phi z0 + w, and the Hessian part
    2 Gamma' Qhat Gamma (3.43)."""

    def __init__(self, model: AffineModel, Q: Array, S: Array, s: MpcSettings) -> None:
        from scipy.linalg import block_diag  # ~0.15 s to import: the LTI controllers only

        Np = s.horizon
        self.prediction: Prediction = prediction_matrices(model.A, model.B, model.c)
        if s.input_matrix == "3.44":  # Bhat (3.44) = Bhat (3.42) T
            pred = self.prediction
            self.prediction = Prediction(pred.Phi, pred.Gamma @ increments(Np), pred.w)
        roots = block_diag(*([weight_root(Q)] * (Np - 1)), weight_root(S))
        self.rows_U = roots @ self.prediction.Gamma
        self.rows_x0 = roots @ self.prediction.Phi
        self.rows_w = roots @ self.prediction.w
        H0 = self.rows_U.T @ self.rows_U
        self.H0 = H0 + H0.T  # 2 Gamma' Qhat Gamma of (3.43), exactly symmetric
        eig = np.linalg.eigvalsh(self.H0)
        self.eig_min, self.eig_max = float(eig[0]), float(eig[-1])
        self.Q = Q
        self.lb = np.full(Np, -s.beta_max_rad)
        self.ub = np.full(Np, s.beta_max_rad)
        self._R, self._H = float("nan"), self.H0  # the last H and its R

    def qp(self, z0: Array, R: float) -> CondensedQP:
        """The condensed QP of ``condense`` for initial state ``z0`` and weight R (H is
        formed again only when R changed: C1's is the same array at every step)."""
        rows_e = self.rows_x0 @ z0 + self.rows_w  # L' e, e = Phi z0 + w
        if R != self._R:
            self._H = self.H0.copy()
            self._H.flat[:: self.lb.size + 1] += 2.0 * R  # + 2 R I
            self._R = R
        H = self._H
        g = 2.0 * (self.rows_U.T @ rows_e)
        const = float(rows_e @ rows_e + z0 @ self.Q @ z0)
        return CondensedQP(H, g, const, self.lb, self.ub, z0, self.prediction)

    def cond(self, R: float) -> float:
        """cond(H0 + 2 R I) from the eigenvalues of H0 (3.43)."""
        return (self.eig_max + 2.0 * R) / (self.eig_min + 2.0 * R)


class AuvMpc:
    """MPC C1-C6 (section 3.3); ``control(x_hat, k)`` gives the rudder angle and step info.

    ``x_hat`` is the 6-state estimate [u, w, q, theta, kappa, x_f]; see the module docstring
    for the models, the fallback and the recorded ``info``.
    """

    def __init__(self, p: auv.AuvParams, s: MpcSettings) -> None:
        self.p, self.s = p, s
        self.Q = stage_weight(s)
        self.S = terminal_weight(p, s)
        x_trim, beta_trim = auv.trim(p)
        self._lti = (
            _LtiData(affine_at(x_trim, beta_trim, p, s.sample_time_s, s.horizon), self.Q, self.S, s)
            if s.model == "lti"
            else None
        )
        self.plan = np.zeros(s.horizon)  # previous optimal (or fallback) plan
        self.lb = np.full(s.horizon, -s.beta_max_rad)
        self.ub = np.full(s.horizon, s.beta_max_rad)
        self._weights: list[float] = []  # R(k) of every step (LTI: cond(H) from it)
        self._hessians: list[Array] = []  # H of every step (LTV, LTV-LTI), views, no copies
        self._active: np.ndarray | None = None  # optimal active bounds of the previous QP
        self._daqp = DaqpBoxQP(self.lb, self.ub) if s.qp_solver == "daqp" else None
        from . import functions

        # Compiled condensed QP (studies/auv/model_casadi.py: CasADi models + the C kernel,
        # or all CasADi; functions.condensed_qp: no CasADi where the models are indexed) for
        # LTV, LTV-LTI; the numpy ltv_along_plan / affine_at + condense are its test oracle.
        self._compiled = None
        weights = tuple(tuple(map(tuple, W)) for W in (self.Q, self.S))
        if s.model in ("ltv", "ltv-lti"):
            self._compiled = functions.condensed_qp(s.model, p, s.sample_time_s, s.horizon, weights)

    def input_weight(self, kappa_hat: float) -> float:
        """R(k): R_c, or a kappa_hat_k^2 + b (3.34)."""
        if self.s.state_dependent:
            return self.s.weight_a * kappa_hat * kappa_hat + self.s.weight_b
        return self.s.input_weight

    def prediction_model(self, x_hat: Array, plan: Array) -> AffineModel:
        """LTV or LTV-LTI prediction model for this step (numpy; with ``condense`` the oracle
        of :meth:`condensed_qp`)."""
        if self.s.model == "ltv":
            return ltv_along_plan(x_hat, plan, self.p, self.s.sample_time_s)[0]
        return affine_at(x_hat, self.plan[0], self.p, self.s.sample_time_s, self.s.horizon)

    def compiled_qp(self, x_hat: Array, R: float) -> Array:
        """[vec H; g; const] of this step's condensed QP by the compiled model
        (``model_casadi.ltv_qp`` / ``held_qp``): LTV along the shifted plan (3.35), or
        LTV-LTI at (x_hat, beta_{k-1})."""
        assert self._compiled is not None, "the LTI QP is precomputed"
        point = shifted(self.plan) if self.s.model == "ltv" else self.plan[0]  # (3.35)
        if self.s.input_matrix == "3.44":
            return printed_input_matrix(self._compiled(x_hat, point, 0.0), R, self.s.horizon)
        return self._compiled(x_hat, point, R)

    def condensed_qp(self, x_hat: Array, R: float, flat: Array | None = None) -> CondensedQP:
        """The condensed QP (3.42)-(3.48) of this step for LTV or LTV-LTI, from
        :meth:`compiled_qp` (``condense`` of :meth:`prediction_model` is its oracle)."""
        flat = self.compiled_qp(x_hat, R) if flat is None else flat
        return condensed_from_flat(flat, self.lb, self.ub, x_hat[1:])

    def solve_qp(self, qp: CondensedQP, active: np.ndarray | None) -> QPResult:
        """The configured solver on ``qp`` (DAQP: one :class:`DaqpBoxQP` for the run, warm
        started from ``active``; Clarabel: ``solve_box_qp``)."""
        if self._daqp is not None:
            return self._daqp.solve(qp.H, qp.g, active)
        return solve_box_qp(qp.H, qp.g, qp.lb, qp.ub, method=self.s.qp_solver)

    def hessian_conditions(self, steps: np.ndarray | None = None) -> Array:
        """cond(H) (3.40) of the QP of every ``control`` call so far, in call order; with
        ``steps`` (a mask over the calls) those calls' only, NaN at the others."""
        if self._lti is not None:  # from R alone: every call's (a few us)
            values = np.array([self._lti.cond(R) for R in self._weights])
            return values if steps is None else np.where(steps, values, np.nan)
        return conditions_of(self._hessians, steps)

    def control(self, x_hat: ArrayLike, k: int) -> tuple[Array, dict[str, float | int]]:
        """Rudder angle beta_k (1,) and the step's ``info``; never raises on solver failure."""
        t0 = time.perf_counter()
        x_hat = np.asarray(x_hat, dtype=float)
        R = self.input_weight(float(x_hat[auv.KAPPA]))
        t1 = time.perf_counter()
        if self._lti is not None:
            t2 = t1
            qp = self._lti.qp(x_hat[1:], R)
            self._weights.append(R)
        else:
            flat = self.compiled_qp(x_hat, R)
            t2 = time.perf_counter()
            qp = self.condensed_qp(x_hat, R, flat)
            self._hessians.append(qp.H)
        t3 = time.perf_counter()
        warm = None if self._active is None else shifted(self._active)  # as (3.35)
        result = self.solve_qp(qp, warm)
        self._active = result.active
        if result.ok:  # the solver's objective of its u is qp.cost(u) without the constant
            self.plan, status, cost = result.u, Status.OPTIMAL, result.obj + qp.const
        else:  # shifted previous plan applied (see module docstring)
            self.plan, status = shifted(self.plan), Status.FALLBACK  # (3.35)
            cost = qp.cost(self.plan)
        outcome = StepResult(self.plan[:1].copy(), status, cost, result.solve_time_s)
        info = outcome.record(
            qp_status=int(result.status),
            weight_R=R,
            iterations=result.iterations,
            linearise_time_s=t2 - t1,
            assemble_time_s=t3 - t2,
        )
        info["step_time_s"] = time.perf_counter() - t0
        return outcome.u, info

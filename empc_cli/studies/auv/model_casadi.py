"""The AUV model (3.1)-(3.19) as CasADi SX functions, built once per process and parameter set.

The expressions come from the numpy model itself: :func:`empc_cli.studies.auv.model._fin`,
``_rate_terms`` and ``_position_terms`` are elementwise and are called here on CasADi SX
symbols, so there is one implementation of each equation. The Jacobians are CasADi's
algorithmic derivatives of that expression; the analytic Jacobians of ``models.auv`` stay as
the test oracle (tests/test_auv_casadi.py: agreement to 1e-12). SX functions are evaluated by
CasADi's virtual machine: no C compiler is needed. Why CasADi and not numba or numpy:
docs/performance.md.

Functions (inputs and outputs are flat float arrays; each call is one C++ evaluation):

- :func:`plant_step`: the RK4 plant step with the earth-fixed pose (``rk4_step_with_position``).
- :func:`euler_affine`: Euler step (3.27) and its affine model (3.28) at one point, reduced to
  the prediction state z = x[1:] with the surge held (its column goes into the affine term).
- :func:`ltv_weighted_rows`: the LTV model of section 3.2.3 along a whole plan in one call
  (Euler rollout (3.36), the reduced affine models at every point of it), condensed into
  the weighted rows [L_i' Gamma_i | L_i' e_i] of the cost (3.43), with Gamma of (3.42),
  e = Phi z0 + w and W_i = L_i L_i' (Q, or S for the last block; ``control.condensed.
  weight_root``): only the rows the cost weights (2 per stage, 4 at the end, instead of 5)
  and no Phi, so ``control.condensed.condense_rows`` needs one 62 x 31 Gram product
  (its oracle: ``condense`` of the numpy prediction model, tests/test_auv_casadi.py).
- :func:`held_weighted_rows`: the same for the LTV-LTI model (one point, held).
- :func:`rollout_cost`: the C7 cost J(U) of ``control.auv_nmpc.nonlinear_cost``.
- :func:`ekf_update`, :func:`ekf_predict`: the AUV EKF's two steps (``runs.auv.AuvEkf``), the
  equations of ``estimation.ekf`` (``update_equations``, ``predicted_covariance``) on SX.
"""

from __future__ import annotations

import functools
import warnings

import casadi as ca
import numpy as np

from empc_cli.estimation.ekf import predicted_covariance, update_equations
from empc_cli.studies.auv import model as auv

Array = np.ndarray

with warnings.catch_warnings():  # numpy ufuncs on SX scalars: CasADi's own sin, sqrt, ...
    warnings.simplefilter("ignore", FutureWarning)
    try:
        ca.GlobalOptions.setNumpyMode(-1)  # legacy dispatch, silently (casadi >= 3.8)
    except AttributeError:
        pass

N = auv.N_STATES
NZ = N - 1  # prediction state [w, q, theta, kappa, x_f]


def rates_sx(x: ca.SX, beta: ca.SX, xi: ca.SX | float, p: auv.AuvParams) -> ca.SX:
    """f(x, beta, xi) of (3.19a) as an SX column, from the numpy model's expressions."""
    u, w, q, theta, _, x_f = (x[i] for i in range(N))
    fin = auv._fin(u, w, beta, p)
    return ca.vertcat(*auv._rate_terms(u, w, q, theta, x_f, xi, fin, p))


def _euler_affine_sx(x: ca.SX, beta: ca.SX, dt: float, p: auv.AuvParams) -> tuple[ca.SX, ...]:
    """Euler step (3.27) and the reduced affine model (3.28): x+, A (5, 5), B (5,), c (5,)."""
    x_next = x + dt * rates_sx(x, beta, 0.0, p)
    a_d = ca.jacobian(x_next, x)
    b_d = ca.jacobian(x_next, beta)
    c_d = x_next - ca.mtimes(a_d, x) - b_d * beta
    c = c_d[1:] + a_d[1:, auv.U] * x[auv.U]  # held surge joins the affine term
    return x_next, a_d[1:, 1:], b_d[1:], c


@functools.cache
def plant_step(p: auv.AuvParams, dt: float, substeps: int) -> ca.Function:
    """(x (6), pose (3), beta, xi) -> [x+; pose+] (9,): RK4 as ``auv.rk4_step_with_position``."""
    x, pose = ca.SX.sym("x", N), ca.SX.sym("pose", 3)
    beta, xi = ca.SX.sym("beta"), ca.SX.sym("xi")

    def rates(augmented: ca.SX) -> ca.SX:
        state = augmented[:N]
        position = auv._position_terms(state[0], state[1], state[2], augmented[N + 2])
        return ca.vertcat(rates_sx(state, beta, xi, p), *position)

    augmented = auv._rk4(rates, ca.vertcat(x, pose), dt, substeps)
    return ca.Function("auv_plant_step", [x, pose, beta, xi], [augmented])


@functools.cache
def euler_affine(p: auv.AuvParams, dt: float) -> ca.Function:
    """(x (6), beta) -> [x+ (6); vec A (25, column-major); B (5); c (5)] (41,)."""
    x, beta = ca.SX.sym("x", N), ca.SX.sym("beta")
    x_next, a, b, c = _euler_affine_sx(x, beta, dt, p)
    out = ca.densify(ca.vertcat(x_next, ca.vec(a), b, c))
    return ca.Function("auv_euler_affine", [x, beta], [out])


def split_affine(out: Array | ca.SX) -> tuple:
    """x+ (6), A (5, 5), B (5,), c (5,) from an output of :func:`euler_affine`."""
    a = out[N : N + NZ * NZ]
    a = ca.reshape(a, NZ, NZ) if isinstance(out, ca.SX) else a.reshape(NZ, NZ).T
    return out[:N], a, out[N + NZ * NZ : N + NZ * NZ + NZ], out[N + NZ * NZ + NZ :]


def _weighted_rows_sx(
    models: list[tuple[ca.SX, ca.SX, ca.SX]], z0: ca.SX, roots: tuple[tuple, tuple]
) -> ca.SX:
    """[L_i' Gamma_i | L_i' e_i], i = 0..Np-1, with Gamma_i the row block i of Gamma (3.42),
    e_i = row block i of Phi z0 + w (the prediction under U = 0), L_i' the weight root of
    ``roots`` (stage, terminal): Gamma_i = A_i Gamma_(i-1) + [0 | B_i in column i | 0],
    e_i = A_i e_(i-1) + c_i, e_(-1) = z0."""
    horizon = len(models)
    stage, terminal = (ca.DM(np.asarray(root, dtype=float)) for root in roots)
    rows: list[ca.SX] = []
    gamma, e = None, z0
    for i, (a, b, c) in enumerate(models):
        injection = ca.horzcat(ca.SX(NZ, i), b, ca.SX(NZ, horizon - i - 1))
        gamma = injection if gamma is None else ca.mtimes(a, gamma) + injection
        e = ca.mtimes(a, e) + c
        root = terminal if i == horizon - 1 else stage
        rows.append(ca.mtimes(root, ca.horzcat(gamma, e)))
    return ca.vertcat(*rows)


def _row_major(matrix: ca.SX) -> ca.SX:
    return ca.densify(ca.vec(matrix.T))


@functools.cache
def ltv_weighted_rows(
    p: auv.AuvParams, dt: float, horizon: int, roots: tuple[tuple, tuple]
) -> ca.Function:
    """LTV model along a plan: (x0 (6), plan (Np)) -> the weighted rows of
    :func:`_weighted_rows_sx` of the reduced affine models (3.28) along the Euler rollout
    (3.36), row-major ((rows, Np + 1))."""
    x0, plan = ca.SX.sym("x0", N), ca.SX.sym("plan", horizon)
    step = euler_affine(p, dt)
    x, models = x0, []
    for i in range(horizon):
        x, a, b, c = split_affine(step(x, plan[i]))
        models.append((a, b, c))
    out = _row_major(_weighted_rows_sx(models, x0[1:], roots))
    return ca.Function("auv_ltv_weighted_rows", [x0, plan], [out])


@functools.cache
def held_weighted_rows(
    p: auv.AuvParams, dt: float, horizon: int, roots: tuple[tuple, tuple]
) -> ca.Function:
    """LTV-LTI model: (x (6), beta) -> the weighted rows of
    :func:`_weighted_rows_sx` of the affine model at (x, beta) held, row-major."""
    x, beta = ca.SX.sym("x", N), ca.SX.sym("beta")
    _, a, b, c = _euler_affine_sx(x, beta, dt, p)
    # Held model: Gamma_i = [A^i B, ..., A B, B, 0, ...], so L' A^k B is computed once per k
    # and per root, not once per block.
    stage, terminal = (ca.DM(np.asarray(root, dtype=float)) for root in roots)
    responses, e, rows = [b], x[1:], []
    for _ in range(1, horizon):
        responses.append(ca.mtimes(a, responses[-1]))
    weighted = {id(root): [ca.mtimes(root, r) for r in responses] for root in (stage, terminal)}
    for i in range(horizon):
        e = ca.mtimes(a, e) + c
        root = terminal if i == horizon - 1 else stage
        blocks = weighted[id(root)][i::-1]
        zeros = ca.SX(root.size1(), horizon - i - 1)
        rows.append(ca.horzcat(*blocks, zeros, ca.mtimes(root, e)))
    out = _row_major(ca.vertcat(*rows))
    return ca.Function("auv_held_weighted_rows", [x, beta], [out])


class Evaluator:
    """A CasADi Function with one dense output, evaluated into preallocated numpy buffers
    (CasADi's buffer interface: no DM conversion, ~1 us of call overhead instead of ~10 us
    per argument). Not thread safe: one per controller or plant."""

    def __init__(self, function: ca.Function) -> None:
        self._buffer, self._evaluate = function.buffer()
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._out = np.zeros(function.nnz_out(0))
        if self._out.size != function.numel_out(0):
            raise ValueError(f"{function.name()}: output must be dense")
        for i, arg in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(arg))
        self._buffer.set_res(0, memoryview(self._out))

    def __call__(self, *args: object) -> Array:
        """The output for these inputs (a fresh array)."""
        for buffer, value in zip(self._args, args, strict=True):
            buffer[:] = value
        self._evaluate()
        return self._out.copy()


@functools.cache
def rollout_cost(
    p: auv.AuvParams, dt: float, horizon: int, Q: tuple, S: tuple, R: float
) -> ca.Function:
    """(x0 (6), plan (Np)) -> J(U) of ``control.auv_nmpc.nonlinear_cost`` (Q, S as nested
    tuples, so the function can be cached)."""
    x0, plan = ca.SX.sym("x0", N), ca.SX.sym("plan", horizon)
    Qm, Sm = ca.DM(np.asarray(Q)), ca.DM(np.asarray(S))
    step = ca.Function("auv_euler", [x0, plan[0]], [x0 + dt * rates_sx(x0, plan[0], 0.0, p)])
    z = x0[1:]
    total = ca.bilin(Qm, z, z) + R * ca.dot(plan, plan)
    x = x0
    for i in range(horizon):
        x = step(x, plan[i])
        z = x[1:]
        total += ca.bilin(Sm if i == horizon - 1 else Qm, z, z)
    return ca.Function("auv_rollout_cost", [x0, plan], [total])


@functools.cache
def ekf_update(measurement_row: tuple, measurement_var: float) -> ca.Function:
    """(z (5), vec P (25, column-major), y) -> [z+ (5); vec P+ (25); K (5)]: the update
    (5.23)-(5.26) of the AUV EKF, y = C z + v, C = ``measurement_row``, Var v =
    ``measurement_var``."""
    z, P_vec, y = ca.SX.sym("z", NZ), ca.SX.sym("P", NZ * NZ), ca.SX.sym("y")
    P = ca.reshape(P_vec, NZ, NZ)  # column-major
    C = ca.DM(np.asarray(measurement_row, dtype=float)[None, :])
    z_new, P_new, K = update_equations(
        z, P, y - ca.mtimes(C, z), C, ca.DM.eye(1), ca.DM([[measurement_var]]), ca.DM.eye(NZ)
    )
    out = ca.densify(ca.vertcat(z_new, ca.vec(P_new), K))
    return ca.Function("auv_ekf_update", [z, P_vec, y], [out])


@functools.cache
def ekf_predict(p: auv.AuvParams, dt: float, process_var: tuple) -> ca.Function:
    """(z (5), vec P (25), beta) -> [z+ (5); vec P+ (25)]: the prediction (5.20)-(5.22) of the
    AUV EKF, z+ = Euler step (3.27) of [u0, z] with the surge held, A its Jacobian in z
    (:func:`euler_affine`), G = I, Q_w = diag(``process_var``)."""
    z, P_vec, beta = ca.SX.sym("z", NZ), ca.SX.sym("P", NZ * NZ), ca.SX.sym("beta")
    P = ca.reshape(P_vec, NZ, NZ)  # column-major
    x = ca.vertcat(p.surge_speed_m_s, z)
    x_next, a, _, _ = split_affine(euler_affine(p, dt)(x, beta))
    P_next = predicted_covariance(a, P, ca.DM.eye(NZ), ca.DM(np.diag(process_var)))
    out = ca.densify(ca.vertcat(x_next[1:], ca.vec(P_next)))
    return ca.Function("auv_ekf_predict", [z, P_vec, beta], [out])

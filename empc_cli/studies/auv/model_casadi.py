"""The AUV model (3.1)-(3.19) as CasADi SX functions, built once per process and parameter set.

The expressions come from the numpy model itself: :func:`empc_cli.studies.auv.model._fin`,
``_rate_terms`` and ``_position_terms`` are elementwise and are called here on CasADi SX
symbols, so there is one implementation of each equation. The Jacobians are CasADi's
algorithmic derivatives of that expression; the analytic Jacobians of ``models.auv`` stay as
the test oracle (tests/test_auv_casadi.py: agreement to 1e-12). SX functions are evaluated by
CasADi's virtual machine, or as their compiled C where `empc warm` built it (:func:`native_of`,
bitwise the same values): no C compiler is needed at run time. Why CasADi and not numba or numpy:
docs/performance.md.

Functions (inputs and outputs are flat float arrays; each call is one C++ evaluation):

- :func:`plant_step`: the RK4 plant step with the earth-fixed pose (``rk4_step_with_position``).
- :func:`euler_affine`: Euler step (3.27) and its affine model (3.28) at one point, reduced to
  the prediction state z = x[1:] with the surge held (the Taylor model in z alone: the surge
  column of (3.28) times u is part of the affine term).
- :func:`ltv_condensed_qp`: the LTV model of section 3.2.3 along a whole plan and its
  condensed QP in one call: the Euler rollout (3.36), the reduced affine models at every
  point of it, and H, g and the constant of (3.43)-(3.48) by a backward recursion over the
  horizon (:func:`_condensed_sx`: no Gamma (3.42) is formed, H comes out whole, R included,
  exactly symmetric); its oracle is ``condense`` of the numpy prediction model
  (tests/test_auv_casadi.py).
- :func:`held_condensed_qp`: the same for the LTV-LTI model (one point, held).
- :func:`ltv_qp`, :func:`held_qp`: the evaluators C3-C7 use. With the C extension
  ``control._condense`` built: :func:`affine_models` (the rollout and the models only, no
  condensing: 6,363 VM instructions against 16,934) and the C kernel
  ``condensed.condense_backward`` (the same recursion; :data:`QP_KERNEL` says which
  ran); without it, the two all-CasADi
  functions above (also the kernel's cross-check in tests/test_auv_casadi.py).
- :func:`rollout_cost`: the C7 cost J(U) of ``control.auv_nmpc.nonlinear_cost`` (the line
  search's trial points); :func:`affine_models_cost`: the models of :func:`affine_models` and
  J(U) in one call, and :class:`IterateQp`: J(U) and the condensed QP at an SQP iterate from
  it (C7: the line search's full step t = 1 is evaluated by it, so an accepted full step has
  its next QP's models already).
- :func:`ekf_update`, :func:`ekf_predict`: the AUV EKF's two steps (``runs.auv.AuvEkf``), the
  equations of ``estimation.ekf`` (``update_equations``, ``predicted_covariance``) on SX.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
import sysconfig
import tempfile
import warnings
from collections.abc import Callable, Hashable
from pathlib import Path

import casadi as ca
import numpy as np

from empc_cli.control import condensed
from empc_cli.core.files import atomic_write
from empc_cli.errors import EmpcError
from empc_cli.estimation.ekf import predicted_covariance, update_equations

from . import model as auv
from . import native as light  # (this module's native() is the VM's function compiled)
from .native import Evaluator, KernelQp  # noqa: F401  (re-exported: the functions' users)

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
    """Euler step (3.27) and the reduced affine model (3.28): x+, A (5, 5), B (5,), c (5,).

    The surge is held, so the reduced model is the Taylor model in z = x[1:] alone:
    c = z+ - A z - B beta (equal to (3.28)'s c_d with the surge column of the Jacobian
    times u folded in; no derivative in u is formed)."""
    x_next = x + dt * rates_sx(x, beta, 0.0, p)
    z, z_next = x[1:], x_next[1:]
    a = ca.jacobian(z_next, z)
    b = ca.jacobian(z_next, beta)
    return x_next, a, b, z_next - ca.mtimes(a, z) - b * beta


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
    # cse: repeated subexpressions of the Jacobian evaluated once (the same values; 295
    # instead of 310 VM instructions, inlined 30 times in ltv_condensed_qp)
    return ca.Function("auv_euler_affine", [x, beta], [out], {"cse": True})


def split_affine(out: Array | ca.SX) -> tuple:
    """x+ (6), A (5, 5), B (5,), c (5,) from an output of :func:`euler_affine`."""
    a = out[N : N + NZ * NZ]
    a = ca.reshape(a, NZ, NZ) if isinstance(out, ca.SX) else a.reshape(NZ, NZ).T
    return out[:N], a, out[N + NZ * NZ : N + NZ * NZ + NZ], out[N + NZ * NZ + NZ :]


def _congruence(a: ca.SX, M: ca.SX) -> ca.SX:
    """a' M a for a symmetric M: its upper triangle, mirrored (exactly symmetric; the lower
    triangle's operations are never evaluated, the function keeps only what its output uses)."""
    full = ca.mtimes(a.T, ca.mtimes(M, a))
    return ca.triu(full) + ca.triu(full, False).T


def _condensed_sx(
    models: list[tuple[ca.SX, ca.SX, ca.SX]],
    z0: ca.SX,
    weights: tuple[Array, Array],
    R: ca.SX,
    held: bool = False,
) -> ca.SX:
    """[vec H; g; const] of the condensed QP (3.43)-(3.48) (``control.condensed.condense``:
    zero references, one input, R the same at every step) of the affine models
    z_(i+1) = A_i z_i + B_i beta_i + c_i, i = 0..Np-1, from z_0 = ``z0``, with stage weight Q
    on z_0..z_(Np-1) and S on z_Np (``weights``), by the backward recursion (no Gamma):

        e_i = A_i e_(i-1) + c_i, e_(-1) = z0          (the prediction (3.42) under U = 0)
        M_j = W_j + A_(j+1)' M_(j+1) A_(j+1),  lambda_j = W_j e_j + A_(j+1)' lambda_(j+1)
        H_jj = 2 (B_j' M_j B_j + R),  H_jk = 2 B_j' M_j A_j ... A_(k+1) B_k = H_kj (k < j)
        g_j = 2 B_j' lambda_j,  const = z0' Q z0 + sum_j e_j' W_j e_j

    with W_j = Q (j < Np - 1), S (j = Np - 1), the weights of z_(j+1): H_jk is 2 (Gamma'
    Qhat Gamma)_jk + 2 R [j = k] with Gamma_jk = A_j ... A_(k+1) B_k of (3.42), formed without
    Gamma (O(Np^2 n^2) operations instead of O(Np^3 n)). ``held`` (one model for every step,
    LTV-LTI): H_jk = 2 B' M_j A^(j-k) B with the A^d B formed once. The zeros of A_i, B_i, Q
    and S cost nothing (constant zeros and sparse weights). H is row-major and exactly
    symmetric (each H_jk = H_kj is one expression, M_j is mirrored)."""
    horizon = len(models)
    Q, S = (ca.sparsify(ca.DM(np.asarray(W, dtype=float))) for W in weights)
    e, predictions = z0, []
    for a, _, c in models:
        e = ca.mtimes(a, e) + c
        predictions.append(e)
    if held:
        a, b, _ = models[0]
        responses = [b]  # A^d B, d = 0..Np-1
        for _ in range(1, horizon):
            responses.append(ca.mtimes(a, responses[-1]))
    H: list[list] = [[None] * horizon for _ in range(horizon)]
    g: list = [None] * horizon
    rows: list = [None] * horizon  # the rows 2 B_j' M_j
    const = ca.bilin(Q, z0, z0)
    M = lam = None
    for j in range(horizon - 1, -1, -1):
        W, (_, b, _) = (S if j == horizon - 1 else Q), models[j]
        if M is None:
            M, lam = W, ca.mtimes(2 * W, predictions[j])  # lam = 2 lambda_j
        else:
            a_next = models[j + 1][0]
            M = W + _congruence(a_next, M)
            lam = ca.mtimes(2 * W, predictions[j]) + ca.mtimes(a_next.T, lam)
        const += ca.bilin(W, predictions[j], predictions[j])
        rows[j] = ca.mtimes(2 * b.T, M)
        g[j] = ca.mtimes(b.T, lam)
        H[j][j] = ca.mtimes(rows[j], b) + 2 * R
    # Lag d = j - k >= 1 for all j at once: block-diagonal products, one CasADi call per lag
    # (the same scalar operations as one call per (j, k), a fraction of the build time).
    n = z0.numel()
    A_seq, B_seq = [model[0] for model in models], [model[1] for model in models]
    v = ca.horzcat(*rows)  # [v_0, ..., v_(Np-1)], then v_j = 2 B_j' M_j A_j ... A_(j-d+1)
    for d in range(1, horizon):
        if held:  # H_(j, j-d) = v_j A^d B
            h = ca.mtimes(v[:, d * n :], ca.diagcat(*[responses[d]] * (horizon - d)))
        else:  # v_j <- v_j A_(j-d+1), H_(j, j-d) = v_j B_(j-d), j = d..Np-1
            v = ca.mtimes(v[:, n:], ca.diagcat(*A_seq[1 : horizon - d + 1]))
            h = ca.mtimes(v, ca.diagcat(*B_seq[: horizon - d]))
        for k, entry in enumerate(ca.horzsplit(h)):
            H[k + d][k] = H[k][k + d] = entry
    return ca.densify(ca.vertcat(*(entry for row in H for entry in row), *g, const))


@functools.cache
def ltv_condensed_qp(
    p: auv.AuvParams, dt: float, horizon: int, weights: tuple[tuple, tuple]
) -> ca.Function:
    """LTV QP along a plan: (x0 (6), plan (Np), R) -> [vec H (Np^2); g (Np); const] of
    :func:`_condensed_sx` for the reduced affine models (3.28) along the Euler rollout
    (3.36) of ``plan`` from x0, z0 = x0[1:]; ``weights`` = (Q, S) as nested tuples."""
    x0, plan, R = ca.SX.sym("x0", N), ca.SX.sym("plan", horizon), ca.SX.sym("R")
    step = euler_affine(p, dt)
    x, models = x0, []
    for i in range(horizon):
        x, a, b, c = split_affine(step(x, plan[i]))
        models.append((a, b, c))
    out = _condensed_sx(models, x0[1:], weights, R)
    return ca.Function("auv_ltv_condensed_qp", [x0, plan, R], [out])


@functools.cache
def held_condensed_qp(
    p: auv.AuvParams, dt: float, horizon: int, weights: tuple[tuple, tuple]
) -> ca.Function:
    """LTV-LTI QP: (x (6), beta, R) -> [vec H; g; const] of :func:`_condensed_sx` for the
    affine model (3.28) at (x, beta) held over the horizon, z0 = x[1:]."""
    x, beta, R = ca.SX.sym("x", N), ca.SX.sym("beta"), ca.SX.sym("R")
    _, a, b, c = _euler_affine_sx(x, beta, dt, p)
    out = _condensed_sx([(a, b, c)] * horizon, x[1:], weights, R, held=True)
    return ca.Function("auv_held_condensed_qp", [x, beta, R], [out])


def _rollout_models(x0: ca.SX, plan: ca.SX, horizon: int, p: auv.AuvParams, dt: float) -> tuple:
    """The Euler rollout (3.36) of ``plan`` from x0 by :func:`euler_affine` and the reduced
    affine models (3.28) along it: the states x_1..x_Np and the models (A_i, B_i, c_i)."""
    step = euler_affine(p, dt)
    x, states, models = x0, [], []
    for i in range(horizon):
        x, a, b, c = split_affine(step(x, plan[i]))
        states.append(x)
        models.append((a, b, c))
    return states, models


def _flat_models(models: list[tuple]) -> ca.SX:
    """[A_0 ... (each row-major); B ...; c ...] of a list of affine models."""
    return ca.vertcat(
        *(ca.vec(a.T) for a, _, _ in models), *(b for _, b, _ in models), *(c for *_, c in models)
    )


def _cost_sx(x0: ca.SX, plan: ca.SX, states: list, Q: tuple, S: tuple, R: float) -> ca.SX:
    """J(U) of ``control.auv_nmpc.nonlinear_cost`` along the rollout ``states`` (x_1..x_Np),
    summed in the order of :func:`rollout_cost`."""
    Qm, Sm = ca.DM(np.asarray(Q)), ca.DM(np.asarray(S))
    z = x0[1:]
    total = ca.bilin(Qm, z, z) + R * ca.dot(plan, plan)
    for i, x in enumerate(states):
        z = x[1:]
        total += ca.bilin(Sm if i == len(states) - 1 else Qm, z, z)
    return total


@functools.cache
def affine_models(p: auv.AuvParams, dt: float, horizon: int) -> ca.Function:
    """(x0 (6), plan (Np)) -> [A_0 ... A_(Np-1) (Np 25, each row-major); B (Np 5); c (Np 5)]:
    the reduced affine models (3.28) along the Euler rollout (3.36) of ``plan`` from x0, the
    models of :func:`ltv_condensed_qp` without its condensing; ``horizon`` = 0: (x, beta) ->
    the one model (3.28) at (x, beta) (LTV-LTI)."""
    x0, plan = ca.SX.sym("x0", N), ca.SX.sym("plan", max(horizon, 1))
    if horizon == 0:
        models = [_euler_affine_sx(x0, plan[0], dt, p)[1:]]
    else:
        models = _rollout_models(x0, plan, horizon, p, dt)[1]
    return ca.Function("auv_affine_models", [x0, plan], [ca.densify(_flat_models(models))])


@functools.cache
def affine_models_cost(
    p: auv.AuvParams, dt: float, horizon: int, Q: tuple, S: tuple, R: float
) -> ca.Function:
    """(x0 (6), plan (Np)) -> [the output of :func:`affine_models`; J(U)]: C7's evaluation at
    an SQP iterate in one call, the models along the rollout and the cost
    (:func:`rollout_cost`, the same operations on the same rollout) of that rollout."""
    x0, plan = ca.SX.sym("x0", N), ca.SX.sym("plan", horizon)
    states, models = _rollout_models(x0, plan, horizon, p, dt)
    out = ca.vertcat(_flat_models(models), _cost_sx(x0, plan, states, Q, S, R))
    # cse: the cost's stage terms are the models' (the same values): 6,372 VM instructions
    # instead of 6,633 (affine_models alone: 6,363)
    return ca.Function("auv_affine_models_cost", [x0, plan], [ca.densify(out)], {"cse": True})


class IterateQp:
    """C7's evaluations at an SQP iterate U: :meth:`cost` J(U) (:func:`rollout_cost`) and
    :meth:`qp` the condensed LTV QP along the same U (:func:`ltv_condensed_qp`). With the C
    kernel, one CasADi call (:func:`affine_models_cost`) gives J(U) and the models, which
    :meth:`qp` condenses; without it, the two all-CasADi functions. Not thread safe."""

    def __init__(
        self, p: auv.AuvParams, dt: float, horizon: int, weights: tuple[tuple, tuple], R: float
    ) -> None:
        self._R = R
        if condensed.BACKWARD_KERNEL_BUILT:
            models = native_of(affine_models_cost, p, dt, horizon, *weights, R)
            self._kernel: KernelQp | None = KernelQp(models, horizon, weights)
        else:
            self._kernel = None
            self._cost = Evaluator(native_of(rollout_cost, p, dt, horizon, *weights, R))
            self._qp = Evaluator(ltv_condensed_qp(p, dt, horizon, weights))
            self._point: tuple[Array, Array] | None = None

    def cost(self, x0: Array, plan: Array) -> float:
        """J(U) at ``plan``, which becomes the point of :meth:`qp`."""
        if self._kernel is not None:
            return float(self._kernel.evaluate(x0, plan)[-1])
        self._point = (np.array(x0, dtype=float), np.array(plan, dtype=float))
        return float(self._cost.evaluate(x0, plan)[0])

    def qp(self) -> Array:
        """[vec H; g; const] along the last :meth:`cost`'s plan (a fresh array)."""
        if self._kernel is not None:
            return self._kernel.condense(self._R)
        if self._point is None:
            raise RuntimeError("IterateQp.qp before any cost")
        return self._qp(*self._point, self._R)


QP_KERNEL = (  # printed by empc bench auv
    "CasADi affine models + the C kernel control/_condense.c"
    if condensed.BACKWARD_KERNEL_BUILT
    else "all CasADi (the C kernel control/_condense.c is not built)"
)


def ltv_qp(
    p: auv.AuvParams, dt: float, horizon: int, weights: tuple[tuple, tuple]
) -> Evaluator | KernelQp:
    """The LTV QP of :func:`ltv_condensed_qp` as a callable (x0, plan, R) -> flat: by the C
    kernel where it is built (:data:`QP_KERNEL`), else by that CasADi function."""
    if condensed.BACKWARD_KERNEL_BUILT:
        return KernelQp(native_of(affine_models, p, dt, horizon), horizon, weights)
    return Evaluator(ltv_condensed_qp(p, dt, horizon, weights))


def held_qp(
    p: auv.AuvParams, dt: float, horizon: int, weights: tuple[tuple, tuple]
) -> Evaluator | KernelQp:
    """The LTV-LTI QP of :func:`held_condensed_qp` as (x, beta, R) -> flat, as :func:`ltv_qp`."""
    if condensed.BACKWARD_KERNEL_BUILT:
        return KernelQp(native_of(affine_models, p, dt, 0), horizon, weights)
    return Evaluator(held_condensed_qp(p, dt, horizon, weights))


# Compiled C of CasADi functions (every per-step function of an AUV run with the spec's
# parameters: the plant step, the EKF's update and predict, C3-C6's affine models, C7's
# two; docs/performance.md, docs/dependencies.md): CasADi's C code of a function, compiled
# once per machine by `empc warm` into this cache, named by a fingerprint of its values
# (:func:`_probe`) and the hash of the code and the flags. The same operations in the same
# order as CasADi's virtual machine, no fused multiply-add, no -ffast-math: bitwise the VM's
# values (tests/test_auv_casadi.py). Beside the libraries, ``index/`` names the library of
# each (builder, arguments, empc's sources, CasADi, numpy) seen compiled (:func:`native_of`),
# so that a run loads it without building the function or hashing its C code.
NATIVE_CACHE = light.NATIVE_CACHE
NATIVE_FLAGS = light.NATIVE_FLAGS
COMPILE_MISSING = False  # True (empc warm): compile a function missing from the cache
# id(VM function) -> (it, native) (:func:`native`); index key -> (None, native) (native_of)
_native: dict[int | str, tuple[ca.Function | None, ca.Function]] = {}
PACKAGE = light.PACKAGE  # empc_cli/


def _probe(function: ca.Function) -> str:
    """A cheap fingerprint of ``function``: its VM outputs' bits at inputs all 0.5 (one
    evaluation, ~20 us, against ~1-24 ms for its C code's hash). Equal code gives equal bits;
    other parameters (a robustness draw) almost surely other bits, so :func:`native` skips
    the code's hash when no library carries this fingerprint."""
    args = [np.full(function.nnz_in(i), 0.5) for i in range(function.n_in())]
    outputs = function.call(args)
    data = b"".join(np.asarray(ca.DM(out).nonzeros()).tobytes() for out in outputs)
    return hashlib.sha256(data).hexdigest()[:8]


def native_library(function: ca.Function) -> Path:
    """The cache file of ``function``'s compiled C (it may not exist): named by its
    :func:`_probe` and the hash of its C code, flags and CasADi version."""
    generator = ca.CodeGenerator(f"{function.name()}.c")
    generator.add(function)
    key = "\0".join((generator.dump(), *NATIVE_FLAGS, ca.__version__))
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    return NATIVE_CACHE / f"{function.name()}_{_probe(function)}_{digest}.so"


def _compile(function: ca.Function, library: Path) -> None:
    """CasADi's C code of ``function`` compiled into ``library`` and the SHA-256 of its bytes
    beside it (:func:`light.digest_path`, checked before every load), each written
    atomically (Dask workers may compile the same function at once)."""
    library.parent.mkdir(parents=True, exist_ok=True)
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        source, shared = Path(tmp) / f"{function.name()}.c", Path(tmp) / library.name
        generator = ca.CodeGenerator(source.name)
        generator.add(function)
        source.write_text(generator.dump())
        command = [compiler, *NATIVE_FLAGS, str(source), "-o", str(shared)]
        subprocess.run(command, check=True, capture_output=True)
        digest = Path(tmp) / "sha256"
        digest.write_text(hashlib.sha256(shared.read_bytes()).hexdigest())
        os.replace(digest, light.digest_path(library))
        os.replace(shared, library)


def _load(function: ca.Function) -> tuple[ca.Function, Path | None]:
    """``function`` as compiled C and its library where that is in the cache (or, with
    :data:`COMPILE_MISSING`, compiled now); else ``function`` itself and None, also when the
    compiler or the cache directory fails."""
    try:
        if not COMPILE_MISSING and not any(
            NATIVE_CACHE.glob(f"{function.name()}_{_probe(function)}_*.so")
        ):  # no library can match: no hash of the code (a robustness draw)
            return function, None
        library = native_library(function)
        intact = light.intact(library)
        if not intact and COMPILE_MISSING:
            _compile(function, library)
            intact = light.intact(library)  # the new library checked as any other
        if intact:
            return ca.external(function.name(), str(library)), library
    except (OSError, RuntimeError, subprocess.CalledProcessError):
        pass
    return function, None


def native(function: ca.Function) -> ca.Function:
    """``function`` as compiled C where its library is in the cache (or, with
    :data:`COMPILE_MISSING`, compiled now); else ``function`` itself (CasADi's virtual
    machine), also when the compiler or the cache directory fails: the values are the same
    either way."""
    known = _native.get(id(function))
    if known is not None and known[0] is function:
        return known[1]
    result = _load(function)[0]
    _native[id(function)] = (function, result)
    return result


def _sources_sha256() -> str | None:
    """The digest of every empc source (:func:`light.sources_sha256` of :data:`PACKAGE`)."""
    return light.sources_sha256(PACKAGE)


SOURCES_SHA256 = light.SOURCES_SHA256  # (taken once, when native.py is imported)


def index_entry(builder: Callable[..., ca.Function], args: tuple) -> Path | None:
    """The index file of ``builder(*args)``: named by the digest of the builder's name, the
    exact ``repr`` of its arguments (every float to the last bit), empc's sources, the CasADi
    and numpy versions and the compiler flags, everything the function's C code depends on;
    None without the sources' digest."""
    if SOURCES_SHA256 is None:
        return None
    builder_name = f"{builder.__module__}.{builder.__qualname__}"
    name = light.entry_name(builder_name, args, SOURCES_SHA256, ca.__version__, NATIVE_FLAGS)
    return NATIVE_CACHE / "index" / name


def _indexed(entry: Path, function_name: str) -> ca.Function | None:
    """The compiled function ``function_name`` the index ``entry`` names (a library's file
    name, as written by :func:`native_of`), None without a usable one (no entry, a torn one,
    its library gone, not :func:`light.intact`, another function's or not loadable)."""
    try:
        name = entry.read_text()
        library = NATIVE_CACHE / name
        if name.rsplit("_", 2)[0] != function_name or not light.intact(library):
            return None
        return ca.external(function_name, str(library))
    except (OSError, RuntimeError, UnicodeDecodeError):
        return None


def native_of(builder: Callable[..., ca.Function], *args: Hashable) -> ca.Function:
    """``native(builder(*args))``, loaded straight from the library its :func:`index_entry`
    names when there is one (no CasADi expression built, no C code generated and hashed:
    ~10-75 ms per function); else built, looked up as :func:`native` does and, when a
    library was found or compiled, recorded in the index (no error if the cache is not
    writable). ``builder`` is one of the cached constructors above (:func:`plant_step`,
    :func:`ekf_update`, ...)."""
    entry = index_entry(builder, args)
    key = str(entry) if entry is not None else f"{builder.__qualname__}{args!r}"
    known = _native.get(key)
    if known is not None:
        return known[1]
    function_name = f"auv_{builder.__name__}"  # (every builder's function is so named)
    result = None if entry is None or COMPILE_MISSING else _indexed(entry, function_name)
    if result is None:
        result, library = _load(builder(*args))
        if entry is not None and library is not None:
            try:
                atomic_write(entry, library.name.encode(), sync=False)
            except (EmpcError, OSError):  # an unwritable cache: no entry, the same function
                pass
    _native[key] = (None, result)
    return result


def is_native(function: ca.Function) -> bool:
    """True for a function :func:`native` loaded from compiled C."""
    return function.class_name() == "External"


@functools.cache
def rollout_cost(
    p: auv.AuvParams, dt: float, horizon: int, Q: tuple, S: tuple, R: float
) -> ca.Function:
    """(x0 (6), plan (Np)) -> J(U) of ``control.auv_nmpc.nonlinear_cost`` (Q, S as nested
    tuples, so the function can be cached)."""
    x0, plan = ca.SX.sym("x0", N), ca.SX.sym("plan", horizon)
    step = ca.Function("auv_euler", [x0, plan[0]], [x0 + dt * rates_sx(x0, plan[0], 0.0, p)])
    x, states = x0, []
    for i in range(horizon):
        x = step(x, plan[i])
        states.append(x)
    total = _cost_sx(x0, plan, states, Q, S, R)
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

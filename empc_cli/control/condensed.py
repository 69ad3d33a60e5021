"""Condensed QP for linear and linear-time-varying MPC (thesis section 3.4.2, eqs 3.42-3.48).

Prediction model over ``Np`` steps, affine and time varying (the LTV model (3.24)-(3.28) with
the affine Taylor term; LTI is the same matrices repeated, see :func:`lti_sequence`)::

    x_{j+1} = A_j x_j + B_j u_j + c_j,    j = 0, ..., Np - 1

Stacking ``X = [x_1; ...; x_Np]`` and ``U = [u_0; ...; u_{Np-1}]`` gives the prediction (3.42)::

    X = Phi x0 + Gamma U + w

``Phi`` is the thesis's A-hat (3.48) and ``Gamma`` its B-hat. Block (i, j) of ``Gamma`` is
``A_i ... A_{j+1} B_j`` for ``j <= i`` (``A^{i-j} B`` for LTI); (3.44) prints sums of powers
(``AB + B``), the step-response (input-increment) form, which does not match (3.42) with the
inputs as variables; this module condenses the (3.42) form (the AUV study offers (3.44) as a
reading, ``Gamma T``, in studies/auv/mpc.py).

Cost convention -- the thesis's (3.30), the standard form of (3.29)::

    J = sum_{i=0}^{Np-1} [(x_i - r_i)' Q (x_i - r_i) + (u_i - v_i)' R_i (u_i - v_i)]
        + (x_Np - r_Np)' S (x_Np - r_Np)

with state reference ``r_i`` and input reference ``v_i`` (stacked: ``Xref = [r_1; ...; r_Np]``,
``V = [v_0; ...; v_{Np-1}]``; the thesis's (3.32) has both zero). The stage cost covers
``x_0 ... x_{Np-1}`` and the terminal weight ``x_Np``. ``x_0`` is fixed,
so on the predicted states ``x_1 ... x_Np`` the weight is ``Qhat = blkdiag(Q, ..., Q, S)``
((3.45) when ``S = Q``, as printed) and the ``x_0`` term goes into the constant. In ``U``::

    J = 1/2 U' H U + g' U + const
    H = 2 (Gamma' Qhat Gamma + Rhat),  Rhat = blkdiag(R_0, ..., R_{Np-1})   (3.43), (3.46)
    g = 2 (Gamma' Qhat e - Rhat V),   e = Phi x0 + w - Xref   (2 G x0 with G of (3.47) when
                                                              c = 0 and the references are 0)
    const = e' Qhat e + V' Rhat V + (x0 - r_0)' Q (x0 - r_0)

The factor 2 in ``H`` makes ``J`` equal to (3.30) itself; it does not change the condition
number that chapter 3 reports.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

try:  # the optional C kernels of condense_backward and cond_hessians (setup.py), if built
    from empc_cli.control import _condense
except ImportError:
    _condense = None
BACKWARD_KERNEL_BUILT = _condense is not None


@dataclass(frozen=True)
class Prediction:
    """Stacked prediction ``X = Phi x0 + Gamma U + w`` (3.42) over ``x_1 ... x_Np``."""

    Phi: FloatArray  # (Np n, n), A-hat of (3.48)
    Gamma: FloatArray  # (Np n, Np m), B-hat of (3.42)
    w: FloatArray  # (Np n,), response to the affine terms c_j
    joined: FloatArray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_matrix(cls, M: FloatArray, n: int) -> Prediction:
        """Views into one (Np n, n + Np m + 1) array ``[Phi | Gamma | w]``."""
        return cls(Phi=M[:, :n], Gamma=M[:, n:-1], w=M[:, -1], joined=M)

    @property
    def matrix(self) -> FloatArray:
        """``[Phi | Gamma | w]`` as one array (no copy when built by ``from_matrix``)."""
        if self.joined is not None:
            return self.joined
        return np.column_stack([self.Phi, self.Gamma, self.w])

    def states(self, x0: ArrayLike, U: ArrayLike) -> FloatArray:
        """Predicted states ``x_1 ... x_Np`` as an (Np, n) array."""
        n = self.Phi.shape[1]
        X = self.Phi @ np.asarray(x0, dtype=float) + self.Gamma @ np.asarray(U, dtype=float)
        return (X + self.w).reshape(-1, n)


@dataclass(slots=True)  # not frozen: a frozen __init__ costs ~1.5 us more per step
class CondensedQP:
    """Box-constrained QP ``min 1/2 U'HU + g'U + const  s.t.  lb <= U <= ub`` ((2.8), (3.43))."""

    H: FloatArray  # (Np m, Np m), symmetric positive definite when R > 0
    g: FloatArray  # (Np m,)
    const: float  # cost terms that do not depend on U, including the x_0 stage cost
    lb: FloatArray  # (Np m,)
    ub: FloatArray  # (Np m,)
    x0: FloatArray  # (n,)
    prediction: Prediction | None  # None when condensed by a compiled model

    def cost(self, U: ArrayLike) -> float:
        """MPC cost (3.30) of the input sequence ``U``, constant term included."""
        U = np.asarray(U, dtype=float)
        return float(0.5 * U @ self.H @ U + self.g @ U + self.const)

    def states(self, U: ArrayLike) -> FloatArray:
        """Predicted states ``x_1 ... x_Np`` under ``U`` as an (Np, n) array."""
        if self.prediction is None:
            raise ValueError("this QP was condensed by a compiled model: no prediction kept")
        return self.prediction.states(self.x0, U)


def lti_sequence(A: ArrayLike, B: ArrayLike, Np: int) -> tuple[FloatArray, FloatArray]:
    """LTI model as an LTV sequence: ``A`` (n, n), ``B`` (n, m) repeated ``Np`` times (views)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    return np.broadcast_to(A, (Np, *A.shape)), np.broadcast_to(B, (Np, *B.shape))


def prediction_matrices(A: ArrayLike, B: ArrayLike, c: ArrayLike | None = None) -> Prediction:
    """``Phi``, ``Gamma``, ``w`` of (3.42) for ``A`` (Np, n, n), ``B`` (Np, n, m), ``c`` (Np, n).

    Row block ``i`` of ``[Phi | Gamma | w]`` is ``A_i`` times row block ``i - 1`` plus ``B_i``
    in column block ``i`` and ``c_i`` in the last column: one (n, n) x (n, n + Np m + 1)
    product per step, ~50 us for n = 5, m = 1, Np = 30 (benchmarks/bench_qp.py).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Np, n, m = B.shape
    if A.shape != (Np, n, n):
        raise ValueError(f"A must have shape {(Np, n, n)}, got {A.shape}")
    c = np.zeros((Np, n)) if c is None else np.asarray(c, dtype=float)
    if c.shape != (Np, n):
        raise ValueError(f"c must have shape {(Np, n)}, got {c.shape}")
    nu = Np * m
    # Injections first (B_i in column block i, c_i in the last column), then the recursion.
    M = np.zeros((Np, n, n + nu + 1))
    blocks = np.arange(Np)
    M[:, :, n : n + nu].reshape(Np, n, Np, m)[blocks, :, blocks, :] = B
    M[:, :, -1] = c
    M[0, :, :n] = A[0]
    rows, A_list = list(M), list(A)  # views; list indexing is cheaper in the loop
    for i in range(1, Np):
        rows[i] += A_list[i] @ rows[i - 1]
    return Prediction.from_matrix(M.reshape(Np * n, n + nu + 1), n)


def _input_weights(R: ArrayLike, Np: int, m: int) -> FloatArray:
    """``R`` as an (Np, m, m) sequence: scalar, (Np,) scalar per step, (m, m) or (Np, m, m)."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 0:
        return np.broadcast_to(R * np.eye(m), (Np, m, m))
    if R.shape == (Np,):
        return R[:, None, None] * np.eye(m)
    if R.shape == (m, m):
        return np.broadcast_to(R, (Np, m, m))
    if R.shape == (Np, m, m):
        return R
    raise ValueError(f"R must be a scalar, ({Np},), ({m}, {m}) or ({Np}, {m}, {m}); got {R.shape}")


def condense(
    A: ArrayLike,
    B: ArrayLike,
    x0: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    S: ArrayLike,
    *,
    c: ArrayLike | None = None,
    x_ref: ArrayLike | None = None,
    u_ref: ArrayLike | None = None,
    u_min: ArrayLike = -np.inf,
    u_max: ArrayLike = np.inf,
) -> CondensedQP:
    """Condensed MPC QP in ``U`` for cost (3.30) and the affine LTV prediction (3.42).

    ``A`` (Np, n, n), ``B`` (Np, n, m), ``c`` (Np, n) or None; ``Q``, ``S`` (n, n) symmetric;
    ``R`` symmetric: a scalar (times I_m), (Np,) one scalar per step, (m, m) or (Np, m, m);
    ``x_ref`` (n,) or (Np + 1, n) for ``x_0 ... x_Np`` (default 0); ``u_ref`` (m,) or (Np, m)
    (default 0); ``u_min``, ``u_max`` scalar, (m,) or (Np, m) (default unbounded).
    """
    return condense_prediction(
        prediction_matrices(A, B, c),
        x0,
        Q,
        R,
        S,
        x_ref=x_ref,
        u_ref=u_ref,
        u_min=u_min,
        u_max=u_max,
    )


def condense_prediction(
    pred: Prediction,
    x0: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    S: ArrayLike,
    *,
    x_ref: ArrayLike | None = None,
    u_ref: ArrayLike | None = None,
    u_min: ArrayLike = -np.inf,
    u_max: ArrayLike = np.inf,
) -> CondensedQP:
    """As :func:`condense`, from prediction matrices already built (e.g. by a compiled model)."""
    n = pred.Phi.shape[1]
    Np = pred.Phi.shape[0] // n
    nu = pred.Gamma.shape[1]
    m = nu // Np
    x0 = np.asarray(x0, dtype=float)
    Q = np.asarray(Q, dtype=float)
    # One Gram matrix gives H, g and const: with M = [Phi | Gamma | w - Xref] and
    # a = [x0; U; 1], X - Xref = M a, so sum_i (x_i - r_i)' W_i (x_i - r_i) = a' (M' W M) a.
    M = pred.matrix
    if x_ref is not None:
        r = np.broadcast_to(np.asarray(x_ref, dtype=float), (Np + 1, n))
        M = M.copy()
        M[:, -1] -= r[1:].ravel()
        e0 = x0 - r[0]
    else:
        e0 = x0
    W = np.empty((Np, n, n))  # diagonal blocks of Qhat on x_1 ... x_Np
    W[:] = Q
    W[-1] = S
    gram = M.T @ (W @ M.reshape(Np, n, n + nu + 1)).reshape(Np * n, n + nu + 1)
    U = slice(n, n + nu)
    H = gram[U, U] + gram[U, U].T  # = 2 Gamma' Qhat Gamma, exactly symmetric
    g = 2.0 * (gram[U, :n] @ x0 + gram[U, -1])
    x0_gram = gram[:n, :n] @ x0 + 2.0 * gram[:n, -1]
    const = float(x0 @ x0_gram + gram[-1, -1] + e0 @ Q @ e0)
    if np.ndim(R) == 0 and m == 1 and u_ref is None:
        H.flat[:: nu + 1] += 2.0 * float(R)  # + 2 Rhat, Rhat = R I
    else:
        Rseq = _input_weights(R, Np, m)
        blocks = np.arange(Np)
        H.reshape(Np, m, Np, m)[blocks, :, blocks, :] += 2.0 * Rseq
        if u_ref is not None:
            v = np.broadcast_to(np.asarray(u_ref, dtype=float), (Np, m))
            Rv = (Rseq @ v[:, :, None]).ravel()
            g = g - 2.0 * Rv
            const += float(v.ravel() @ Rv)

    lb, ub = (_stacked_bound(bound, Np, m) for bound in (u_min, u_max))
    return CondensedQP(H=H, g=g, const=const, lb=lb, ub=ub, x0=x0, prediction=pred)


def weight_root(W: ArrayLike, rel_tol: float = 1e-12) -> FloatArray:
    """``L'`` (r, n) with ``L L' = W`` for a symmetric positive semidefinite ``W``: the rows
    sqrt(l_k) v_k' of its eigenpairs with l_k > rel_tol max(l) (so r = rank W: Q = diag(0, 0,
    Q_c, 1, 0) of (3.29) gives 2 rows)."""
    eig, vec = np.linalg.eigh(np.asarray(W, dtype=float))
    keep = eig > rel_tol * max(float(eig[-1]), 0.0)
    return (np.sqrt(eig[keep])[:, None] * vec[:, keep].T) if keep.any() else np.zeros((0, eig.size))


def condensed_from_flat(
    flat: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray
) -> CondensedQP:
    """The QP of :func:`condense_prediction` from one flat array ``[vec H (row-major); g;
    const]`` (e.g. the compiled ``studies.auv.model_casadi.ltv_condensed_qp``), nu = lb.size
    inputs; H and g are views into ``flat``."""
    nu = lb.size
    H = flat[: nu * nu].reshape(nu, nu)
    return CondensedQP(H, flat[nu * nu : nu * nu + nu], float(flat[-1]), lb, ub, x0, None)


def condense_backward(
    A: FloatArray,
    B: FloatArray,
    c: FloatArray,
    z0: FloatArray,
    Q: FloatArray,
    S: FloatArray,
    R: float,
    out: FloatArray,
) -> FloatArray:
    """``[H (row-major); g; const]`` of :func:`condense` (one input, zero references, the same
    scalar R at every step) into ``out`` (Np^2 + Np + 1,) by the C kernel ``_condense.c``: the
    backward recursion M_j = W_j + A_(j+1)' M_(j+1) A_(j+1) without Gamma (3.42), H exactly
    symmetric. ``A`` (Np, n, n), ``B`` (Np, n), ``c`` (Np, n), or one model (n, n), (n,), (n,)
    held over the horizon; ``z0`` (n,), ``Q``, ``S`` (n, n) symmetric; all C-contiguous
    float64. Only where the extension was built (:data:`BACKWARD_KERNEL_BUILT`)."""
    if _condense is None:
        raise RuntimeError("the C extension empc_cli.control._condense is not built")
    _condense.condense(A, B, c, z0, Q, S, R, out)
    return out


def _stacked_bound(bound: ArrayLike, Np: int, m: int) -> FloatArray:
    """A bound (scalar, (m,) or (Np, m)) on every input of U, as an (Np m,) array."""
    if np.ndim(bound) == 0:
        return np.full(Np * m, float(bound))  # the common case, ~4x faster than broadcasting
    return np.broadcast_to(np.asarray(bound, dtype=float), (Np, m)).ravel()


def cond_hessian(H: ArrayLike) -> float:
    """2-norm condition number (3.40) of a symmetric ``H``: largest over smallest eigenvalue.

    Equal to ``np.linalg.cond(H, 2)`` for positive definite ``H`` but from the two extreme
    eigenvalues instead of an SVD; ``inf`` if ``H`` is not positive definite, NaN if it is
    not finite.
    """
    return float(cond_hessians(np.asarray(H, dtype=float)[None])[0])


def cond_hessians(H: FloatArray | Sequence[FloatArray]) -> FloatArray:
    """:func:`cond_hessian` of each matrix of a (K, n, n) stack or a sequence of K (n, n)
    float arrays (e.g. the H of every MPC step as they came: no stack is formed): by the C
    kernel of ``_condense.c`` where it is built (:data:`BACKWARD_KERNEL_BUILT`; Householder
    tridiagonalisation, then only the two extreme eigenvalues, by two Laguerre iterations side
    by side: less time per AUV H than ``eigvalsh``, benchmarks/bench_qp.py, the same values
    to ~n eps cond(H) relative, the accuracy of either), else
    :func:`cond_hessians_eigvalsh`."""
    if len(H) == 0:
        return np.zeros(0)
    if _condense is None:
        return cond_hessians_eigvalsh(np.asarray(H, dtype=float))
    if isinstance(H, np.ndarray):
        H = np.ascontiguousarray(H, dtype=float)
    out = np.empty(len(H))
    _condense.conditions(H, out)
    return out


def cond_hessians_eigvalsh(H: FloatArray) -> FloatArray:
    """:func:`cond_hessians` by one batched ``eigvalsh`` (numpy's LAPACK dsyevd; ~3x less per
    matrix than one call each for n = 30): the fallback without the C kernel and its test
    oracle. When the stack's sum is finite (every entry is), the stack goes to ``eigvalsh`` as
    it is, without the copy of its finite matrices."""
    if math.isfinite(H.sum()):
        eig = np.linalg.eigvalsh(H)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(eig[:, 0] > 0, eig[:, -1] / eig[:, 0], np.inf)
    out = np.full(H.shape[0], np.nan)
    finite = np.isfinite(H).all(axis=(1, 2))
    eig = np.linalg.eigvalsh(H[finite])
    with np.errstate(divide="ignore", invalid="ignore"):
        out[finite] = np.where(eig[:, 0] > 0, eig[:, -1] / eig[:, 0], np.inf)
    return out

"""Extended Kalman filter, thesis section 5.2.1, eqs (5.18)-(5.26).

The update (5.23)-(5.26) and the covariance prediction (5.22) are the functions
:func:`update_equations` and :func:`predicted_covariance`, written with ``@``, ``.T`` and
``/`` only, so the same code runs on numpy arrays (:class:`ExtendedKalmanFilter`), on
CasADi SX symbols (the compiled AUV filter of ``studies/auv/model_casadi.py``) and inside numba
kernels (``register_jitable`` in :mod:`.jitable`: the chapter 5 filters' :class:`CompiledEkf`):
one implementation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .kalman import FloatArray, as_matrix, as_vector, measurement_missing, symmetrise

# f(x, u, w) -> x_next and its Jacobians; h(x, v) -> y and its Jacobians (5.18).
TransitionFn = Callable[[FloatArray, FloatArray, FloatArray], ArrayLike]
MeasurementFn = Callable[[FloatArray, FloatArray], ArrayLike]
# (x, u) -> (f(x, u, 0), df/dx(x, u, 0)) in one call
TransitionWithJacobianFn = Callable[[FloatArray, FloatArray], tuple[ArrayLike, ArrayLike]]


def kalman_gain(PC: Any, S: Any) -> Any:
    """K = P C' S^-1 (5.24); one measurement: S is 1 x 1 and the solve a division."""
    if S.shape == (1, 1):
        return PC / S[0, 0]
    return np.linalg.solve(S.T, PC.T).T


def update_equations(
    x: Any, P: Any, innovation: Any, C: Any, L: Any, R_v: Any, eye: Any
) -> tuple[Any, Any, Any]:
    """(5.23)-(5.26): x_hat_k|k, P_k|k and K_k from x_hat_k|k-1, P_k|k-1, the innovation
    y_k - h(x_hat_k|k-1, 0) and C_k, L_k (``eye``: the n x n identity)."""
    S = C @ P @ C.T + L @ R_v @ L.T
    K = kalman_gain(P @ C.T, S)  # (5.24)
    return x + K @ innovation, symmetrise((eye - K @ C) @ P), K  # (5.25), (5.26)


def predicted_covariance(A: Any, P: Any, G: Any, Q_w: Any) -> Any:
    """P_k+1|k = A P A' + G Q_w G' (5.22), symmetrised."""
    return symmetrise(A @ P @ A.T + G @ Q_w @ G.T)


def finite_difference_jacobian(
    fun: Callable[[FloatArray], ArrayLike], x: ArrayLike, eps: float = 1e-6
) -> FloatArray:
    """Central-difference Jacobian of `fun` at `x`.

    Parameters
    ----------
    fun : callable
        Maps a 1-D array of length n to an array (or scalar) of length m.
    x : array_like
        Point of linearisation, length n.
    eps : float
        Step of the central difference.

    Returns
    -------
    ndarray
        Jacobian of shape (m, n).
    """
    x = as_vector(x)
    columns = []
    for i in range(x.size):
        step = np.zeros_like(x)
        step[i] = eps
        columns.append((as_vector(fun(x + step)) - as_vector(fun(x - step))) / (2.0 * eps))
    return np.column_stack(columns)


class ExtendedKalmanFilter:
    """Discrete-time EKF for x+ = f(x, u, w), y = h(x, v), eqs (5.19)-(5.26).

    Per step: ``update(y_k)`` (eqs 5.23-5.26, Jacobians C_k, L_k at x_hat_{k|k-1},
    v = 0), read ``x_hat``, ``P``, ``gain``, then ``predict(u_k)`` (eqs 5.20-5.22,
    Jacobians A_k, G_k at x_hat_{k|k}, w = 0). Zero-mean noise is assumed.

    Parameters
    ----------
    f, h : callable
        ``f(x, u, w)`` and ``h(x, v)`` on 1-D arrays.
    jac_f_x, jac_f_w : callable
        ``(x, u, w) -> matrix``: df/dx (n, n) and df/dw (n, n_w).
    jac_h_x, jac_h_v : callable
        ``(x, v) -> matrix``: dh/dx (p, n) and dh/dv (p, n_v).
    Q_w, R_v : array_like
        Process and measurement noise covariances (5.11).
    x0, P0 : array_like
        Prior mean and covariance (5.19).
    transition : callable, optional
        ``(x, u) -> (f(x, u, 0), df/dx(x, u, 0))`` in one call (a compiled model evaluates
        both at once); ``predict`` uses it instead of ``f`` and ``jac_f_x``, which must
        agree with it.
    """

    def __init__(
        self,
        f: TransitionFn,
        h: MeasurementFn,
        jac_f_x: TransitionFn,
        jac_f_w: TransitionFn,
        jac_h_x: MeasurementFn,
        jac_h_v: MeasurementFn,
        Q_w: ArrayLike,
        R_v: ArrayLike,
        x0: ArrayLike,
        P0: ArrayLike,
        transition: TransitionWithJacobianFn | None = None,
    ) -> None:
        self.f, self.h, self.transition = f, h, transition
        self.jac_f_x, self.jac_f_w = jac_f_x, jac_f_w
        self.jac_h_x, self.jac_h_v = jac_h_x, jac_h_v
        self.Q_w = as_matrix(Q_w)
        self.R_v = as_matrix(R_v)
        self.x_hat = as_vector(x0).copy()
        self.P = as_matrix(P0).copy()
        self._w0 = np.zeros(self.Q_w.shape[0])
        self._v0 = np.zeros(self.R_v.shape[0])
        self.gain = np.zeros((self.x_hat.size, self.R_v.shape[0]))
        self._eye = np.eye(self.x_hat.size)

    def update(self, y: ArrayLike) -> None:
        """Filtering step (5.23)-(5.26); skipped (gain zero) if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = np.zeros_like(self.gain)
            return
        x, v0 = self.x_hat, self._v0
        C = as_matrix(self.jac_h_x(x, v0))  # (5.23)
        L = as_matrix(self.jac_h_v(x, v0))
        innovation = y - as_vector(self.h(x, v0))
        self.x_hat, self.P, self.gain = update_equations(
            x, self.P, innovation, C, L, self.R_v, self._eye
        )

    def predict(self, u: ArrayLike) -> None:
        """Prediction step (5.20)-(5.22) with input `u`."""
        x, u, w0 = self.x_hat, as_vector(u), self._w0
        G = as_matrix(self.jac_f_w(x, u, w0))
        if self.transition is not None:
            x_next, A = self.transition(x, u)  # (5.21), (5.20) in one call
        else:
            A = self.jac_f_x(x, u, w0)  # (5.20)
            x_next = self.f(x, u, w0)  # (5.21)
        self.x_hat = as_vector(x_next)
        self.P = predicted_covariance(as_matrix(A), self.P, G, self.Q_w)  # (5.22)


# (x, P, y) -> (x_k|k, P_k|k, K_k) and (x, P, u) -> (x_k+1|k, P_k+1|k), each one compiled call
CompiledUpdateFn = Callable[[FloatArray, FloatArray, FloatArray], tuple[Any, Any, Any]]
CompiledPredictFn = Callable[[FloatArray, FloatArray, FloatArray], tuple[Any, Any]]


class CompiledEkf:
    """The EKF (5.19)-(5.26) of :class:`ExtendedKalmanFilter` with its update and predict each
    one call of a compiled function (a numba kernel of the model with :func:`update_equations`
    and :func:`predicted_covariance` inside: the same equations), same interface.

    ``update(x, P, y)`` returns x_hat_k|k, P_k|k and K_k (5.23)-(5.26); ``predict(x, P, u)``
    returns x_hat_k+1|k and P_k+1|k (5.20)-(5.22); a measurement with a NaN skips the update
    (gain zero), as in :class:`ExtendedKalmanFilter`, which is the test reference.
    """

    def __init__(
        self,
        update: CompiledUpdateFn,
        predict: CompiledPredictFn,
        x0: ArrayLike,
        P0: ArrayLike,
        n_y: int,
    ) -> None:
        self._update, self._predict = update, predict
        self.x_hat = as_vector(x0).copy()
        self.P = as_matrix(P0).copy()
        self.gain = np.zeros((self.x_hat.size, n_y))
        self._no_gain = self.gain

    def update(self, y: ArrayLike) -> None:
        """Filtering step (5.23)-(5.26); skipped (gain zero) if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = self._no_gain
            return
        self.x_hat, self.P, self.gain = self._update(self.x_hat, self.P, y)

    def predict(self, u: ArrayLike) -> None:
        """Prediction step (5.20)-(5.22) with input `u`."""
        self.x_hat, self.P = self._predict(self.x_hat, self.P, as_vector(u))

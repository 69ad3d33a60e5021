"""Unscented Kalman filters, thesis section 5.2.2, eqs (5.27)-(5.43).

Sigma points are stored as rows: an array of shape (2L + 1, L), row i is the point
X^(i) of (5.32).

:class:`AugmentedUKF` is the augmented UKF in numpy, the reference. :class:`CompiledUkf` is
the same filter with its update and predict each one call of a compiled kernel of the
model: the kernels (``studies/unobservable/run.py``, ``studies/pbr/model.py``) call the
model's f and h and the generic equations below, which are ``register_jitable`` (compiled
inside the kernels): :func:`augmented_sigma_points` (5.31)-(5.33) with
:func:`cholesky_lower`, :func:`weighted_mean_cov` (5.35)-(5.36), (5.38)-(5.39) and
:func:`unscented_update` (5.40)-(5.43). Written as loops, not numpy lines: on 3 to 7
dimensions a numpy call costs more than its arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable
from numpy.typing import ArrayLike
from scipy.linalg import block_diag
from scipy.linalg.lapack import dpotrf

from .jitable import kalman_gain, symmetrise
from .kalman import FloatArray, as_matrix, as_vector, measurement_missing

# Relative diagonal jitter added when the Cholesky factorisation first fails.
_JITTER = 1e-9
_TINY = float(np.finfo(float).tiny)
# status of a compiled draw: factorised, non-finite covariance, not positive definite
POINTS_OK, POINTS_NOT_FINITE, POINTS_NOT_PD = 0, 1, 2


class SigmaPointError(FloatingPointError):
    """The covariance of a UKF has no Cholesky factor (not positive definite)."""


def _not_finite(name: str) -> SigmaPointError:
    return SigmaPointError(f"{name}: covariance has non-finite entries")


def _not_positive_definite(name: str, jitter: float) -> SigmaPointError:
    return SigmaPointError(
        f"{name}: covariance is not positive definite (Cholesky failed after "
        f"symmetrising and adding jitter {jitter:.1e})"
    )


def unscented_weights(
    L: int, alpha: float, beta: float, kappa: float
) -> tuple[FloatArray, FloatArray, float]:
    """Scaled unscented weights (5.27) and sigma-point spread.

    Parameters
    ----------
    L : int
        Dimension of the (possibly augmented) state.
    alpha, beta, kappa : float
        Spread, prior-distribution and secondary scaling parameters;
        lambda = alpha^2 (L + kappa) - L.

    Returns
    -------
    Wm, Wc : ndarray
        Mean and covariance weights, length 2L + 1.
    gamma : float
        sqrt(L + lambda), the spread of (5.32).
    """
    lam = alpha**2 * (L + kappa) - L
    Wm = np.full(2 * L + 1, 0.5 / (L + lam))  # (5.27c)
    Wc = Wm.copy()
    Wm[0] = lam / (L + lam)  # (5.27a)
    Wc[0] = lam / (L + lam) + (1.0 - alpha**2 + beta)  # (5.27b)
    return Wm, Wc, float(np.sqrt(L + lam))


def _cholesky(P: FloatArray, name: str) -> FloatArray:
    """Lower Cholesky factor of `P`; on failure symmetrise and add jitter once.

    LAPACK's dpotrf directly: numpy's ``linalg.cholesky`` wraps the same routine in ~10 us
    of checks and error-state handling, about 9x the factorisation of a 7 x 7 matrix.
    """
    if not np.isfinite(P).all():
        raise _not_finite(name)
    factor, info = dpotrf(P, lower=1, clean=1)
    if info == 0:
        return factor
    P_sym = symmetrise(P)
    jitter = _JITTER * max(float(np.max(np.abs(np.diag(P_sym)))), _TINY)
    factor, info = dpotrf(P_sym + jitter * np.eye(P.shape[0]), lower=1, clean=1)
    if info != 0:
        raise _not_positive_definite(name, jitter)
    return factor


def sigma_points(x: ArrayLike, P: ArrayLike, gamma: float, name: str = "UKF") -> FloatArray:
    """Sigma points (5.32) of mean `x` and covariance `P`, one per row.

    Parameters
    ----------
    x, P : array_like
        Mean (L,) and covariance (L, L).
    gamma : float
        Spread sqrt(L + lambda) from :func:`unscented_weights`.
    name : str
        Filter name used in the error message.

    Returns
    -------
    ndarray
        Shape (2L + 1, L): x, x + gamma S_i, x - gamma S_i with S_i the columns of
        the lower Cholesky factor of P.

    Raises
    ------
    SigmaPointError
        If P is not positive definite even after symmetrising and jitter.
    """
    x = as_vector(x)
    out = np.empty((2 * x.size + 1, x.size))
    _sigma_points_into(out, x, as_matrix(P), gamma, name)
    return out


def _sigma_points_into(
    out: FloatArray, x: FloatArray, P: FloatArray, gamma: float, name: str
) -> None:
    """:func:`sigma_points` written into ``out`` (2L + 1, L); x, P already float arrays."""
    S = gamma * _cholesky(P, name).T  # row i = gamma * column i of the factor
    L = x.size
    out[0] = x
    np.add(x, S, out=out[1 : L + 1])
    np.subtract(x, S, out=out[L + 1 :])


def _mean_cov(points: FloatArray, Wm: FloatArray, Wc: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weighted mean and covariance of sigma points, as in (5.35)-(5.36)."""
    mean = Wm @ points
    dev = points - mean
    return mean, (dev.T * Wc) @ dev


def _kalman_update(
    x: FloatArray,
    P: FloatArray,
    dX: FloatArray,
    dY: FloatArray,
    Wc: FloatArray,
    P_yy: FloatArray,
    innovation: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Cross covariance (5.40), gain (5.41) and update (5.42)-(5.43)."""
    P_xy = (dX.T * Wc) @ dY  # (5.40)
    # (5.41); one measurement: P_yy is 1 x 1 and the solve a division
    K = P_xy / P_yy[0, 0] if P_yy.shape == (1, 1) else np.linalg.solve(P_yy.T, P_xy.T).T
    return x + K @ innovation, symmetrise(P - K @ P_yy @ K.T), K  # (5.42), (5.43)


class AugmentedUKF:
    """UKF with state augmented by process and measurement noise, eqs (5.27)-(5.43).

    L = n + dim w + dim v. Each ``predict(u_k)`` draws sigma points (5.32) of
    x^a = [x_hat_{k|k}; 0; 0], P^a = blkdiag(P_{k|k}, Q_w, R_v) (5.31), propagates the
    state/process-noise rows through f (5.34)-(5.36) and keeps the propagated points
    with their measurement-noise rows for the next ``update(y_{k+1})`` (5.37)-(5.43);
    the points are not redrawn from the prior. Before the first update (no
    propagation yet) the points are those of blkdiag(P0, Q_w, R_v) around x0; their
    process-noise rows do not enter h.

    Parameters
    ----------
    f, h : callable
        ``f(x, u, w) -> x_next`` and ``h(x, v) -> y`` on single 1-D points, or, with
        ``vectorised``, on all sigma points at once stacked as rows (``X`` (2L + 1, n),
        ``W`` (2L + 1, n_w) -> (2L + 1, n); ``V`` (2L + 1, n_v) -> (2L + 1, p)).
    Q_w, R_v : array_like
        Process and measurement noise covariances (5.31b).
    x0, P0 : array_like
        Prior mean and covariance (5.28).
    alpha, beta, kappa : float
        Weight parameters of (5.27), with L the augmented dimension.
    vectorised : bool
        f and h take the sigma points as rows (one call per step instead of 2L + 1).
    """

    name = "AugmentedUKF"

    def __init__(
        self,
        f: Callable[[FloatArray, FloatArray, FloatArray], ArrayLike],
        h: Callable[[FloatArray, FloatArray], ArrayLike],
        Q_w: ArrayLike,
        R_v: ArrayLike,
        x0: ArrayLike,
        P0: ArrayLike,
        alpha: float,
        beta: float,
        kappa: float,
        vectorised: bool = False,
    ) -> None:
        self.f, self.h, self.vectorised = f, h, vectorised
        self.Q_w = as_matrix(Q_w)
        self.R_v = as_matrix(R_v)
        self.x_hat = as_vector(x0).copy()
        self.P = as_matrix(P0).copy()
        n, n_w, n_v = self.x_hat.size, self.Q_w.shape[0], self.R_v.shape[0]
        self._slices = (slice(0, n), slice(n, n + n_w), slice(n + n_w, n + n_w + n_v))
        self._P_a = block_diag(self.P, self.Q_w, self.R_v)  # (5.31b); the P block per draw
        self._x_a = np.zeros(n + n_w + n_v)  # (5.31a); the x block per draw
        self._X_a = np.empty((2 * self._x_a.size + 1, self._x_a.size))  # the points, reused
        self.Wm, self.Wc, self.gamma = unscented_weights(n + n_w + n_v, alpha, beta, kappa)
        self.gain = np.zeros((n, n_v))
        # Prior points of x0, P0, used unpropagated by the first update(y_0).
        self._X_x, _, self._X_v = self._draw()

    def _draw(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Augmented sigma points (5.31)-(5.33), split into x, w, v rows."""
        s_x, s_w, s_v = self._slices
        self._x_a[s_x] = self.x_hat  # (5.31a): [x_hat; 0; 0]
        self._P_a[s_x, s_x] = self.P  # (5.31b): blkdiag(P, Q_w, R_v)
        X_a = self._X_a  # overwritten per draw: the rows kept are read before the next one
        _sigma_points_into(X_a, self._x_a, self._P_a, self.gamma, self.name)  # (5.32)
        return X_a[:, s_x], X_a[:, s_w], X_a[:, s_v]  # (5.33)

    def update(self, y: ArrayLike) -> None:
        """Measurement update (5.37)-(5.43); skipped (gain zero) if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = np.zeros_like(self.gain)
            return
        # (5.37): h receives the measurement-noise sigma points X^v; the printed
        # observation map (5.30) passes the process-noise points X^w, a typo.
        if self.vectorised:
            Y = np.asarray(self.h(self._X_x, self._X_v), dtype=float).reshape(len(self.Wm), -1)
        else:
            Y = np.array(
                [as_vector(self.h(xi, vi)) for xi, vi in zip(self._X_x, self._X_v, strict=True)]
            )
        y_hat, P_yy = _mean_cov(Y, self.Wm, self.Wc)  # (5.38), (5.39)
        self.x_hat, self.P, self.gain = _kalman_update(
            self.x_hat, self.P, self._X_x - self.x_hat, Y - y_hat, self.Wc, P_yy, y - y_hat
        )

    def predict(self, u: ArrayLike) -> None:
        """Draw sigma points and propagate them through f (5.31)-(5.36)."""
        u = as_vector(u)
        X_x, X_w, self._X_v = self._draw()
        if self.vectorised:  # (5.34), all points in one call
            self._X_x = np.asarray(self.f(X_x, u, X_w), dtype=float).reshape(X_x.shape)
        else:
            self._X_x = np.array(
                [as_vector(self.f(xi, u, wi)) for xi, wi in zip(X_x, X_w, strict=True)]
            )  # (5.34)
        self.x_hat, P = _mean_cov(self._X_x, self.Wm, self.Wc)  # (5.35), (5.36)
        self.P = symmetrise(P)


@register_jitable
def cholesky_lower(A: Any) -> tuple[Any, bool]:
    """Lower Cholesky factor of ``A`` from its lower triangle (as LAPACK's dpotrf reads it)
    and whether it exists: False at the first pivot that is not positive."""
    n = A.shape[0]
    factor = np.zeros((n, n))
    for j in range(n):
        pivot = A[j, j]
        for k in range(j):
            pivot -= factor[j, k] * factor[j, k]
        if not pivot > 0.0:  # a NaN pivot fails too
            return factor, False
        pivot = np.sqrt(pivot)
        factor[j, j] = pivot
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= factor[i, k] * factor[j, k]
            factor[i, j] = s / pivot
    return factor, True


@register_jitable
def augmented_sigma_points(
    x: Any, P: Any, Q_w: Any, R_v: Any, gamma: float
) -> tuple[Any, int, float]:
    """Sigma points (5.32) of x^a = [x; 0; 0], P^a = blkdiag(P, Q_w, R_v) (5.31), one per row
    (columns: the x, w and v blocks of (5.33)), the status (:data:`POINTS_OK`,
    :data:`POINTS_NOT_FINITE`, :data:`POINTS_NOT_PD`) and the jitter added. The Cholesky
    factor as in :func:`_cholesky`: on failure P^a is symmetrised and a relative diagonal
    jitter added once."""
    n, n_w, n_v = x.size, Q_w.shape[0], R_v.shape[0]
    L = n + n_w + n_v
    P_a = np.zeros((L, L))  # (5.31b)
    P_a[:n, :n] = P
    P_a[n : n + n_w, n : n + n_w] = Q_w
    P_a[n + n_w :, n + n_w :] = R_v
    X_a = np.zeros((2 * L + 1, L))
    if not np.all(np.isfinite(P_a)):
        return X_a, POINTS_NOT_FINITE, 0.0
    S, ok = cholesky_lower(P_a)
    jitter = 0.0
    if not ok:
        P_sym = symmetrise(P_a)
        jitter = _JITTER * max(np.max(np.abs(np.diag(P_sym))), _TINY)
        for i in range(L):
            P_sym[i, i] += jitter
        S, ok = cholesky_lower(P_sym)
        if not ok:
            return X_a, POINTS_NOT_PD, jitter
    for r in range(n):  # (5.31a): x^a = [x; 0; 0]
        X_a[0, r] = x[r]
    for j in range(L):  # (5.32): x^a, x^a + gamma S_j, x^a - gamma S_j
        for r in range(L):
            spread = gamma * S[r, j]
            X_a[1 + j, r] = X_a[0, r] + spread
            X_a[1 + L + j, r] = X_a[0, r] - spread
    return X_a, POINTS_OK, jitter


@register_jitable
def weighted_mean_cov(points: Any, Wm: Any, Wc: Any) -> tuple[Any, Any]:
    """Weighted mean and covariance of sigma points as rows, (5.35)-(5.36) and (5.38)-(5.39)
    (the loops of :func:`_mean_cov`)."""
    N, k = points.shape
    mean = np.zeros(k)
    for i in range(N):
        for r in range(k):
            mean[r] += Wm[i] * points[i, r]
    cov = np.zeros((k, k))
    for i in range(N):
        for r in range(k):
            dev_r = (points[i, r] - mean[r]) * Wc[i]
            for c in range(k):
                cov[r, c] += dev_r * (points[i, c] - mean[c])
    return mean, cov


@register_jitable
def unscented_update(
    x: Any, P: Any, X_x: Any, Y: Any, y: Any, Wm: Any, Wc: Any
) -> tuple[Any, Any, Any]:
    """(5.38)-(5.43) from the prior x_hat_k|k-1 = ``x``, P_k|k-1 = ``P``, the propagated state
    rows ``X_x`` of the points and their measurements ``Y`` = h(X_x, X_v) (5.37), and the
    measurement ``y``: x_hat_k|k, P_k|k and the gain K_k (the loops of :func:`_kalman_update`)."""
    N, n = X_x.shape
    p = Y.shape[1]
    y_hat, P_yy = weighted_mean_cov(Y, Wm, Wc)  # (5.38), (5.39)
    P_xy = np.zeros((n, p))  # (5.40)
    for i in range(N):
        for r in range(n):
            dx_r = (X_x[i, r] - x[r]) * Wc[i]
            for c in range(p):
                P_xy[r, c] += dx_r * (Y[i, c] - y_hat[c])
    K = kalman_gain(P_xy, P_yy)  # (5.41)
    x_new = np.empty(n)  # (5.42)
    for r in range(n):
        correction = 0.0
        for c in range(p):
            correction += K[r, c] * (y[c] - y_hat[c])
        x_new[r] = x[r] + correction
    KP = np.zeros((n, p))
    for r in range(n):
        for c in range(p):
            for j in range(p):
                KP[r, c] += K[r, j] * P_yy[j, c]
    P_new = np.empty((n, n))  # (5.43)
    for r in range(n):
        for c in range(n):
            reduction = 0.0
            for j in range(p):
                reduction += KP[r, j] * K[c, j]
            P_new[r, c] = P[r, c] - reduction
    return x_new, symmetrise(P_new), K


@register_jitable
def point_blocks(X_a: Any, n: int, n_w: int) -> tuple[Any, Any, Any]:
    """The x, w and v columns of augmented sigma points (5.33), each a contiguous copy."""
    return (
        np.ascontiguousarray(X_a[:, :n]),
        np.ascontiguousarray(X_a[:, n : n + n_w]),
        np.ascontiguousarray(X_a[:, n + n_w :]),
    )


@register_jitable
def distinct_rows(n: int, n_w: int, n_v: int) -> Any:
    """The sigma points whose x and w blocks are not point 0's: 0, then x^a +- gamma S_j for
    the columns j < n + n_w. Along a v column the lower Cholesky factor of blkdiag(P, Q_w, R_v)
    is zero in the x and w rows, so those 2 n_v points carry point 0's x and w exactly, and
    f (5.34), which takes a point's x and w only, gives them point 0's value: it is evaluated
    once for them (:func:`spread_rows`)."""
    k, L = n + n_w, n + n_w + n_v
    rows = np.empty(1 + 2 * k, np.int64)
    rows[0] = 0
    for j in range(k):
        rows[1 + j] = 1 + j
        rows[1 + k + j] = 1 + L + j
    return rows


@register_jitable
def spread_rows(F: Any, rows: Any, N: int) -> Any:
    """All N propagated points from f of the :func:`distinct_rows` ``rows``: row ``rows[i]``
    is ``F[i]``, every other row (the v points) point 0's ``F[0]``."""
    out = np.empty((N, F.shape[1]))
    for i in range(N):
        out[i] = F[0]
    for i in range(rows.size):
        out[rows[i]] = F[i]
    return out


@register_jitable
def points_to_propagate(
    x: Any, P: Any, Q_w: Any, R_v: Any, gamma: float
) -> tuple[Any, Any, Any, Any, int, float]:
    """The first half of a compiled predict (5.31)-(5.33): the augmented sigma points, and of
    them the x and w blocks of the :func:`distinct_rows` (what the model's f takes, (5.34)),
    the rows, the v block (kept for the update), the draw's status and jitter."""
    X_a, status, jitter = augmented_sigma_points(x, P, Q_w, R_v, gamma)  # (5.31)-(5.32)
    X_x, X_w, X_v = point_blocks(X_a, x.size, Q_w.shape[0])  # (5.33)
    rows = distinct_rows(x.size, Q_w.shape[0], R_v.shape[0])  # f once for the v points
    return X_x[rows], X_w[rows], rows, X_v, status, jitter


@register_jitable
def predicted_moments(F: Any, rows: Any, Wm: Any, Wc: Any) -> tuple[Any, Any, Any]:
    """The second half of a compiled predict: from f of the :func:`points_to_propagate` rows
    (5.34), every propagated point, then their mean and symmetrised covariance (5.35)-(5.36):
    (mean, covariance, points)."""
    X_next = spread_rows(F, rows, Wm.size)
    mean, cov = weighted_mean_cov(X_next, Wm, Wc)  # (5.35), (5.36)
    return mean, symmetrise(cov), X_next


@njit(cache=True)
def prior_points(
    x: FloatArray, P: FloatArray, Q_w: FloatArray, R_v: FloatArray, gamma: float
) -> tuple[FloatArray, FloatArray, int, float]:
    """The x and v blocks of :func:`augmented_sigma_points` of the prior (used unpropagated by
    the first update), the status and the jitter, in one compiled call."""
    X_a, status, jitter = augmented_sigma_points(x, P, Q_w, R_v, gamma)
    X_x, _, X_v = point_blocks(X_a, x.size, Q_w.shape[0])
    return X_x, X_v, status, jitter


def raise_for_points(status: int, jitter: float, name: str) -> None:
    """The :class:`SigmaPointError` of :func:`_cholesky` for a compiled draw that failed."""
    if status == POINTS_NOT_FINITE:
        raise _not_finite(name)
    if status == POINTS_NOT_PD:
        raise _not_positive_definite(name, jitter)


# Compiled kernels of a model (studies/unobservable/run.py, studies/pbr/model.py):
# update(x, P, X_x, X_v, y, Wm, Wc, *update_args) -> (x_hat_k|k, P_k|k, K_k), (5.37)-(5.43);
# predict(x, P, u, Q_w, R_v, Wm, Wc, gamma, *predict_args)
#   -> (x_hat_k+1|k, P_k+1|k, X_x, X_v, status, jitter), (5.31)-(5.36)
CompiledUkfUpdateFn = Callable[..., tuple[Any, Any, Any]]
CompiledUkfPredictFn = Callable[..., tuple[Any, Any, Any, Any, int, float]]


class CompiledUkf:
    """The augmented UKF (5.27)-(5.43) of :class:`AugmentedUKF` with its update and predict
    each one call of a compiled kernel of the model, same interface and semantics.

    ``predict`` draws the points of blkdiag(P, Q_w, R_v) (5.31)-(5.33), propagates their x
    and w blocks through f (5.34) and returns the mean and covariance (5.35)-(5.36) with the
    propagated x rows and the v rows, which this filter keeps for the next ``update``
    (5.37)-(5.43): the points are not redrawn. Before the first update the points are the
    prior's. A covariance without a Cholesky factor (after one symmetrise + jitter retry)
    raises :class:`SigmaPointError` as in :class:`AugmentedUKF`; a measurement with a NaN
    skips the update (gain zero). :class:`AugmentedUKF` is the test reference.

    Parameters
    ----------
    update, predict : callable
        The model's compiled kernels (signatures above :class:`CompiledUkf`).
    Q_w, R_v, x0, P0, alpha, beta, kappa
        As in :class:`AugmentedUKF`.
    update_args, predict_args : tuple
        Appended to each call of the kernel (the model's constants).
    """

    name = "CompiledUkf"

    def __init__(
        self,
        update: CompiledUkfUpdateFn,
        predict: CompiledUkfPredictFn,
        Q_w: ArrayLike,
        R_v: ArrayLike,
        x0: ArrayLike,
        P0: ArrayLike,
        alpha: float,
        beta: float,
        kappa: float,
        update_args: tuple[Any, ...] = (),
        predict_args: tuple[Any, ...] = (),
    ) -> None:
        self._update, self._predict = update, predict
        self._update_args, self._predict_args = update_args, predict_args
        self.Q_w = np.ascontiguousarray(as_matrix(Q_w))
        self.R_v = np.ascontiguousarray(as_matrix(R_v))
        self.x_hat = as_vector(x0).copy()
        self.P = np.ascontiguousarray(as_matrix(P0), dtype=float).copy()
        n, n_w, n_v = self.x_hat.size, self.Q_w.shape[0], self.R_v.shape[0]
        self.Wm, self.Wc, self.gamma = unscented_weights(n + n_w + n_v, alpha, beta, kappa)
        self.gain = self._no_gain = np.zeros((n, n_v))
        # Prior points of x0, P0, used unpropagated by the first update(y_0).
        self._X_x, self._X_v, status, jitter = prior_points(
            self.x_hat, self.P, self.Q_w, self.R_v, self.gamma
        )
        raise_for_points(status, jitter, self.name)

    def load(self, u: ArrayLike) -> None:
        """Call both kernels once on the prior and input `u` (results discarded, the state
        unchanged): numba compiles them or loads its cache here, outside the timed steps."""
        y0 = np.zeros(self.R_v.shape[0])
        self._update(
            self.x_hat, self.P, self._X_x, self._X_v, y0, self.Wm, self.Wc, *self._update_args
        )
        self._predict(
            self.x_hat, self.P, as_vector(u), self.Q_w, self.R_v, self.Wm, self.Wc, self.gamma,
            *self._predict_args,
        )  # fmt: skip

    def update(self, y: ArrayLike) -> None:
        """Measurement update (5.37)-(5.43); skipped (gain zero) if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = self._no_gain
            return
        # (5.37): h receives the measurement-noise sigma points X^v (in the kernel); the
        # printed observation map (5.30) passes the process-noise points X^w, a typo.
        self.x_hat, self.P, self.gain = self._update(
            self.x_hat, self.P, self._X_x, self._X_v, y, self.Wm, self.Wc, *self._update_args
        )

    def predict(self, u: ArrayLike) -> None:
        """Draw sigma points and propagate them through f (5.31)-(5.36)."""
        x, P, X_x, X_v, status, jitter = self._predict(
            self.x_hat, self.P, as_vector(u), self.Q_w, self.R_v, self.Wm, self.Wc, self.gamma,
            *self._predict_args,
        )  # fmt: skip
        raise_for_points(status, jitter, self.name)
        self.x_hat, self.P, self._X_x, self._X_v = x, P, X_x, X_v


class AdditiveUKF:
    """UKF for additive noise x+ = fx(x, u) + w, y = hx(x) + v, n-dim sigma points.

    Merwe scaled sigma points with lambda = alpha^2 (n + kappa) - n (weights 5.27 with
    L = n). ``predict(u_k)`` propagates the points of x_hat_{k|k}, P_{k|k} and adds Q;
    ``update(y_k)`` redraws the points from the prior x_hat_{k|k-1}, P_{k|k-1} and adds
    R, as filterpy >= 2.0 ``UnscentedKalmanFilter`` does.

    Parameters
    ----------
    fx, hx : callable
        ``fx(x, u) -> x_next`` and ``hx(x) -> y`` on single 1-D points.
    Q, R : array_like
        Additive process and measurement noise covariances.
    x0, P0 : array_like
        Prior mean and covariance.
    alpha, beta, kappa : float
        Sigma-point parameters.
    """

    name = "AdditiveUKF"

    def __init__(
        self,
        fx: Callable[[FloatArray, FloatArray], ArrayLike],
        hx: Callable[[FloatArray], ArrayLike],
        Q: ArrayLike,
        R: ArrayLike,
        x0: ArrayLike,
        P0: ArrayLike,
        alpha: float,
        beta: float,
        kappa: float,
    ) -> None:
        self.fx, self.hx = fx, hx
        self.Q = as_matrix(Q)
        self.R = as_matrix(R)
        self.x_hat = as_vector(x0).copy()
        self.P = as_matrix(P0).copy()
        self.Wm, self.Wc, self.gamma = unscented_weights(self.x_hat.size, alpha, beta, kappa)
        self.gain = np.zeros((self.x_hat.size, self.R.shape[0]))

    def update(self, y: ArrayLike) -> None:
        """Measurement update from sigma points of the prior; skipped if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = np.zeros_like(self.gain)
            return
        X = sigma_points(self.x_hat, self.P, self.gamma, self.name)
        Y = np.array([as_vector(self.hx(xi)) for xi in X])
        y_hat, P_yy = _mean_cov(Y, self.Wm, self.Wc)
        self.x_hat, self.P, self.gain = _kalman_update(
            self.x_hat, self.P, X - self.x_hat, Y - y_hat, self.Wc, P_yy + self.R, y - y_hat
        )

    def predict(self, u: ArrayLike) -> None:
        """Propagate sigma points of the posterior through fx and add Q."""
        u = as_vector(u)
        X = sigma_points(self.x_hat, self.P, self.gamma, self.name)
        X_f = np.array([as_vector(self.fx(xi, u)) for xi in X])
        self.x_hat, P = _mean_cov(X_f, self.Wm, self.Wc)
        self.P = symmetrise(P + self.Q)

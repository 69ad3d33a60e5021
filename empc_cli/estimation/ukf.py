"""Unscented Kalman filters, thesis section 5.2.2, eqs (5.27)-(5.43).

Sigma points are stored as rows: an array of shape (2L + 1, L), row i is the point
X^(i) of (5.32).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import block_diag
from scipy.linalg.lapack import dpotrf

from .kalman import FloatArray, as_matrix, as_vector, measurement_missing, symmetrise

# Relative diagonal jitter added when the Cholesky factorisation first fails.
_JITTER = 1e-9


class SigmaPointError(FloatingPointError):
    """The covariance of a UKF has no Cholesky factor (not positive definite)."""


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
        raise SigmaPointError(f"{name}: covariance has non-finite entries")
    factor, info = dpotrf(P, lower=1, clean=1)
    if info == 0:
        return factor
    P_sym = symmetrise(P)
    jitter = _JITTER * max(float(np.max(np.abs(np.diag(P_sym)))), np.finfo(float).tiny)
    factor, info = dpotrf(P_sym + jitter * np.eye(P.shape[0]), lower=1, clean=1)
    if info != 0:
        raise SigmaPointError(
            f"{name}: covariance is not positive definite (Cholesky failed after "
            f"symmetrising and adding jitter {jitter:.1e})"
        )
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

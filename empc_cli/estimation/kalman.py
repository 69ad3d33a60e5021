"""Linear Kalman filter, thesis section 5.2, eqs (5.9)-(5.17)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def symmetrise(P: FloatArray) -> FloatArray:
    """Return the symmetric part (P + P') / 2 of a square matrix."""
    return 0.5 * (P + P.T)


def as_vector(a: ArrayLike) -> FloatArray:
    """Return `a` as a 1-D float array (scalars become length-1 vectors); a 1-D float array
    is returned as it is (the per-step call of the filters, ~1.5 us less)."""
    if type(a) is np.ndarray and a.ndim == 1 and a.dtype == np.float64:
        return a
    return np.atleast_1d(np.asarray(a, dtype=float)).ravel()


def as_matrix(a: ArrayLike) -> FloatArray:
    """Return `a` as a 2-D float array (scalars become 1x1 matrices); a 2-D float array is
    returned as it is."""
    if type(a) is np.ndarray and a.ndim == 2 and a.dtype == np.float64:
        return a
    return np.atleast_2d(np.asarray(a, dtype=float))


def measurement_missing(y: FloatArray) -> bool:
    """True if any entry of the 1-D `y` is NaN: the measurement update is skipped (by
    ``math.isnan`` of its few floats: 0.2 us a call, against 1.5 us for ``np.isnan(y).any()``
    and ~3 us for ``np.any``)."""
    return any(map(math.isnan, y.tolist()))


class KalmanFilter:
    """Kalman filter for x+ = A x + B u + G w, y = C x + v, eqs (5.9)-(5.10).

    Per step: ``update(y_k)`` (filtering, eqs 5.15-5.17), read ``x_hat``, ``P``,
    ``gain``, then ``predict(u_k)`` (eqs 5.13-5.14). ``A``, ``B``, ``C``, ``G`` may be
    reassigned between steps (time-varying model).

    Parameters
    ----------
    A, B, C : array_like
        System matrices, shapes (n, n), (n, m), (p, n).
    Q_w, R_v : array_like
        Process and measurement noise covariances (5.11).
    x0, P0 : array_like
        Prior mean and covariance x_hat_{0|-1}, P_{0|-1} (5.12).
    G : array_like, optional
        Noise input matrix, identity (n, n) if omitted.
    """

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        C: ArrayLike,
        Q_w: ArrayLike,
        R_v: ArrayLike,
        x0: ArrayLike,
        P0: ArrayLike,
        G: ArrayLike | None = None,
    ) -> None:
        self.A = as_matrix(A)
        self.B = as_matrix(B)
        self.C = as_matrix(C)
        n = self.A.shape[0]
        self.G = np.eye(n) if G is None else as_matrix(G)
        self.Q_w = as_matrix(Q_w)
        self.R_v = as_matrix(R_v)
        self.x_hat = as_vector(x0).copy()
        self.P = as_matrix(P0).copy()
        self.gain = np.zeros((n, self.R_v.shape[0]))

    def update(self, y: ArrayLike) -> None:
        """Filtering step (5.15)-(5.17); skipped (gain zero) if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = np.zeros_like(self.gain)
            return
        C, P = self.C, self.P
        S = C @ P @ C.T + self.R_v
        K = np.linalg.solve(S.T, (P @ C.T).T).T  # (5.15)
        self.x_hat = self.x_hat + K @ (y - C @ self.x_hat)  # (5.16)
        self.P = symmetrise((np.eye(P.shape[0]) - K @ C) @ P)  # (5.17)
        self.gain = K

    def predict(self, u: ArrayLike) -> None:
        """Prediction step (5.13)-(5.14) with input `u`."""
        A, G = self.A, self.G
        self.x_hat = A @ self.x_hat + self.B @ as_vector(u)  # (5.13)
        self.P = symmetrise(A @ self.P @ A.T + G @ self.Q_w @ G.T)  # (5.14)

    def steady_state_gain(self) -> FloatArray:
        """Stationary filter gain K = P C'(C P C' + R)^-1 of (5.15).

        P is the a-priori solution of the DARE (scipy ``solve_discrete_are``) for the
        current ``A``, ``C``, ``G``; this is the filter gain, not python-control's
        ``dlqe`` predictor gain A K.
        """
        return self.steady_state()[0]

    def steady_state(self) -> tuple[FloatArray, FloatArray]:
        """:meth:`steady_state_gain` and the a-priori DARE solution P it is computed from."""
        C = self.C
        GQG = self.G @ self.Q_w @ self.G.T
        if self.A.shape == (1, 1) and C.shape == (1, 1):  # the same on every CPU (LAPACK's
            # QZ is not): chapter 4's scalar plant, whose loop amplifies its last bits
            P = np.array([[scalar_dare(self.A[0, 0], C[0, 0], GQG[0, 0], self.R_v[0, 0])]])
        else:
            from scipy.linalg import solve_discrete_are  # ~0.15 s to import: only when used

            P = solve_discrete_are(self.A.T, C.T, GQG, self.R_v)
        S = C @ P @ C.T + self.R_v
        return np.linalg.solve(S.T, (P @ C.T).T).T, P


def scalar_dare(a: float, c: float, q: float, r: float) -> float:
    """Stabilising solution P >= 0 of the scalar filter DARE ``P = a^2 P - a^2 c^2 P^2 / (c^2
    P + r) + q`` (``r > 0``, ``q >= 0``): the positive root of ``c^2 P^2 + b P - q r = 0``,
    ``b = r (1 - a^2) - q c^2``, in the form without cancellation (tests/test_estimators.py
    checks it against scipy's ``solve_discrete_are``)."""
    if c == 0.0:  # nothing measured: P = a^2 P + q
        return q / (1.0 - a * a) if abs(a) < 1.0 else float("inf")
    b = r * (1.0 - a * a) - q * c * c
    root = math.sqrt(b * b + 4.0 * c * c * q * r)
    return 2.0 * q * r / (b + root) if b > 0.0 else (root - b) / (2.0 * c * c)

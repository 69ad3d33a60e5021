"""Bootstrap particle filter (sequential importance resampling), beyond the thesis.

Thesis section 5.5 leaves Monte-Carlo filters aside for their cost; this filter lets the
section 5.4 loop measure that cost. Prior (5.28) sampled once, proposal = the transition
f(x, u, w) with w ~ N(0, Q_w) (5.18a), weights multiplied by the likelihood of y under
y = h(x, 0) + v, v ~ N(0, R_v) (additive measurement noise, as in 5.61b), systematic
resampling when the effective sample size falls below ``resample_threshold * N``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .jitable import kalman_gain, symmetrise
from .kalman import FloatArray, as_matrix, as_vector, measurement_missing

# f(X, u, W) -> X_next and h(X, V) -> Y on particles stacked as rows, shape (N, n).
BatchTransitionFn = Callable[[FloatArray, FloatArray, FloatArray], ArrayLike]
BatchMeasurementFn = Callable[[FloatArray, FloatArray], ArrayLike]


def systematic_resample(weights: FloatArray, rng: np.random.Generator) -> np.ndarray:
    """Indices of a systematic resample: one uniform offset, N evenly spaced points.

    Parameters
    ----------
    weights : ndarray
        Normalised weights, length N.
    rng : numpy.random.Generator
        Source of the single uniform offset.

    Returns
    -------
    ndarray
        N particle indices; index i appears floor or ceil of N w_i times.
    """
    return _systematic_indices(np.ascontiguousarray(weights, dtype=float), rng.random())


@njit(cache=True)
def _systematic_indices(weights: np.ndarray, offset: float) -> np.ndarray:
    """For each position (offset + j) / N, the first i with cumsum(weights)[i] > position.

    The same numbers as ``np.searchsorted(np.cumsum(weights), positions, side="right")``
    (the reference, tests/test_particle_filter.py), by one walk along the sorted positions
    (compiled: numpy's searchsorted and the fancy-indexing around it cost ~50 us per resample
    of 1000 particles).
    """
    n = weights.size
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0  # guard against round-off leaving the last position uncovered
    idx = np.empty(n, dtype=np.int64)
    i = 0
    for j in range(n):
        position = (offset + j) / n
        # i < n - 1: a position rounded up to 1.0 takes the last particle (searchsorted
        # would return the out-of-range index n)
        while i < n - 1 and cumulative[i] <= position:
            i += 1
        idx[j] = i
    return idx


@njit(cache=True)
def reweight(
    particles: np.ndarray,
    weights: np.ndarray,
    x_hat: np.ndarray,
    Y: np.ndarray,
    y: np.ndarray,
    R_v: np.ndarray,
    R_inv: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The measurement update's numbers: (new normalised weights, reported gain).

    Weights times the Gaussian likelihood of ``y`` given the particles' predicted
    measurements ``Y`` (rows), shifted by the largest log weight before exp (a weight that
    underflowed to 0 stays 0); the gain is cov(x, y) cov(y)^-1 of the prior particles (one
    measurement: cov(y) is 1 x 1 and the solve a division, :func:`kalman_gain`). Compiled
    (numba, cached) from these numpy lines; ``reweight.py_func`` runs them as numpy, the
    tests' reference.
    """
    y_mean = weights @ Y
    dx, dy = particles - x_hat, Y - y_mean
    P_xy = (dx.T * weights) @ dy
    P_yy = (dy.T * weights) @ dy + R_v
    gain = kalman_gain(P_xy, P_yy)
    innov = y - Y
    log_lik = -0.5 * np.sum((innov @ R_inv) * innov, axis=1)
    log_w = np.log(weights) + log_lik
    log_w -= np.max(log_w)
    w = np.exp(log_w)
    return w / np.sum(w), gain


@njit(cache=True)
def weighted_moments(weights: np.ndarray, particles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and covariance (symmetrised) of the particle rows; compiled, and
    ``weighted_moments.py_func`` the numpy reference."""
    x_hat = weights @ particles
    dev = particles - x_hat
    P = (dev.T * weights) @ dev
    return x_hat, symmetrise(P)


@njit(cache=True)
def measurement_update(
    particles: np.ndarray,
    weights: np.ndarray,
    Y: np.ndarray,
    y: np.ndarray,
    R_v: np.ndarray,
    R_inv: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
    """One compiled call per update: the prior mean, :func:`reweight`, the effective sample
    size 1 / sum w_i^2 and the posterior moments (new weights, gain, ESS, x_hat, P).

    The prior's covariance is not needed (:func:`reweight` takes its mean only); the
    posterior moments are those of the reweighted cloud, recomputed by the caller when it
    resamples. ``measurement_update.py_func``: the same lines as numpy, the tests' reference.
    """
    x_prior = weights @ particles  # the mean of weighted_moments, the same product
    w, gain = reweight(particles, weights, x_prior, Y, y, R_v, R_inv)
    ess = 1.0 / np.sum(w * w)
    x_hat, P = weighted_moments(w, particles)
    return w, gain, ess, x_hat, P


class ParticleFilter:
    """Bootstrap particle filter with the KF/EKF/UKF interface.

    Per step: ``update(y_k)`` (reweight by the Gaussian likelihood, resample if
    ESS < threshold N; skipped if `y` has a NaN), read ``x_hat`` (weighted mean),
    ``P`` (weighted covariance), ``gain``, then ``predict(u_k)`` (propagate every
    particle with its own process-noise draw). ``gain`` has no role in a particle
    filter; it is reported as the linear-regression gain cov(x, y) cov(y)^-1 of the
    prior particles (the gain a Kalman update (5.24) would use for this cloud), so the
    traces stay comparable with the EKF/UKF.

    Parameters
    ----------
    f, h : callable
        ``f(X, u, W)`` and ``h(X, V)`` vectorised over particle rows (N, n).
    Q_w, R_v : array_like
        Process and measurement noise covariances.
    x0, P0 : array_like
        Gaussian prior mean and covariance, sampled once.
    n_particles : int
        Particle count N.
    resample_threshold : float
        Resample when the effective sample size 1 / sum w_i^2 drops below this
        fraction of N (1.0: resample at every update).
    rng : numpy.random.Generator
        The filter's own seeded generator (prior, process noise, resampling).
    constrain : callable, optional
        ``constrain(X) -> X`` applied to the particle rows after the prior draw and after
        each propagation (e.g. a projection onto a physical region); None: no constraint.
    """

    name = "ParticleFilter"

    def __init__(
        self,
        f: BatchTransitionFn,
        h: BatchMeasurementFn,
        Q_w: ArrayLike,
        R_v: ArrayLike,
        x0: ArrayLike,
        P0: ArrayLike,
        n_particles: int,
        resample_threshold: float,
        rng: np.random.Generator,
        constrain: Callable[[FloatArray], FloatArray] | None = None,
    ) -> None:
        if n_particles < 2:
            raise ValueError(f"n_particles must be >= 2, got {n_particles}")
        if not 0.0 < resample_threshold <= 1.0:
            raise ValueError(f"resample_threshold must be in (0, 1], got {resample_threshold}")
        self.f, self.h = f, h
        self.Q_w, self.R_v = as_matrix(Q_w), as_matrix(R_v)
        self.n_particles, self.resample_threshold, self.rng = n_particles, resample_threshold, rng
        self._R_inv = np.linalg.inv(self.R_v)
        self._Q_chol = np.linalg.cholesky(self.Q_w)
        # a diagonal Q_w: the draws times the standard deviations, the same numbers as the
        # product with the diagonal factor (its zeros add exact zeros), without the matmul;
        # one sd per draw (N x n, the draws' shape: numpy's broadcast of a length-n row over
        # N rows costs 4x the elementwise product)
        sd = np.diag(self._Q_chol)
        diagonal = not np.any(self._Q_chol - np.diag(sd))
        self._Q_sd = np.tile(sd, (n_particles, 1)) if diagonal else None
        self.constrain = constrain
        x0 = as_vector(x0)
        self._V0 = np.zeros((1, self.R_v.shape[0]))  # h's noise argument, zero
        self.particles = self._constrained(
            rng.multivariate_normal(x0, as_matrix(P0), size=n_particles)
        )
        self.weights = np.full(n_particles, 1.0 / n_particles)
        # compile or load the kernels before the first step
        _systematic_indices(self.weights, 0.5)
        y0 = np.zeros(self.R_v.shape[0])
        measurement_update(self.particles, self.weights, np.zeros((n_particles, y0.size)), y0,
                           self.R_v, self._R_inv)  # fmt: skip
        self.resample_count = 0
        self.gain = np.zeros((x0.size, self.R_v.shape[0]))
        self._x_hat: FloatArray | None = None  # moments of the cloud, computed when first read
        self._P: FloatArray | None = None
        self._moments()  # the prior's; and weighted_moments compiled or loaded before step 1

    def _constrained(self, X: FloatArray) -> FloatArray:
        return X if self.constrain is None else np.asarray(self.constrain(X), dtype=float)

    def _moments(self) -> None:
        self._x_hat, self._P = weighted_moments(self.weights, self.particles)

    @property
    def x_hat(self) -> FloatArray:
        """Weighted mean of the particles (the stored array: a caller's projection of it,
        as the PBR loop's, holds until the next update or prediction)."""
        if self._x_hat is None:
            self._moments()
        return self._x_hat  # type: ignore[return-value]

    @property
    def P(self) -> FloatArray:
        """Weighted covariance of the particles."""
        if self._P is None:
            self._moments()
        return self._P  # type: ignore[return-value]

    @property
    def ess(self) -> float:
        """Effective sample size 1 / sum w_i^2 of the current weights."""
        return float(1.0 / (self.weights**2).sum())  # the method: same sum, no wrapper

    def update(self, y: ArrayLike) -> None:
        """Reweight by p(y | x_i), resample if the ESS is low; skipped if `y` has a NaN."""
        y = as_vector(y)
        if measurement_missing(y):
            self.gain = np.zeros_like(self.gain)
            return
        Y = np.reshape(self.h(self.particles, self._V0), (self.n_particles, y.size))
        self.weights, self.gain, ess, self._x_hat, self._P = measurement_update(
            self.particles, self.weights, np.ascontiguousarray(Y, dtype=float), y, self.R_v,
            self._R_inv,
        )  # fmt: skip
        if ess < self.resample_threshold * self.n_particles:
            idx = systematic_resample(self.weights, self.rng)
            self.particles = self.particles[idx]
            self.weights = np.full(self.n_particles, 1.0 / self.n_particles)
            self.resample_count += 1
            self._moments()

    def predict(self, u: ArrayLike) -> None:
        """Propagate each particle through f with its own draw w_i ~ N(0, Q_w)."""
        W = self.rng.standard_normal((self.n_particles, self.Q_w.shape[0]))
        if self._Q_sd is None:
            W = W @ self._Q_chol.T
        else:
            np.multiply(W, self._Q_sd, out=W)
        X = np.asarray(self.f(self.particles, as_vector(u), W), dtype=float)
        self.particles = self._constrained(X.reshape(self.n_particles, -1))
        self._x_hat = self._P = None  # the next update takes the prior's mean itself

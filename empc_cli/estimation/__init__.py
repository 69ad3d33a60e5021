"""State estimators of thesis section 5.2 (KF, EKF, UKFs) and a particle filter, one interface.

Per step k the closed loop calls ``est.update(y_k)`` (skipped if y_k has a NaN), reads
``est.x_hat``, ``est.P``, ``est.gain``, then calls ``est.predict(u_k)``.
"""

from .ekf import CompiledEkf, ExtendedKalmanFilter, finite_difference_jacobian
from .kalman import KalmanFilter
from .particle import ParticleFilter
from .ukf import (
    AdditiveUKF,
    AugmentedUKF,
    CompiledUkf,
    SigmaPointError,
    sigma_points,
    unscented_weights,
)

__all__ = [
    "AdditiveUKF",
    "AugmentedUKF",
    "CompiledEkf",
    "CompiledUkf",
    "ExtendedKalmanFilter",
    "KalmanFilter",
    "ParticleFilter",
    "SigmaPointError",
    "finite_difference_jacobian",
    "sigma_points",
    "unscented_weights",
]

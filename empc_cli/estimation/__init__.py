"""State estimators of thesis section 5.2 (KF, EKF, UKFs) and a particle filter, one interface.

Per step k the closed loop calls ``est.update(y_k)`` (skipped if y_k has a NaN), reads
``est.x_hat``, ``est.P``, ``est.gain``, then calls ``est.predict(u_k)``.

Each name is imported from its module on first use: the AUV's EKF (numpy) does not pay for
the compiled filters' numba (~0.3 s of start-up, docs/performance.md).
"""

from importlib import import_module
from typing import Any

_HOMES = {
    "AdditiveUKF": "ukf",
    "AugmentedUKF": "ukf",
    "CompiledEkf": "ekf",
    "CompiledUkf": "ukf",
    "ExtendedKalmanFilter": "ekf",
    "KalmanFilter": "kalman",
    "ParticleFilter": "particle",
    "SigmaPointError": "ukf",
    "finite_difference_jacobian": "ekf",
    "sigma_points": "ukf",
    "unscented_weights": "ukf",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{_HOMES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])

"""Locally weakly unobservable scalar system, section 5.4, eqs (5.59)-(5.61).

Continuous time (5.59): x' = (0.1 x + 1) u, y = x^3. Its observability matrix (5.60) is
[3 x^2]: rank 0 at x = 0, so the system is not locally weakly observable at the origin,
which is exactly where the controller wants it. Euler with a 1 s step gives (5.61):

    x_{k+1} = x_k + (0.1 x_k + 1) u_k + w_k,    y_k = x_k^3 + v_k.

f, h and their Jacobians are ``register_jitable``: plain numpy when called from Python, and
compiled from the same source inside the NMPC's compiled cost and the compiled EKF
(studies/unobservable/run.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable


@register_jitable
def f(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """State transition (5.61a)."""
    return x + (0.1 * x + 1.0) * u[0] + w


@register_jitable
def h(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Measurement (5.61b); x^3 as sign(x) |x|^3: numpy's power of a negative base takes a
    slow path (~90 against ~5 us for 1000 particles), the odd power is the same number."""
    return np.copysign(np.abs(x) ** 3, x) + v


@register_jitable
def jac_f_x(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.array([[1.0 + 0.1 * u[0]]])


@register_jitable
def jac_f_u(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([[0.1 * x[0] + 1.0]])


@register_jitable
def jac_f_w(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.eye(1)


@register_jitable
def jac_h_x(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dh/dx = 3 x^2: the observability matrix (5.60); zero at the origin."""
    return np.array([[3.0 * x[0] ** 2]])


@register_jitable
def jac_h_v(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.eye(1)


@dataclass
class UnobservablePlant:
    """The true plant (5.61) with additive Gaussian process and measurement noise."""

    var_w: float
    var_v: float

    def step(self, x: np.ndarray, u: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        return f(x, u, rng.normal(0.0, np.sqrt(self.var_w), size=1))

    def measure(self, x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        return h(x, rng.normal(0.0, np.sqrt(self.var_v), size=1))

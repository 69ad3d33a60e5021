"""Recursive least squares without forgetting (thesis sections 4.3 and 4.4).

Model ``y_k = phi_k' theta + e_k``. Per sample (forgetting factor 1)::

    K = P phi / (1 + phi' P phi)
    theta <- theta + K (y - phi' theta)
    P <- P - K phi' P

The thesis initialises ``theta_hat_0 = 0`` and ``P_0 = 1000 I`` (section 4.3) and, in the
set-point example, resets the covariance to ``P_0`` whenever the MPC model is updated
(text of Figure 4.5): :meth:`RLS.reset_covariance`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.control.pe import einsum_no_blas

FloatArray = NDArray[np.float64]


class RLS:
    """Least-squares estimate of ``theta`` updated one sample at a time."""

    def __init__(self, theta0: ArrayLike, P0: ArrayLike) -> None:
        self.theta = np.array(theta0, dtype=float).ravel()
        self.P0 = np.atleast_2d(np.asarray(P0, dtype=float)).copy()
        if self.P0.shape != (self.theta.size, self.theta.size):
            raise ValueError(f"P0 must be {self.theta.size}x{self.theta.size}")
        self.P = self.P0.copy()

    def update(self, phi: ArrayLike, y: float) -> None:
        """One RLS step with regressor ``phi`` and measurement ``y``."""
        phi = np.asarray(phi, dtype=float).ravel()
        # einsum, not matmul: no BLAS, the same numbers under every BLAS kernel (chapter 4's
        # loop amplifies a last-bit difference; empc_cli/control/pe.py)
        Pphi = einsum_no_blas("ij,j->i", self.P, phi)
        K = Pphi / (1.0 + einsum_no_blas("i,i->", phi, Pphi))
        self.theta = self.theta + K * (float(y) - einsum_no_blas("i,i->", phi, self.theta))
        self.P = self.P - K[:, None] * Pphi  # np.outer(K, Pphi), without its wrapper
        self.P = 0.5 * (self.P + self.P.T)

    def reset_covariance(self) -> None:
        """Covariance resetting: ``P <- P_0`` (keeps the estimate)."""
        self.P = self.P0.copy()

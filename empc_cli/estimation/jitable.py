"""The Kalman equations of :mod:`.kalman` and :mod:`.ekf` made callable inside numba kernels.

``register_jitable`` leaves each function as it is (plain numpy when called from Python) and
lets a numba kernel compile it in. It is applied here, not where the functions are written,
so that the EKF alone (the AUV's, on numpy and CasADi) imports no numba (~0.3 s of start-up,
docs/performance.md): the compiled filters (:mod:`.ukf`, :mod:`.particle`, the chapter 5
studies' kernels) import the equations from this module.
"""

from numba.extending import register_jitable

from .ekf import kalman_gain, predicted_covariance, update_equations
from .kalman import symmetrise

__all__ = ["kalman_gain", "predicted_covariance", "symmetrise", "update_equations"]

for _equation in (symmetrise, kalman_gain, update_equations, predicted_covariance):
    register_jitable(_equation)

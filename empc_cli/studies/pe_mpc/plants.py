"""Plants of chapter 4: FIR plant of section 4.3 and the scalar integrator of section 4.4."""

from __future__ import annotations

import bisect

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.control.pe import einsum_no_blas

FloatArray = NDArray[np.float64]


class FIRPlant:
    """``y_k = theta(k)' [u_{k-1}, ..., u_{k-N}] + v_k`` (strictly causal (2.12)/(4.31b)).

    The state is the past N inputs. ``theta(k)`` is piecewise constant: ``thetas[i]``
    from step ``change_steps[i]`` on (``change_steps[0] = 0``), modelling the plant change.
    """

    def __init__(self, change_steps: list[int], thetas: ArrayLike, var_v: float) -> None:
        self.change_steps = [int(s) for s in change_steps]
        self.thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        if self.change_steps[0] != 0 or len(self.change_steps) != len(self.thetas):
            raise ValueError("need one theta per change step, the first at step 0")
        self.sd_v = float(np.sqrt(var_v))

    def theta(self, k: int) -> FloatArray:
        return self.thetas[bisect.bisect_right(self.change_steps, k) - 1]

    def measure(self, x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        y = einsum_no_blas("i,i->", self.theta(k), x)  # not BLAS (same numbers on every CPU)
        return np.array([y + self.sd_v * rng.standard_normal()])

    def step(self, x: FloatArray, u: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        return np.concatenate([np.atleast_1d(u)[:1], x[:-1]])


class ScalarPlant:
    """``x+ = A x + B u + w, y = x + v`` of section 4.4 (A = 1, B = 0.5)."""

    def __init__(self, A: float, B: float, var_w: float, var_v: float) -> None:
        self.A, self.B = float(A), float(B)
        self.sd_w, self.sd_v = float(np.sqrt(var_w)), float(np.sqrt(var_v))

    def theta(self, k: int) -> FloatArray:
        """True ARMA parameters ``[a, b]`` of (4.34)."""
        return np.array([self.A, self.B])

    def measure(self, x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        return x + self.sd_v * rng.standard_normal(1)

    def step(self, x: FloatArray, u: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        return self.A * x + self.B * np.atleast_1d(u)[:1] + self.sd_w * rng.standard_normal(1)

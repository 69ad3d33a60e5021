"""Photobioreactor of section 5.3: biomass X and inorganic carbon TIC, eqs (5.44)-(5.52).

Units (one consistent reading, see experiments/pbr.toml): time in h, X in 1e9 cell/l, TIC in
mol/l, F in l/h, V in l, light in uE m^-2 s^-1, PCO2 in atm. The printed (5.44b) is garbled;
the reading whose units close is

    dTIC/dt = D TIC_in - D TIC - mu X / Y_XS - m X + kLa (CO2* - CO2),   D = F / V.

The exogenous input of one step is u = [F_in, I_in, pH, PCO2] (held over the step): the
thesis updates the model with measured pH, PCO2 and I_in when they are available (5.3.2).

Positivity: the light model (5.48)-(5.49) is invalid for small X (I_out > I_in, E < 0), so
the growth rate is evaluated at max(X, X_floor) with E clipped at 0, and growth and uptake
act on max(X, 0). The TIC mode is stiff (eigenvalue -4 to -10 1/h): one 0.5 h step is
integrated with classical RK4 over ``substeps`` sub-intervals (explicit Euler at 0.5 h is
unstable).

Evaluations of one map, each measured (docs/performance.md): :func:`rhs` and :func:`step` are
the scalar reference (plain Python floats, run as Python in the tests); numba compiles that
same source (``register_jitable``; compiled once per machine, ``cache=True``):
:func:`transition_rows` steps every row of a set of filter states (the EKF's difference
quotients, the UKF's sigma points, the particle filter's 1000 particles) with
:func:`step_rows`, the RK4 of :func:`step` taken stage by stage over all rows;
:func:`transition_jacobian` is the EKF's step and central-difference Jacobian in one call;
:func:`trajectory` is the compiled step along an input sequence (the surrogate's truth);
:func:`ekf_update` / :func:`ekf_predict` are the EKF's two steps, each one compiled call, and
:func:`ukf_update` / :func:`ukf_predict` the UKF's (with the numba :func:`transition_rows`).
:func:`transition_rows_simd` is :func:`transition_rows` by the C kernel ``_rk4_simd.c`` (the
same operations but for three last-ulp rewritings listed in its header, libmvec's vector exp
and log; built by setup.py, numba where it was not).
Tests hold them to the Python :func:`step` to 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numba.extending import register_jitable

from empc_cli.estimation.jitable import predicted_covariance, update_equations
from empc_cli.estimation.ukf import points_to_propagate, predicted_moments, unscented_update

try:  # the C kernel of the particle filters' map (setup.py builds it where gcc and libmvec are)
    from . import _rk4_simd
except ImportError:  # not built: transition_rows_simd falls back to the numba kernel
    _rk4_simd = None
ROWS_KERNEL = "numba" if _rk4_simd is None else "C + libmvec"  # printed by empc bench pbr


class PbrParams(NamedTuple):
    """Model constants in the units of the module docstring (a named tuple, so compiled
    code reads the same fields)."""

    E_opt: float  # uE s^-1 (1e9 cell)^-1 (Table 5.1)
    TIC_opt: float  # mol/l (Table 5.1, 12.93 mmol/l)
    C1: float  # - (Table 5.1)
    C2: float  # - (Table 5.1)
    K1: float  # mol/l (Table 5.2)
    K2: float  # mol/l (Table 5.2)
    kLa: float  # 1/h (Table 5.2)
    m: float  # mol (1e9 cell)^-1 h^-1 (Table 5.2, 0.004 mmol)
    Y_XS: float  # 1e9 cell per mol TIC (Table 5.2)
    H: float  # atm l/mol (Table 5.2)
    V: float  # l (section 5.3.1)
    A_r: float  # m^2 (section 5.3.1)
    X_in: float  # 1e9 cell/l in the feed (5.51)
    TIC_in: float  # mol/l in the feed
    X_floor: float  # 1e9 cell/l, lower guard of the light model

    @classmethod
    def from_config(cls, model: Mapping[str, Any]) -> PbrParams:
        """From the ``[model]`` table (TIC_opt and m are given in mmol there)."""
        return cls(
            E_opt=float(model["E_opt"]),
            TIC_opt=float(model["TIC_opt_mmol_per_l"]) * 1e-3,
            C1=float(model["C1"]),
            C2=float(model["C2"]),
            K1=float(model["K1"]),
            K2=float(model["K2"]),
            kLa=float(model["kLa"]),
            m=float(model["m_mmol"]) * 1e-3,
            Y_XS=float(model["Y_XS"]),
            H=float(model["H"]),
            V=float(model["V"]),
            A_r=float(model["A_r"]),
            X_in=float(model["X_in"]),
            TIC_in=float(model["TIC_in"]),
            X_floor=float(model["X_floor"]),
        )


@register_jitable
def carbonate_factor(pH: float, p: PbrParams) -> float:
    """TIC / CO2 = 1 + K1/[H+] + K1 K2/[H+]^2, eqs (5.46)-(5.47)."""
    h_ion = 10.0**-pH  # (5.47)
    return 1.0 + p.K1 / h_ion + p.K1 * p.K2 / h_ion**2


@register_jitable
def growth_rate(X: float, TIC: float, mu_max: float, I_in: float, p: PbrParams) -> float:
    """Specific growth rate mu (1/h), eqs (5.48)-(5.50), light model guarded at X_floor."""
    Xl = max(X, p.X_floor)
    I_out = p.C1 * I_in * Xl**p.C2  # (5.49)
    e = max((I_in - I_out) * p.A_r / (p.V * Xl), 0.0) / p.E_opt  # (5.48), E / E_opt
    s = max(TIC, 0.0) / p.TIC_opt
    return mu_max * e * math.exp(1.0 - e) * s * math.exp(1.0 - s)  # (5.50)


@register_jitable
def rhs(
    X: float,
    TIC: float,
    mu_max: float,
    u: tuple[float, float, float, float],
    cf: float,
    p: PbrParams,
) -> tuple[float, float]:
    """(dX/dt, dTIC/dt) of (5.44) with F_in = F_out (5.52; F = 0 is batch, 5.51);
    ``cf`` = :func:`carbonate_factor` of the step's pH (held over the step with u)."""
    F, I_in, _, PCO2 = u
    D = F / p.V
    mu = growth_rate(X, TIC, mu_max, I_in, p)
    Xp = max(X, 0.0)
    co2_star = PCO2 / p.H  # (5.45)
    co2 = TIC / cf  # (5.46)
    dX = D * p.X_in + mu * Xp - D * X  # (5.44a)
    dTIC = D * p.TIC_in - D * TIC - mu * Xp / p.Y_XS - p.m * Xp + p.kLa * (co2_star - co2)
    return dX, dTIC


@register_jitable
def step(
    X: float,
    TIC: float,
    mu_max: float,
    u: tuple[float, float, float, float],
    dt: float,
    substeps: int,
    p: PbrParams,
) -> tuple[float, float]:
    """State after ``dt`` hours with u held: RK4 over ``substeps`` sub-intervals (5.53a)."""
    h = dt / substeps
    cf = carbonate_factor(u[2], p)  # pH held over the step
    for _ in range(substeps):
        k1x, k1c = rhs(X, TIC, mu_max, u, cf, p)
        k2x, k2c = rhs(X + 0.5 * h * k1x, TIC + 0.5 * h * k1c, mu_max, u, cf, p)
        k3x, k3c = rhs(X + 0.5 * h * k2x, TIC + 0.5 * h * k2c, mu_max, u, cf, p)
        k4x, k4c = rhs(X + h * k3x, TIC + h * k3c, mu_max, u, cf, p)
        X += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        TIC += h / 6.0 * (k1c + 2.0 * k2c + 2.0 * k3c + k4c)
    return X, TIC


@register_jitable
def _params(a: np.ndarray) -> PbrParams:
    """:class:`PbrParams` from :func:`params_array` (inside compiled code)."""
    return PbrParams(
        a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7],
        a[8], a[9], a[10], a[11], a[12], a[13], a[14],
    )  # fmt: skip


def params_array(p: PbrParams) -> np.ndarray:
    """The constants as a float array, the form the filter kernels take (numba types an
    array argument in ~1 us, a 15-field named tuple in ~4 us: that is per call)."""
    return np.array(p, dtype=float)


@register_jitable
def step_rows(
    X: np.ndarray,
    TIC: np.ndarray,
    mu_max: np.ndarray,
    u: tuple[float, float, float, float],
    dt: float,
    substeps: int,
    p: PbrParams,
) -> None:
    """:func:`step` of every state (X[i], TIC[i], mu_max[i]), in place on X and TIC.

    The same RK4 arithmetic as :func:`step`, stage by stage over all states: each stage is
    a loop of independent :func:`rhs` calls, which the compiler overlaps (one state's RK4 is
    a serial chain of 20 pow/exp latencies; 1000 states one after the other took 2 ms, stage
    by stage 0.6 ms).
    """
    n = X.size
    h = dt / substeps
    cf = carbonate_factor(u[2], p)  # pH held over the step
    k1x, k1c = np.empty(n), np.empty(n)
    k2x, k2c = np.empty(n), np.empty(n)
    k3x, k3c = np.empty(n), np.empty(n)
    k4x, k4c = np.empty(n), np.empty(n)
    for _ in range(substeps):
        for i in range(n):
            k1x[i], k1c[i] = rhs(X[i], TIC[i], mu_max[i], u, cf, p)
        for i in range(n):
            k2x[i], k2c[i] = rhs(
                X[i] + 0.5 * h * k1x[i], TIC[i] + 0.5 * h * k1c[i], mu_max[i], u, cf, p
            )
        for i in range(n):
            k3x[i], k3c[i] = rhs(
                X[i] + 0.5 * h * k2x[i], TIC[i] + 0.5 * h * k2c[i], mu_max[i], u, cf, p
            )
        for i in range(n):
            k4x[i], k4c[i] = rhs(X[i] + h * k3x[i], TIC[i] + h * k3c[i], mu_max[i], u, cf, p)
        for i in range(n):
            X[i] += h / 6.0 * (k1x[i] + 2.0 * k2x[i] + 2.0 * k3x[i] + k4x[i])
            TIC[i] += h / 6.0 * (k1c[i] + 2.0 * k2c[i] + 2.0 * k3c[i] + k4c[i])


@njit(cache=True)
def transition_rows(
    Z: np.ndarray,
    W: np.ndarray,
    u: np.ndarray,
    dt: float,
    substeps: int,
    scale: np.ndarray,
    mu_max: float,
    params: np.ndarray,
) -> np.ndarray:
    """The filters' transition (5.53a-b) of every row of ``Z`` (compiled :func:`step_rows`).

    Rows are states in filter coordinates z = x / scale: [X, TIC] (mu_max the model's
    ``mu_max``) or [X, TIC, mu_max] (mu_max estimated, a random walk). Row i becomes
    step(z_i scale) / scale + w_i, with its mu_max column z_i + w_i; ``u`` the 4 inputs of
    the step (held), ``params`` from :func:`params_array`.
    """
    p = _params(params)
    n, k = Z.shape
    X, TIC, mu = np.empty(n), np.empty(n), np.full(n, mu_max)
    for i in range(n):
        X[i], TIC[i] = Z[i, 0] * scale[0], Z[i, 1] * scale[1]
        if k == 3:
            mu[i] = Z[i, 2] * scale[2]
    step_rows(X, TIC, mu, (u[0], u[1], u[2], u[3]), dt, substeps, p)
    out = np.empty((n, k))
    for i in range(n):
        out[i, 0] = X[i] / scale[0] + W[i, 0]
        out[i, 1] = TIC[i] / scale[1] + W[i, 1]
        if k == 3:
            out[i, 2] = Z[i, 2] + W[i, 2]
    return out


def transition_rows_simd(
    Z: np.ndarray,
    W: np.ndarray,
    u: np.ndarray,
    dt: float,
    substeps: int,
    scale: np.ndarray,
    mu_max: float,
    params: np.ndarray,
) -> np.ndarray:
    """:func:`transition_rows` by the C kernel ``_rk4_simd.c`` (the same arithmetic, but for
    three last-ulp rewritings listed in its header, with libmvec's vector exp and log; built by
    setup.py), or by :func:`transition_rows` itself where that extension was not built
    (:data:`ROWS_KERNEL` says which)."""
    if _rk4_simd is None:
        return transition_rows(Z, W, u, dt, substeps, scale, mu_max, params)
    Z, W = np.ascontiguousarray(Z, dtype=float), np.ascontiguousarray(W, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    out = np.empty(Z.shape)
    n, k = Z.shape
    _rk4_simd.transition_rows(Z, W, u, dt, substeps, scale, mu_max, params, out, n, k)
    return out


@njit(cache=True)
def transition_jacobian(
    z: np.ndarray,
    u: np.ndarray,
    dt: float,
    substeps: int,
    scale: np.ndarray,
    mu_max: float,
    fd_step: float,
    params: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`transition_rows` of one state ``z`` without noise and its Jacobian df/dz by
    central differences of step ``fd_step`` (the EKF's (5.20)-(5.21)), in one call."""
    n = z.size
    Z = np.empty((2 * n + 1, n))
    for i in range(2 * n + 1):
        Z[i] = z
    for j in range(n):
        Z[j, j] = z[j] + fd_step
        Z[n + j, j] = z[j] - fd_step
    rows = transition_rows(Z, np.zeros((2 * n + 1, n)), u, dt, substeps, scale, mu_max, params)
    A = np.empty((n, n))
    for j in range(n):
        for r in range(n):
            A[r, j] = (rows[j, r] - rows[n + j, r]) / (2.0 * fd_step)
    return rows[2 * n].copy(), A


@njit(cache=True)
def ekf_predict(
    z: np.ndarray,
    P: np.ndarray,
    u: np.ndarray,
    dt: float,
    substeps: int,
    scale: np.ndarray,
    mu_max: float,
    fd_step: float,
    params: np.ndarray,
    Q_w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The EKF's prediction (5.20)-(5.22) in one call: :func:`transition_jacobian` and
    ``estimation.ekf.predicted_covariance`` with G = df/dw = I (additive noise)."""
    z_next, A = transition_jacobian(z, u, dt, substeps, scale, mu_max, fd_step, params)
    return z_next, predicted_covariance(A, P, np.eye(z.size), Q_w)


@njit(cache=True)
def ekf_update(
    z: np.ndarray, P: np.ndarray, y: np.ndarray, R_v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The EKF's update (5.23)-(5.26) in one call, ``estimation.ekf.update_equations`` for
    y = TIC + v (5.53c): C = dh/dz picks TIC, L = dh/dv = 1."""
    n = z.size
    C = np.zeros((1, n))
    C[0, 1] = 1.0
    return update_equations(z, P, y - z[1:2], C, np.eye(1), R_v, np.eye(n))


@njit(cache=True)
def ukf_predict(
    z: np.ndarray,
    P: np.ndarray,
    u: np.ndarray,
    Q_w: np.ndarray,
    R_v: np.ndarray,
    Wm: np.ndarray,
    Wc: np.ndarray,
    gamma: float,
    dt: float,
    substeps: int,
    scale: np.ndarray,
    mu_max: float,
    params: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, float]:
    """The UKF's prediction (5.31)-(5.36) in one call (``estimation.ukf.CompiledUkf``): the
    augmented points, :func:`transition_rows` of their x and w blocks (5.53a-b), the mean and
    the symmetrised covariance; with the propagated x rows and the v rows, kept for the
    update, and the draw's status (``estimation.ukf.augmented_sigma_points``)."""
    Z, W, rows, V, status, jitter = points_to_propagate(z, P, Q_w, R_v, gamma)  # (5.31)-(5.33)
    F = transition_rows(Z, W, u, dt, substeps, scale, mu_max, params)  # (5.34)
    mean, cov, Z_next = predicted_moments(F, rows, Wm, Wc)  # (5.35), (5.36)
    return mean, cov, Z_next, V, status, jitter


@njit(cache=True)
def ukf_update(
    z: np.ndarray,
    P: np.ndarray,
    Z: np.ndarray,
    V: np.ndarray,
    y: np.ndarray,
    Wm: np.ndarray,
    Wc: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The UKF's update (5.37)-(5.43) in one call: y = TIC + v (5.53c) of the kept points, then
    ``estimation.ukf.unscented_update``."""
    return unscented_update(z, P, Z, Z[:, 1:2] + V, y, Wm, Wc)  # (5.37): h(X^x, X^v)


@njit(cache=True)
def trajectory(
    x0: np.ndarray, mu_max: float, U: np.ndarray, dt: float, substeps: int, p: PbrParams
) -> np.ndarray:
    """States x_0..x_T (rows [X, TIC]) under the inputs U (T rows), :func:`step` compiled."""
    x = np.empty((U.shape[0] + 1, 2))
    x[0, 0], x[0, 1] = x0[0], x0[1]
    for k in range(U.shape[0]):
        u = (U[k, 0], U[k, 1], U[k, 2], U[k, 3])
        x[k + 1, 0], x[k + 1, 1] = step(x[k, 0], x[k, 1], mu_max, u, dt, substeps, p)
    return x


def equilibrium_tic(pH: float, PCO2: float, p: PbrParams) -> float:
    """TIC (mol/l) in equilibrium with the gas when X = 0 and F = 0: CO2 = CO2*."""
    return PCO2 / p.H * carbonate_factor(pH, p)

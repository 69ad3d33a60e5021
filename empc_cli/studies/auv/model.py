"""Two-dimensional AUV plant of Marafioti (2010), chapter 3, eqs (3.1)-(3.20).

State (3.18): x = [u, w, q, theta, kappa, x_f]
    u      surge speed (m/s), held at u0 unless ``surge = "dynamic"``
    w      heave speed (m/s), positive down (Fossen's convention, z down)
    q      pitch rate (rad/s), positive nose-up
    theta  pitch relative to the sea floor (rad), (3.14); not wrapped
    kappa  height above the floor minus the target altitude (m), (3.16)
    x_f    sea-floor filter state (rad/s), (3.13); d(theta*)/dt = -C_f x_f
Input: rudder (stern-plane) angle beta (rad), positive leading edge up (tail up, dive).
Disturbance: xi, unit-intensity white noise driving the floor filter (3.13a).
Measurement (3.17), (3.20): y = kappa + eta.

Readings of the printed equations (see docs/deviations.md, chapter 3):
- (3.11), (3.12) are moments M = z X - x Z with *signed* x-coordinates d_aw, D_ap
  (negative aft of the centre of gravity).
- (3.7): the printed -2.1 (eps + beta)^2 is not odd in the angle; ``crossflow = "abs"``
  reads it as -2.1 a|a| (crossflow drag), ``crossflow = "literal"`` keeps the print.
- (3.4): eps ignores the pitch-rate velocity at the fin; the fin's pitch damping is part
  of D_h.
- Surge: the thesis holds u at u0 ("constant forward speed", section 3.3). With
  ``surge = "held"`` u_dot = 0. ``surge = "dynamic"`` integrates row 1 of (3.1); the
  propeller speed nu is chosen so that thrust balances drag at u0, so the trim point is
  an equilibrium in both modes.
- The disturbance enters only through B_f xi, so the Jacobians do not depend on xi; they
  are the Jacobians of the zero-disturbance model the MPC predicts with.

Every function accepts one state x of shape (6,) or a batch of shape (N, 6) with beta of
shape (N,) or scalar (the LTV MPC linearises along its whole horizon in one call).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.errors import EmpcError

STATE_NAMES: tuple[str, ...] = ("u", "w", "q", "theta", "kappa", "x_f")
POSITION_NAMES: tuple[str, ...] = ("x_c", "z_c", "theta_c")
U, W, Q, THETA, KAPPA, X_F = range(6)
N_STATES = 6

MEASUREMENT_MATRIX: NDArray[np.float64] = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])  # C (3.20)
MEASUREMENT_MATRIX.flags.writeable = False

CROSSFLOW_COEFF = 2.1  # the 2.1 of (3.7), printed in the thesis
FIN_CENTRE_OF_PRESSURE_CHORDS = 0.2  # the 0.2 c_w of (3.11), printed in the thesis

SURGE_MODES = ("held", "dynamic")
CROSSFLOW_MODES = ("abs", "literal")

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AuvParams:
    """Vehicle, sea-floor and altimeter parameters (TOML tables [plant], [floor], [noise])."""

    # [plant]
    surge: str  # "held" (u_dot = 0, thesis) or "dynamic" (row 1 of (3.1))
    crossflow: str  # "abs": -2.1 a|a| in (3.7); "literal": -2.1 a^2
    water_density_kg_m3: float  # rho
    surge_speed_m_s: float  # u0
    mass_kg: float  # m
    pitch_inertia_kg_m2: float  # I_yy
    added_mass_surge_kg: float  # X_udot (negative)
    added_mass_heave_kg: float  # Z_wdot (negative)
    added_inertia_pitch_kg_m2: float  # M_qdot (negative)
    damping_matrix: tuple[tuple[float, float, float], ...]  # D_h of (3.1), multiplied by u
    fin_span_m: float  # b_w
    fin_chord_m: float  # c_w
    fin_zero_lift_drag: float  # C_xow
    fin_lift_slope_per_rad: float  # C_zow
    fin_x_m: float  # d_aw, signed x-coordinate of the fin stock (negative aft)
    propeller_diameter_m: float  # D_p
    thrust_coeffs: tuple[float, float, float, float]  # C_t0p, C_t1p, C_t2p, C_t3p
    propeller_normal_force_coeff: float  # C_n
    propeller_x_m: float  # D_ap, signed x-coordinate of the propeller (negative aft)
    propeller_speed_rev_s: float  # nu
    # [floor]
    filter_a_per_s: float  # A_f (3.13a)
    filter_b: float  # B_f (3.13a), rad s^-3/2 per unit-intensity noise
    filter_c: float  # C_f (3.13b)
    floor_seed: int  # seed of the one sea-floor noise sequence xi used by every run
    # [noise]
    altimeter_sd_m: float  # standard deviation of eta (3.17)

    def __post_init__(self) -> None:
        if self.surge not in SURGE_MODES:
            raise ValueError(f"surge must be one of {SURGE_MODES}, got {self.surge!r}")
        if self.crossflow not in CROSSFLOW_MODES:
            raise ValueError(f"crossflow must be one of {CROSSFLOW_MODES}, got {self.crossflow!r}")
        if not self.surge_speed_m_s > 0.0:
            raise ValueError("surge_speed_m_s must be positive: eps (3.4) needs forward speed")

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> AuvParams:
        """Build from a parsed experiment spec; reads only the [plant], [floor], [noise] tables.

        Raises ValueError naming the offending table or key when one is missing, unknown
        or of the wrong kind.
        """
        values: dict[str, Any] = {}
        for table, names in _TABLE_KEYS.items():
            if table not in spec:
                raise ValueError(f"missing table [{table}]")
            entries = spec[table]
            unknown = sorted(set(entries) - set(names))
            if unknown:
                raise ValueError(f"unknown key [{table}].{unknown[0]}")
            for name in names:
                if name not in entries:
                    raise ValueError(f"missing key [{table}].{name}")
                values[name] = _convert(table, name, entries[name])
        params = cls(**values)
        if min(params.inertia_diagonal) <= 0:  # M_I of (3.1) must be positive definite
            raise EmpcError(
                "plant: mass_kg - added_mass_surge_kg, mass_kg - added_mass_heave_kg and "
                "pitch_inertia_kg_m2 - added_inertia_pitch_kg_m2 must be > 0, got "
                + ", ".join(f"{v:g}" for v in params.inertia_diagonal)
            )
        return params

    @property
    def inertia_diagonal(self) -> tuple[float, float, float]:
        """Diagonal of M_I in (3.1): rigid body plus added mass."""
        return (
            self.mass_kg - self.added_mass_surge_kg,
            self.mass_kg - self.added_mass_heave_kg,
            self.pitch_inertia_kg_m2 - self.added_inertia_pitch_kg_m2,
        )


_FLOOR_KEYS = ("filter_a_per_s", "filter_b", "filter_c", "floor_seed")
_NOISE_KEYS = ("altimeter_sd_m",)
_TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "plant": tuple(f.name for f in fields(AuvParams) if f.name not in _FLOOR_KEYS + _NOISE_KEYS),
    "floor": _FLOOR_KEYS,
    "noise": _NOISE_KEYS,
}


def _convert(table: str, name: str, value: Any) -> Any:
    where = f"[{table}].{name}"
    if name in ("surge", "crossflow"):
        return value  # checked in AuvParams.__post_init__
    if name == "floor_seed":
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"{where} must be an integer, got {value!r}")
        return value
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{where} must be numeric, got {value!r}") from error
    if isinstance(value, bool) or not np.all(np.isfinite(array)):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    expected_shape = {"damping_matrix": (3, 3), "thrust_coeffs": (4,)}.get(name, ())
    if array.shape != expected_shape:
        raise ValueError(f"{where} must have shape {expected_shape}, got {array.shape}")
    if name == "damping_matrix":
        return tuple(tuple(float(entry) for entry in row) for row in array)
    if name == "thrust_coeffs":
        return tuple(float(entry) for entry in array)
    return float(array)


class _Fin(NamedTuple):
    """Rudder force terms (3.3)-(3.11) and their partial derivatives."""

    v2: Any  # v^2 (3.3)
    dynamic_pressure: Any  # 0.5 rho S_w v^2
    sin_beta: Any
    cos_beta: Any
    x_coeff: Any  # C_zsw sin(beta) + C_xsw cos(beta), (3.9)
    z_coeff: Any  # C_zsw cos(beta) - C_xsw sin(beta), (3.10)
    dx_coeff_dattack: Any
    dz_coeff_dattack: Any
    lever_x: Any  # x-coordinate of the fin centre of pressure, (3.11)
    lever_z: Any  # minus its z-coordinate, (3.11)
    force_x: Any  # u_cw11
    force_z: Any  # u_cw21
    moment: Any  # u_cw31


def _fin(u: Any, w: Any, beta: Any, p: AuvParams) -> _Fin:
    v2 = u * u + w * w
    attack = np.arcsin(w / np.sqrt(v2)) + beta
    lift_slope = p.fin_lift_slope_per_rad
    induced_drag = p.fin_chord_m * lift_slope**2 / (2.0 * math.pi * p.fin_span_m)
    cx = -p.fin_zero_lift_drag - induced_drag * attack * attack  # (3.6)
    dcx = -2.0 * induced_drag * attack
    if p.crossflow == "abs":
        cz = -lift_slope * attack - CROSSFLOW_COEFF * attack * np.abs(attack)  # (3.7), read
        dcz = -lift_slope - 2.0 * CROSSFLOW_COEFF * np.abs(attack)
    else:
        cz = -lift_slope * attack - CROSSFLOW_COEFF * attack * attack  # (3.7), as printed
        dcz = -lift_slope - 2.0 * CROSSFLOW_COEFF * attack
    sin_beta, cos_beta = np.sin(beta), np.cos(beta)
    dynamic_pressure = 0.5 * p.water_density_kg_m3 * p.fin_span_m * p.fin_chord_m * v2
    x_coeff = cz * sin_beta + cx * cos_beta
    z_coeff = cz * cos_beta - cx * sin_beta
    pressure_offset = FIN_CENTRE_OF_PRESSURE_CHORDS * p.fin_chord_m
    lever_x = pressure_offset * cos_beta + p.fin_x_m
    lever_z = pressure_offset * sin_beta
    force_x = dynamic_pressure * x_coeff  # (3.9)
    force_z = dynamic_pressure * z_coeff  # (3.10)
    return _Fin(
        v2=v2,
        dynamic_pressure=dynamic_pressure,
        sin_beta=sin_beta,
        cos_beta=cos_beta,
        x_coeff=x_coeff,
        z_coeff=z_coeff,
        dx_coeff_dattack=dcz * sin_beta + dcx * cos_beta,
        dz_coeff_dattack=dcz * cos_beta - dcx * sin_beta,
        lever_x=lever_x,
        lever_z=lever_z,
        force_x=force_x,
        force_z=force_z,
        moment=-force_z * lever_x - force_x * lever_z,  # (3.11), M = z X - x Z
    )


def _propeller_normal_gain(p: AuvParams) -> float:
    """rho |nu| D_p^3 C_n of (3.12): heave force per unit heave speed."""
    return (
        p.water_density_kg_m3
        * abs(p.propeller_speed_rev_s)
        * p.propeller_diameter_m**3
        * p.propeller_normal_force_coeff
    )


def propeller_thrust(u: ArrayLike, p: AuvParams) -> Any:
    """Thrust u_cp1 of (3.12), with advance ratio J_p of (3.5)."""
    nu, diameter = p.propeller_speed_rev_s, p.propeller_diameter_m
    advance = np.asarray(u) / abs(nu * diameter)
    c0, c1, c2, c3 = p.thrust_coeffs
    thrust_coeff = c0 + advance * (c1 + advance * (c2 + advance * c3))
    return p.water_density_kg_m3 * abs(nu) * nu * diameter**4 * thrust_coeff


def _propeller_thrust_du(u: Any, p: AuvParams) -> Any:
    nu, diameter = p.propeller_speed_rev_s, p.propeller_diameter_m
    advance = u / abs(nu * diameter)
    _, c1, c2, c3 = p.thrust_coeffs
    dthrust_coeff = c1 + advance * (2.0 * c2 + 3.0 * advance * c3)
    return p.water_density_kg_m3 * abs(nu) * nu * diameter**4 * dthrust_coeff / abs(nu * diameter)


def _hull(row: int, u: Any, w: Any, q: Any, p: AuvParams) -> Any:
    d0, d1, d2 = p.damping_matrix[row]
    return u * (d0 * u + d1 * w + d2 * q)


def _hull_du(row: int, u: Any, w: Any, q: Any, p: AuvParams) -> Any:
    """Partial derivative of ``_hull`` with respect to u."""
    d0, d1, d2 = p.damping_matrix[row]
    return 2.0 * d0 * u + d1 * w + d2 * q


def _states(x: ArrayLike) -> Array:
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or x.shape[-1] != N_STATES:
        raise ValueError(f"state must have shape ({N_STATES},) or (N, {N_STATES}), got {x.shape}")
    return x


def _surge_force(u: Any, w: Any, q: Any, fin: _Fin, p: AuvParams) -> Any:
    # (3.1) row 1: Coriolis -m q w, hull u D_h [u, w, q], fin (3.9), thrust (3.12)
    return -p.mass_kg * q * w + _hull(0, u, w, q, p) + fin.force_x + propeller_thrust(u, p)


def surge_force(x: ArrayLike, beta: ArrayLike, p: AuvParams) -> Any:
    """Net surge force of (3.1), row 1 (N): zero at trim when thrust balances drag at u0."""
    u, w, q = _states(x).T[:3]
    return _surge_force(u, w, q, _fin(u, w, beta, p), p)


def _rate_terms(
    u: Any, w: Any, q: Any, theta: Any, x_f: Any, xi: Any, fin: _Fin, p: AuvParams
) -> tuple[Any, ...]:
    """The six components of f (3.19a); elementwise, so they also build the CasADi model."""
    m11, m22, m33 = p.inertia_diagonal
    normal_gain = _propeller_normal_gain(p)
    if p.surge == "dynamic":
        u_dot = _surge_force(u, w, q, fin, p) / m11
    else:
        u_dot = 0.0 * u  # surge held at u0 (section 3.3)
    # (3.1) rows 2-3: Coriolis m q [-w, u, 0], hull u D_h [u, w, q], fin (3.10)-(3.11),
    # propeller normal force and its moment (3.12).
    w_dot = (p.mass_kg * q * u + _hull(1, u, w, q, p) + fin.force_z - normal_gain * w) / m22
    q_dot = (_hull(2, u, w, q, p) + fin.moment + normal_gain * p.propeller_x_m * w) / m33
    theta_dot = q + p.filter_c * x_f  # (3.15)
    kappa_dot = u * np.sin(theta) - w * np.cos(theta)  # (3.16)
    x_f_dot = p.filter_a_per_s * x_f + p.filter_b * xi  # (3.13a)
    return u_dot, w_dot, q_dot, theta_dot, kappa_dot, x_f_dot


def _rates(x: Array, beta: Any, xi: Any, fin: _Fin, p: AuvParams) -> Array:
    u, w, q, theta, _, x_f = x.T
    xdot = np.empty(np.broadcast_shapes(x.shape, np.shape(beta) + (N_STATES,)))
    terms = _rate_terms(u, w, q, theta, x_f, np.asarray(xi), fin, p)
    for i, term in enumerate(terms):
        xdot[..., i] = term
    return xdot


def dynamics(x: ArrayLike, beta: ArrayLike, xi: ArrayLike, p: AuvParams) -> Array:
    """Continuous-time state derivative f(x, beta, xi) of (3.19a)."""
    x = _states(x)
    return _rates(x, beta, xi, _fin(x.T[U], x.T[W], beta, p), p)


def _linearisation(x: Array, beta: Any, p: AuvParams) -> tuple[Array, Array, Array]:
    """f(x, beta, 0) and the analytic A = df/dx, B = df/dbeta, sharing the fin terms."""
    u, w, q, theta, _, _ = x.T
    batch_shape = np.broadcast_shapes(x.shape[:-1], np.shape(beta))
    m11, m22, m33 = p.inertia_diagonal
    fin = _fin(u, w, beta, p)
    normal_gain = _propeller_normal_gain(p)
    rho_s = p.water_density_kg_m3 * p.fin_span_m * p.fin_chord_m

    # eps = asin(w / v), (3.4): d eps/du = -sign(u) w / v^2, d eps/dw = |u| / v^2.
    dattack_du = -np.sign(u) * w / fin.v2
    dattack_dw = np.abs(u) / fin.v2
    dfx_du = rho_s * u * fin.x_coeff + fin.dynamic_pressure * fin.dx_coeff_dattack * dattack_du
    dfx_dw = rho_s * w * fin.x_coeff + fin.dynamic_pressure * fin.dx_coeff_dattack * dattack_dw
    dfz_du = rho_s * u * fin.z_coeff + fin.dynamic_pressure * fin.dz_coeff_dattack * dattack_du
    dfz_dw = rho_s * w * fin.z_coeff + fin.dynamic_pressure * fin.dz_coeff_dattack * dattack_dw
    dfx_dbeta = fin.dynamic_pressure * (fin.dx_coeff_dattack + fin.z_coeff)
    dfz_dbeta = fin.dynamic_pressure * (fin.dz_coeff_dattack - fin.x_coeff)
    pressure_offset = FIN_CENTRE_OF_PRESSURE_CHORDS * p.fin_chord_m
    dmoment_du = -dfz_du * fin.lever_x - dfx_du * fin.lever_z
    dmoment_dw = -dfz_dw * fin.lever_x - dfx_dw * fin.lever_z
    dmoment_dbeta = (
        -dfz_dbeta * fin.lever_x
        + fin.force_z * pressure_offset * fin.sin_beta
        - dfx_dbeta * fin.lever_z
        - fin.force_x * pressure_offset * fin.cos_beta
    )

    d = p.damping_matrix
    a = np.zeros(batch_shape + (N_STATES, N_STATES))
    b = np.zeros(batch_shape + (N_STATES,))
    if p.surge == "dynamic":
        a[..., U, U] = (_hull_du(0, u, w, q, p) + dfx_du + _propeller_thrust_du(u, p)) / m11
        a[..., U, W] = (-p.mass_kg * q + d[0][1] * u + dfx_dw) / m11
        a[..., U, Q] = (-p.mass_kg * w + d[0][2] * u) / m11
        b[..., U] = dfx_dbeta / m11
    a[..., W, U] = (p.mass_kg * q + _hull_du(1, u, w, q, p) + dfz_du) / m22
    a[..., W, W] = (d[1][1] * u + dfz_dw - normal_gain) / m22
    a[..., W, Q] = (p.mass_kg * u + d[1][2] * u) / m22
    a[..., Q, U] = (_hull_du(2, u, w, q, p) + dmoment_du) / m33
    a[..., Q, W] = (d[2][1] * u + dmoment_dw + normal_gain * p.propeller_x_m) / m33
    a[..., Q, Q] = d[2][2] * u / m33
    a[..., THETA, Q] = 1.0
    a[..., THETA, X_F] = p.filter_c
    sin_theta, cos_theta = np.sin(theta), np.cos(theta)
    a[..., KAPPA, U] = sin_theta
    a[..., KAPPA, W] = -cos_theta
    a[..., KAPPA, THETA] = u * cos_theta + w * sin_theta
    a[..., X_F, X_F] = p.filter_a_per_s
    b[..., W] = dfz_dbeta / m22
    b[..., Q] = dmoment_dbeta / m33
    return _rates(x, beta, 0.0, fin, p), a, b


def jacobians(x: ArrayLike, beta: ArrayLike, p: AuvParams) -> tuple[Array, Array]:
    """Analytic A = df/dx (..., 6, 6) and B = df/dbeta (..., 6) of (3.22)-(3.26).

    Independent of xi, which enters f only through B_f xi.
    """
    _, a, b = _linearisation(_states(x), beta, p)
    return a, b


def jac_x(x: ArrayLike, beta: ArrayLike, p: AuvParams) -> Array:
    """A = df/dx at (x, beta) (3.22), (3.25); independent of xi."""
    return jacobians(x, beta, p)[0]


def jac_beta(x: ArrayLike, beta: ArrayLike, p: AuvParams) -> Array:
    """B = df/dbeta at (x, beta) (3.23), (3.26); independent of xi."""
    return jacobians(x, beta, p)[1]


def trim(p: AuvParams) -> tuple[Array, float]:
    """Nominal bottom-following point: u = u0, w = q = theta = kappa = x_f = 0, beta = 0."""
    x_trim = np.zeros(N_STATES)
    x_trim[U] = p.surge_speed_m_s
    return x_trim, 0.0


def linearise_nominal(p: AuvParams) -> tuple[Array, Array]:
    """Continuous A (6, 6) and B (6,) at the trim point (3.21)-(3.23): the LTI model."""
    x_trim, beta_trim = trim(p)
    return jacobians(x_trim, beta_trim, p)


def euler_step(x: ArrayLike, beta: ArrayLike, dt: float, p: AuvParams) -> Array:
    """Euler discretisation (3.27) of (3.19a) with zero disturbance: x + dt f(x, beta, 0)."""
    x = _states(x)
    return x + dt * dynamics(x, beta, 0.0, p)


def euler_jacobians(
    x: ArrayLike, beta: ArrayLike, dt: float, p: AuvParams
) -> tuple[Array, Array, Array]:
    """Affine Euler model x+ ~ A_d x + B_d beta + c_d about (x, beta), (3.28).

    A_d = I + dt A, B_d = dt B, c_d = f_d(x, beta) - A_d x - B_d beta, with f_d the
    Euler step. Shapes (..., 6, 6), (..., 6), (..., 6); pass x of shape (N, 6) and beta
    of shape (N,) to linearise along a whole predicted trajectory at once.
    """
    x = _states(x)
    beta = np.asarray(beta, dtype=float)
    rates, a, b = _linearisation(x, beta, p)
    # c_d = x + dt f - (I + dt A) x - dt B beta = dt (f - A x - B beta)
    drift = rates - np.matmul(a, x[..., None])[..., 0] - b * beta[..., None]
    a_d = a * dt + np.eye(N_STATES)
    return a_d, b * dt, drift * dt


def _position_terms(u: Any, w: Any, q: Any, theta_c: Any) -> tuple[Any, Any, Any]:
    """d/dt [x_c, z_c, theta_c] of (3.2), z down; elementwise (also builds the CasADi model)."""
    sin_c, cos_c = np.sin(theta_c), np.cos(theta_c)
    return u * cos_c + w * sin_c, -u * sin_c + w * cos_c, q


def position_rates(x: ArrayLike, position: ArrayLike) -> Array:
    """Earth-fixed kinematics (3.2): d/dt [x_c, z_c, theta_c], z down.

    theta_c is the absolute pitch, integrated from q; it differs from the relative pitch
    theta by the floor angle theta* (3.14), so it is carried in ``position``.
    """
    u, w, q = _states(x).T[:3]
    theta_c = np.asarray(position, dtype=float).T[2]
    return np.stack(_position_terms(u, w, q, theta_c), axis=-1)


def _rk4(rates: Callable[[Array], Array], state: Array, dt: float, substeps: int) -> Array:
    h = dt / substeps
    for _ in range(substeps):
        k1 = rates(state)
        k2 = rates(state + 0.5 * h * k1)
        k3 = rates(state + 0.5 * h * k2)
        k4 = rates(state + h * k3)
        state = state + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return state


def rk4_step(x: ArrayLike, beta: float, xi: float, dt: float, substeps: int, p: AuvParams) -> Array:
    """Plant step: classical RK4 over dt in ``substeps`` substeps, beta and xi held."""
    return _rk4(lambda state: dynamics(state, beta, xi, p), _states(x), dt, substeps)


def rk4_step_with_position(
    x: ArrayLike,
    position: ArrayLike,
    beta: float,
    xi: float,
    dt: float,
    substeps: int,
    p: AuvParams,
) -> tuple[Array, Array]:
    """As ``rk4_step``, integrating the earth-fixed [x_c, z_c, theta_c] (3.2) alongside."""

    def rates(augmented: Array) -> Array:
        state, pose = augmented[:N_STATES], augmented[N_STATES:]
        return np.concatenate([dynamics(state, beta, xi, p), position_rates(state, pose)])

    augmented = np.concatenate([_states(x), np.asarray(position, dtype=float)])
    augmented = _rk4(rates, augmented, dt, substeps)
    return augmented[:N_STATES], augmented[N_STATES:]


def floor_noise(rng: np.random.Generator, steps: int, dt: float) -> Array:
    """Sea-floor noise xi of (3.13a): unit-intensity white noise held per step, N(0, 1/dt)."""
    return rng.normal(0.0, 1.0 / math.sqrt(dt), size=steps)


def altimeter_noise(rng: np.random.Generator, steps: int | None, p: AuvParams) -> Any:
    """Altimeter noise eta of (3.17), one sample per step, N(0, altimeter_sd_m^2); ``steps``
    None: one sample as a float (the same number as ``steps`` = 1 gives, without the array)."""
    return rng.normal(0.0, p.altimeter_sd_m, size=steps)


def measure(x: ArrayLike, eta: ArrayLike) -> Any:
    """Measurement (3.17), (3.19b): y = C x + eta = kappa + eta."""
    return _states(x)[..., KAPPA] + eta

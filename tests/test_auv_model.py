"""Tests of the chapter 3 AUV plant (empc_cli.studies.auv.model)."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from empc_cli.studies.auv import model as auv

SPEC_PATH = Path(__file__).resolve().parents[1] / "experiments" / "auv.toml"
DT = 0.2  # sampling period delta of section 3.3 (s)
HEAVE_PITCH = [auv.W, auv.Q]
RUDDER_TO_KAPPA = [auv.W, auv.Q, auv.THETA, auv.KAPPA]


@pytest.fixture(scope="module")
def spec() -> dict:
    with SPEC_PATH.open("rb") as handle:
        return tomllib.load(handle)


@pytest.fixture(scope="module")
def params(spec: dict) -> auv.AuvParams:
    return auv.AuvParams.from_spec(spec)


def central_difference(
    function: Callable[[np.ndarray], np.ndarray], point: np.ndarray, step: float = 1e-6
) -> np.ndarray:
    """Jacobian of ``function`` at ``point`` by central differences, shape (out, in)."""
    columns = []
    for index in range(point.size):
        offset = np.zeros_like(point)
        offset[index] = step
        columns.append((function(point + offset) - function(point - offset)) / (2.0 * step))
    return np.stack(columns, axis=-1)


def random_states(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    states = np.column_stack(
        [
            rng.uniform(0.8, 1.6, count),  # u
            rng.uniform(-0.5, 0.5, count),  # w
            rng.uniform(-0.5, 0.5, count),  # q
            rng.uniform(-3.0, 3.0, count),  # theta (unwrapped; loops pass -pi)
            rng.uniform(-100.0, 100.0, count),  # kappa
            rng.uniform(-0.02, 0.02, count),  # x_f
        ]
    )
    return states, rng.uniform(-0.5, 0.5, count)


def simulate_rudder_step(
    params: auv.AuvParams, beta: float, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """RK4 plant (4 substeps per 0.2 s) from trim with a held rudder step and a flat floor."""
    state, _ = auv.trim(params)
    position = np.zeros(3)
    states, positions = [state], [position]
    for _ in range(round(duration / DT)):
        state, position = auv.rk4_step_with_position(state, position, beta, 0.0, DT, 4, params)
        states.append(state)
        positions.append(position)
    return np.array(states), np.array(positions)


# --- parameters -------------------------------------------------------------------------


def test_spec_file_builds_the_documented_parameter_set(params: auv.AuvParams) -> None:
    assert params.surge == "held"
    assert params.crossflow == "abs"
    assert params.inertia_diagonal == pytest.approx((189.0, 350.0, 150.0))
    assert params.fin_x_m < 0.0 and params.propeller_x_m < 0.0  # signed, aft of the CG
    assert len(params.damping_matrix) == 3 and len(params.thrust_coeffs) == 4


@pytest.mark.parametrize(
    ("table", "key"), [("plant", "fin_x_m"), ("floor", "floor_seed"), ("noise", "altimeter_sd_m")]
)
def test_from_spec_rejects_a_missing_key(spec: dict, table: str, key: str) -> None:
    broken = copy.deepcopy(spec)
    del broken[table][key]
    with pytest.raises(ValueError, match=key):
        auv.AuvParams.from_spec(broken)


def test_from_spec_rejects_an_unknown_key(spec: dict) -> None:
    broken = copy.deepcopy(spec)
    broken["plant"]["fin_chord"] = 0.12
    with pytest.raises(ValueError, match="fin_chord"):
        auv.AuvParams.from_spec(broken)


def test_from_spec_rejects_a_missing_table(spec: dict) -> None:
    broken = copy.deepcopy(spec)
    del broken["floor"]
    with pytest.raises(ValueError, match="floor"):
        auv.AuvParams.from_spec(broken)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("crossflow", "squared"),
        ("surge", "free"),
        ("damping_matrix", [[1.0, 2.0], [3.0, 4.0]]),
        ("thrust_coeffs", [0.45, -0.3]),
        ("mass_kg", "heavy"),
        ("surge_speed_m_s", 0.0),
    ],
)
def test_from_spec_rejects_a_bad_value(spec: dict, key: str, value: object) -> None:
    broken = copy.deepcopy(spec)
    broken["plant"][key] = value
    with pytest.raises(ValueError, match=key):
        auv.AuvParams.from_spec(broken)


def test_from_spec_ignores_tables_of_other_components(spec: dict) -> None:
    extended = copy.deepcopy(spec) | {"mpc": {"horizon": 30}, "run": {"seconds": 200}}
    assert auv.AuvParams.from_spec(extended) == auv.AuvParams.from_spec(spec)


# --- Jacobians ----------------------------------------------------------------------------


@pytest.mark.parametrize("surge", auv.SURGE_MODES)
@pytest.mark.parametrize("crossflow", auv.CROSSFLOW_MODES)
def test_analytic_jacobians_match_central_differences(
    params: auv.AuvParams, surge: str, crossflow: str
) -> None:
    variant = dataclasses.replace(params, surge=surge, crossflow=crossflow)
    states, betas = random_states(np.random.default_rng(11), 25)
    for state, beta in zip(states, betas, strict=True):
        a = auv.jac_x(state, beta, variant)
        b = auv.jac_beta(state, beta, variant)
        a_numeric = central_difference(
            lambda s, rudder=beta: auv.dynamics(s, rudder, 0.0, variant), state
        )
        b_numeric = central_difference(
            lambda r, s=state: auv.dynamics(s, r[0], 0.0, variant), np.array([beta])
        )[:, 0]
        np.testing.assert_allclose(a, a_numeric, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(b, b_numeric, rtol=1e-6, atol=1e-7)


def test_held_surge_has_no_surge_dynamics(params: auv.AuvParams) -> None:
    states, betas = random_states(np.random.default_rng(3), 10)
    a, b = auv.jacobians(states, betas, params)
    assert np.all(auv.dynamics(states, betas, 1.0, params)[:, auv.U] == 0.0)
    assert np.all(a[:, auv.U, :] == 0.0) and np.all(b[:, auv.U] == 0.0)


def test_vectorised_linearisation_matches_pointwise(params: auv.AuvParams) -> None:
    states, betas = random_states(np.random.default_rng(5), 30)
    a_d, b_d, c_d = auv.euler_jacobians(states, betas, DT, params)
    assert a_d.shape == (30, 6, 6) and b_d.shape == (30, 6) and c_d.shape == (30, 6)
    for index in range(30):
        single = auv.euler_jacobians(states[index], betas[index], DT, params)
        np.testing.assert_allclose(a_d[index], single[0], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(b_d[index], single[1], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(c_d[index], single[2], rtol=1e-14, atol=1e-13)
    np.testing.assert_allclose(
        auv.dynamics(states, betas, 0.0, params)[7],
        auv.dynamics(states[7], betas[7], 0.0, params),
        rtol=1e-15,
    )


def test_euler_affine_model_is_exact_at_the_point_and_first_order_nearby(
    params: auv.AuvParams,
) -> None:
    states, betas = random_states(np.random.default_rng(7), 40)
    # keep away from zero fin attack, where -2.1 a|a| (3.7) has no second derivative
    attack = np.arcsin(states[:, auv.W] / np.hypot(states[:, auv.U], states[:, auv.W])) + betas
    smooth = np.abs(attack) > 0.1
    assert smooth.sum() >= 10
    direction_rng = np.random.default_rng(8)
    for state, beta in zip(states[smooth], betas[smooth], strict=True):
        a_d, b_d, c_d = auv.euler_jacobians(state, beta, DT, params)
        np.testing.assert_allclose(a_d, np.eye(6) + DT * auv.jac_x(state, beta, params))
        np.testing.assert_allclose(b_d, DT * auv.jac_beta(state, beta, params))
        np.testing.assert_allclose(
            a_d @ state + b_d * beta + c_d, auv.euler_step(state, beta, DT, params), atol=1e-12
        )
        direction = direction_rng.normal(size=7) * np.array([0, 1, 1, 1, 10, 0.01, 1])
        errors = []
        for size in (1e-2, 5e-3):
            moved_state, moved_beta = state + size * direction[:6], beta + size * direction[6]
            affine = a_d @ moved_state + b_d * moved_beta + c_d
            errors.append(
                np.linalg.norm(affine - auv.euler_step(moved_state, moved_beta, DT, params))
            )
        assert errors[0] < 1e-3
        assert 3.0 < errors[0] / errors[1] < 5.0  # second-order remainder: halving h quarters it


# --- trim and linearisation ---------------------------------------------------------------


@pytest.mark.parametrize("surge", auv.SURGE_MODES)
def test_trim_is_an_equilibrium(params: auv.AuvParams, surge: str) -> None:
    variant = dataclasses.replace(params, surge=surge)
    state, beta = auv.trim(variant)
    assert state[auv.U] == variant.surge_speed_m_s
    np.testing.assert_allclose(auv.dynamics(state, beta, 0.0, variant), 0.0, atol=1e-12)


def test_thrust_balances_drag_at_u0(params: auv.AuvParams) -> None:
    state, beta = auv.trim(params)
    thrust = auv.propeller_thrust(params.surge_speed_m_s, params)
    assert thrust > 10.0
    assert abs(auv.surge_force(state, beta, params)) < 1e-9 * thrust


def test_nominal_heave_pitch_poles(params: auv.AuvParams) -> None:
    a, _ = auv.linearise_nominal(params)
    poles = np.sort(np.linalg.eigvals(a[np.ix_(HEAVE_PITCH, HEAVE_PITCH)]).real)
    np.testing.assert_allclose(poles, [-1.54, -0.44], atol=0.005)


def test_rudder_to_kappa_has_two_integrators_and_a_right_half_plane_zero(
    params: auv.AuvParams,
) -> None:
    a, b = auv.linearise_nominal(params)
    # u (held) and x_f are not reached by the rudder: the transfer function lives on
    # (w, q, theta, kappa).
    assert np.all(b[[auv.U, auv.THETA, auv.KAPPA, auv.X_F]] == 0.0)
    sub_a = a[np.ix_(RUDDER_TO_KAPPA, RUDDER_TO_KAPPA)]
    sub_b = b[RUDDER_TO_KAPPA][:, None]
    sub_c = np.array([[0.0, 0.0, 0.0, 1.0]])
    poles = np.sort_complex(np.linalg.eigvals(sub_a))
    np.testing.assert_allclose(poles, [-1.5363, -0.4360, 0.0, 0.0], atol=5e-4)
    # invariant zeros: finite generalised eigenvalues of the Rosenbrock pencil
    pencil = np.block([[sub_a, sub_b], [sub_c, np.zeros((1, 1))]])
    mass = scipy.linalg.block_diag(np.eye(4), np.zeros((1, 1)))
    eigenvalues = scipy.linalg.eigvals(pencil, mass)
    zeros = np.sort(eigenvalues[np.isfinite(eigenvalues)].real)
    np.testing.assert_allclose(zeros, [-0.82, 1.79], atol=0.005)


# --- simulation -------------------------------------------------------------------------


def test_positive_rudder_step_lifts_the_vehicle_before_it_dives(params: auv.AuvParams) -> None:
    states, _ = simulate_rudder_step(params, 0.5, 10.0)
    kappa = states[:, auv.KAPPA]
    time = DT * np.arange(kappa.size)
    peak = int(np.argmax(kappa))
    assert 0.5 <= time[peak] <= 1.5
    assert 0.02 < kappa[peak] < 0.035  # AUV-PARAMETERS.md: ~2.6 cm
    first_below_start = time[np.argmax((time > 0.0) & (kappa < 0.0))]
    assert 1.0 < first_below_start < 2.5
    assert kappa[-1] < -3.0  # then dives


def test_rk4_converges_with_substeps(params: auv.AuvParams) -> None:
    rng = np.random.default_rng(2)
    coarse, _ = auv.trim(params)
    fine = coarse.copy()
    coarse[auv.KAPPA] = fine[auv.KAPPA] = 20.0
    for beta, xi in zip(rng.uniform(-0.5, 0.5, 100), auv.floor_noise(rng, 100, DT), strict=True):
        coarse = auv.rk4_step(coarse, beta, xi, DT, 4, params)
        fine = auv.rk4_step(fine, beta, xi, DT, 64, params)
    assert np.max(np.abs(fine - auv.trim(params)[0])) > 0.1  # the run moved the vehicle
    np.testing.assert_allclose(coarse, fine, rtol=0.0, atol=1e-6)


def test_earth_fixed_depth_mirrors_kappa_over_a_flat_floor(params: auv.AuvParams) -> None:
    states, positions = simulate_rudder_step(params, 0.5, 10.0)
    # (3.2) and (3.16) agree when theta* = 0: the height gain is minus the z_c (down) gain.
    np.testing.assert_allclose(states[:, auv.KAPPA], -positions[:, 1], atol=1e-12)
    np.testing.assert_allclose(states[:, auv.THETA], positions[:, 2], atol=1e-12)
    early = slice(0, round(3.0 / DT))  # held full rudder later pitches the vehicle past -pi/2
    assert np.all(np.diff(positions[early, 0]) > 0.0)  # moving forward
    assert np.all(np.diff(positions[early, 1][5:]) > 0.0)  # and down, once the lift is over
    state, _ = auv.trim(params)
    plain = auv.rk4_step(state, 0.5, 0.3, DT, 4, params)
    with_position, _ = auv.rk4_step_with_position(state, np.zeros(3), 0.5, 0.3, DT, 4, params)
    np.testing.assert_allclose(plain, with_position, rtol=1e-15)


def test_absolute_pitch_drifts_from_relative_pitch_with_the_floor(params: auv.AuvParams) -> None:
    state, _ = auv.trim(params)
    state[auv.THETA] = 0.2  # nose up relative to a floor that slopes up by 0.2 rad ...
    state[auv.X_F] = 0.01  # ... and turns: theta*_dot = -C_f x_f
    level = auv.position_rates(state, np.zeros(3))  # ... so the vehicle is level (theta_c = 0)
    np.testing.assert_allclose(level, [params.surge_speed_m_s, 0.0, 0.0])
    assert auv.dynamics(state, 0.0, 0.0, params)[auv.THETA] == pytest.approx(0.01)


def test_crossflow_readings_differ_only_for_negative_attack(params: auv.AuvParams) -> None:
    literal = dataclasses.replace(params, crossflow="literal")
    state, _ = auv.trim(params)
    for beta, same in ((0.3, True), (-0.3, False)):
        abs_rates = auv.dynamics(state, beta, 0.0, params)
        literal_rates = auv.dynamics(state, beta, 0.0, literal)
        assert np.allclose(abs_rates, literal_rates) == same


def test_floor_noise_is_reproducible_unit_intensity(params: auv.AuvParams) -> None:
    first = auv.floor_noise(np.random.default_rng(params.floor_seed), 20000, DT)
    again = auv.floor_noise(np.random.default_rng(params.floor_seed), 20000, DT)
    np.testing.assert_array_equal(first, again)
    assert first.var() == pytest.approx(1.0 / DT, rel=0.05)


def test_measurement_is_kappa_plus_altimeter_noise(params: auv.AuvParams) -> None:
    eta = auv.altimeter_noise(np.random.default_rng(3170), 20000, params)
    assert eta.std() == pytest.approx(params.altimeter_sd_m, rel=0.05)
    states, _ = random_states(np.random.default_rng(1), 4)
    np.testing.assert_allclose(auv.measure(states, eta[:4]), states[:, auv.KAPPA] + eta[:4])
    np.testing.assert_allclose(states @ auv.MEASUREMENT_MATRIX, states[:, auv.KAPPA])

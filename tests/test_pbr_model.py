"""Photobioreactor model (5.44)-(5.52): units by hand, RK4 against a stiff reference solver."""

from __future__ import annotations

import shutil
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from empc_cli.core.config import load_spec, spec_path
from empc_cli.studies.pbr import model as m

SPEC = load_spec(spec_path("pbr"))
P = m.PbrParams.from_config(SPEC["model"])


def _rhs(X, TIC, mu_max, u):
    """m.rhs with the carbonate factor of u's pH."""
    return m.rhs(X, TIC, mu_max, u, m.carbonate_factor(u[2], P), P)


def test_gas_equilibrium_by_hand():
    # pH 6.5: [H+] = 3.1623e-7; 1 + K1/H + K1 K2/H^2 = 1 + 3.2256 + 0.0085 = 4.2341 (5.46);
    # CO2* = 0.02 / 34.03 = 5.877e-4 mol/l (5.45); TIC = 4.2341 * 5.877e-4 = 2.488e-3 mol/l.
    tic = m.equilibrium_tic(6.5, 0.02, P)
    assert tic == pytest.approx(2.488e-3, rel=1e-3)
    dX, dTIC = _rhs(0.0, tic, 0.0337, (0.0, 120.0, 6.5, 0.02))
    assert dX == 0.0 and abs(dTIC) < 1e-12


def test_growth_rate_by_hand():
    # X = 2.44, TIC = 2.55e-3, I_in = 120: I_out = 0.28 * 120 * 2.44^-0.55 = 20.57 (5.49);
    # E = 99.43 * 0.1096 / (2.5 * 2.44) = 1.7865 (5.48); E/E_opt = 1.4887 -> 0.9132;
    # TIC/TIC_opt = 0.19722 -> 0.44013; mu = 0.0337 * 0.9132 * 0.44013 = 0.013545 1/h (5.50).
    assert m.growth_rate(2.44, 2.55e-3, 0.0337, 120.0, P) == pytest.approx(0.013545, rel=1e-3)


def test_chemostat_steady_state_by_hand():
    # Continuous mode (5.52), X_in = 0: dX/dt = 0 <=> mu(X, TIC) = D = F / V.
    F, tic = 0.025, 4.4e-3
    X_ss = 6.0
    mu = m.growth_rate(X_ss, tic, 0.0337, 120.0, P)
    dX, _ = _rhs(X_ss, tic, 0.0337, (mu * P.V, 120.0, 6.8, 0.02))
    assert abs(dX) < 1e-12
    # and a larger dilution washes biomass out at that state
    assert _rhs(X_ss, tic, 0.0337, (F + mu * P.V, 120.0, 6.8, 0.02))[0] < 0


def test_maintenance_is_small_against_growth_uptake():
    # m read in mmol (1e9 cell)^-1 h^-1: maintenance m X against growth uptake mu X / Y_XS.
    mu = m.growth_rate(2.44, 2.55e-3, 0.0337, 120.0, P)
    assert P.m / (mu / P.Y_XS) < 0.1


def test_light_guard_keeps_growth_finite_and_nonnegative():
    for X in (-1.0, 0.0, 0.05, 0.2):
        mu = m.growth_rate(X, 4e-3, 0.0337, 120.0, P)
        assert np.isfinite(mu) and mu >= 0.0


def _reference(x0, u, hours):
    sol = solve_ivp(
        lambda _, z: _rhs(z[0], z[1], 0.0337, u),
        (0.0, hours),
        x0,
        method="Radau",
        rtol=1e-11,
        atol=[1e-10, 1e-13],
        t_eval=np.arange(0.0, hours + 1e-9, 0.5),
    )
    return sol.y.T


@pytest.mark.parametrize(
    "x0, u",
    [
        ((2.44, 2.55e-3), (0.0, 120.0, 6.5, 0.02)),  # batch (5.51), Fig 5.2 start
        ((1.8, 4.51e-3), (0.0375, 120.0, 6.8, 0.02)),  # continuous (5.52)
        ((1.8, 1.0e-3), (0.025, 120.0, 7.0, 0.02)),  # TIC far from equilibrium: stiff mode
    ],
)
def test_rk4_substeps_match_stiff_reference(x0, u):
    hours = 50.0
    ref = _reference(x0, u, hours)
    x = np.array(x0)
    traj = [x]
    for _ in range(ref.shape[0] - 1):
        x = np.array(m.step(*x, 0.0337, u, 0.5, 5, P))
        traj.append(x)
    traj = np.array(traj)
    np.testing.assert_allclose(traj[:, 0], ref[:, 0], rtol=1e-5)
    np.testing.assert_allclose(traj[:, 1], ref[:, 1], rtol=1e-4, atol=1e-8)


def test_one_rk4_step_per_half_hour_is_unstable():
    # The TIC eigenvalue (~ -kLa / carbonate factor = -9.8 1/h at pH 6.5) times 0.5 h lies
    # outside RK4's stability interval (-2.79, 0): substeps are needed.
    x = (1.8, 1.0e-3)
    for _ in range(40):
        x = m.step(*x, 0.0337, (0.0, 120.0, 6.5, 0.02), 0.5, 1, P)
    assert not np.isfinite(x[1]) or abs(x[1]) > 1.0


def _states(seed, n):
    """n states [X, TIC, mu_max], the first four at the guards of the light model."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            np.concatenate([[-0.5, 0.0, 0.1, P.X_floor], rng.uniform(-0.5, 15.0, n - 4)]),
            np.concatenate([[-1e-3, 0.0, 4e-3, 5e-3], rng.uniform(-1e-3, 9e-3, n - 4)]),
            rng.uniform(0.02, 0.045, n),
        ]
    )


def test_the_c_kernel_is_built_where_gcc_is():
    # setup.py builds _rk4_simd.c where a C compiler and libmvec are (optional=True: a failed
    # build falls back to numba silently, so this test is what notices it)
    headers = Path(sysconfig.get_paths()["include"], "Python.h")
    if shutil.which("gcc") is None or not headers.exists():
        pytest.skip("no gcc or no Python headers: the numba fallback is expected")
    assert m.ROWS_KERNEL == "C + libmvec", "the C kernel was not built (pip install -e . again)"


@pytest.mark.parametrize("kernel", ["numba", "simd"])
@pytest.mark.parametrize("with_mu", [False, True])
def test_compiled_transition_rows_equal_the_scalar_step(with_mu, kernel):
    # the filters' transition (5.53a-b): step_rows (RK4 stage by stage over the rows,
    # compiled by numba) and the C kernel (libmvec's vector exp and pow; numba where it was
    # not built) against the scalar reference step run as Python, guards included, in scaled
    # coordinates with noise added; mu_max per row or the model's; 300 rows (the C kernel
    # works in blocks of 256)
    scale = np.array([1.0, 1e-3, 0.01])
    Z = _states(11, 300) / scale
    W = np.random.default_rng(3).normal(size=Z.shape) * 1e-2
    k = 3 if with_mu else 2
    params = m.params_array(P)
    rows = m.transition_rows if kernel == "numba" else m.transition_rows_simd
    for u in ((0.025, 120.0, 6.8, 0.02), (0.0, 80.0, 6.5, 0.03)):
        Zk, Wk = Z[:, :k].copy(), W[:, :k].copy()
        got = rows(Zk, Wk, np.array(u), 0.5, 5, scale[:k], 0.0337, params)
        if kernel == "simd":  # column slices (the UKF's sigma-point blocks) give the same
            np.testing.assert_array_equal(
                rows(Z[:, :k], W[:, :k], np.array(u), 0.5, 5, scale[:k], 0.0337, params), got
            )
        for z, w, row in zip(Zk, Wk, got, strict=True):
            mu = z[2] * scale[2] if with_mu else 0.0337
            X, TIC = m.step(z[0] * scale[0], z[1] * scale[1], mu, u, 0.5, 5, P)
            want = [X / scale[0] + w[0], TIC / scale[1] + w[1], *([z[2] + w[2]] if with_mu else [])]
            np.testing.assert_allclose(row, want, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(Zk, Z[:, :k])  # the inputs are not modified in place


def test_compiled_transition_jacobian_is_the_central_difference():
    # the EKF's transition: f(z, u, 0) and the central differences of step 1e-6, as
    # finite_difference_jacobian computes them from the Python step
    from empc_cli.estimation import finite_difference_jacobian

    scale = np.array([1.0, 1e-3, 0.01])
    params = m.params_array(P)
    u = (0.025, 120.0, 6.8, 0.02)
    for z in _states(5, 8) / scale:
        for k in (2, 3):

            def f(x, k=k, z=z):
                mu = x[2] * scale[2] if k == 3 else 0.0337
                X, TIC = m.step(x[0] * scale[0], x[1] * scale[1], mu, u, 0.5, 5, P)
                return np.array([X / scale[0], TIC / scale[1], *x[2:k]])

            x_next, A = m.transition_jacobian(
                z[:k].copy(), np.array(u), 0.5, 5, scale[:k], 0.0337, 1e-6, params
            )
            np.testing.assert_allclose(x_next, f(z[:k]), rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(
                A, finite_difference_jacobian(f, z[:k], 1e-6), rtol=1e-9, atol=1e-9
            )


def test_compiled_trajectory_equals_the_scalar_steps():
    # the surrogate's truth: trajectory is step (compiled) applied along the inputs
    U = np.array([(0.025, 120.0, 6.8, 0.02), (0.0, 80.0, 6.5, 0.03), (0.045, 150.0, 7.0, 0.02)])
    x = np.array([1.8, 4.51e-3])
    got = m.trajectory(x, 0.03, U, 0.5, 5, P)
    for k, u in enumerate(U):
        np.testing.assert_allclose(got[k], x, rtol=1e-12, atol=0)
        x = np.array(m.step(*x, 0.03, tuple(u), 0.5, 5, P))
    np.testing.assert_allclose(got[-1], x, rtol=1e-12, atol=0)

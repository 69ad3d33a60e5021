"""Chapter 4 readings, trivial estimators, regulation and spectrum statistics (issue 12)."""

from __future__ import annotations

import numpy as np
import pytest

from empc_cli.control.pe import feasible_set, lag_regressors, schur_coefficients, shift_set
from empc_cli.core.runner import EXPERIMENTS, resolve_config
from empc_cli.studies.pe_mpc.adaptive_mpc import OutputMPC, fir_model
from empc_cli.studies.pe_mpc.claims import CLAIMS, theta_held
from empc_cli.studies.pe_mpc.metrics import complex_sinusoids
from empc_cli.studies.pe_mpc.run import run


def _config(case: str, **overrides):
    return resolve_config("pe-mpc", {**EXPERIMENTS["pe-mpc"].cases[case], **overrides})


@pytest.fixture(scope="module")
def traces():
    cases = sorted({c for claim in CLAIMS if claim.trivial is not None for c in claim.cases})
    return {c: run(_config(c)) for c in cases}


def test_every_estimation_claim_fails_for_its_trivial_estimator(traces):
    """theta_hat held at the initial model (or x_hat held at its prior) must fail each
    estimation claim on the traces of a real run (seed 1)."""
    estimation = [c for c in CLAIMS if c.trivial is not None]
    assert len(estimation) >= 9
    for claim in estimation:
        holds, value = claim.predicate(claim.trivial({c: traces[c] for c in claim.cases}))
        assert not holds, f"{claim.id} holds for a trivial estimator ({value})"


def test_theta_held_replaces_only_the_estimate(traces):
    tr = traces["fir-setpoint"]
    flat = theta_held(("fir-setpoint",))({"fir-setpoint": tr})["fir-setpoint"]
    np.testing.assert_array_equal(flat.groups["adaptation"]["theta_hat"][-1], [0.13, 0.0, 1.26])
    np.testing.assert_array_equal(flat.u.values, tr.u.values)
    assert not np.allclose(tr.groups["adaptation"]["theta_hat"][-1], [0.13, 0.0, 1.26])


def test_complex_sinusoids_count_lines_of_the_two_sided_spectrum():
    period = np.array([1.0, -2.0, 0.5, 0.5])  # zero mean, 4-periodic: +-1/4 and 1/2
    assert complex_sinusoids(np.tile(period, 25)) == 3
    assert complex_sinusoids(np.tile(period + 1.0, 25)) == 4  # and DC
    assert complex_sinusoids(np.full(100, 2.0)) == 1
    assert complex_sinusoids(np.tile([1.0, -1.0], 50)) == 1  # Nyquist only


def test_shifted_set_is_the_set_of_the_deviation():
    """PE on v = u - c: the set of u_k is the set of v_k moved by c, roots included, and
    the full-matrix test on the deviations agrees with it."""
    rng = np.random.default_rng(3)
    u_past, c, rho0 = rng.normal(size=5) + 0.7, 0.7, 1.5
    z, past = lag_regressors(u_past - c, 3, 4)
    coef = schur_coefficients(z, past, rho0)
    fs = shift_set(feasible_set(coef, -5.0 - c, 5.0 - c), c)
    for u in np.linspace(-5, 5, 201):
        phis = np.vstack([np.concatenate([[u - c], z]), past])
        pd = np.linalg.eigvalsh(phis.T @ phis - rho0 * np.eye(3))[0] > 1e-9
        inside = any(lo - 1e-9 <= u <= hi + 1e-9 for lo, hi, _ in fs.intervals)
        if pd:
            assert inside, u
    assert fs.bounds == pytest.approx((-5.0, 5.0))


def test_delta_u_first_false_drops_only_the_first_move_term():
    with_first = OutputMPC(10, 1.0, 3.0, delta_u=True)
    without = OutputMPC(10, 1.0, 3.0, delta_u=True, delta_u_first=False)
    for m in (with_first, without):
        m.set_model(*fir_model([0.03, 0.28, 0.63]))
    np.testing.assert_allclose(with_first.H - without.H, np.diag([3.0] + [0.0] * 9))
    g_a, _ = without.linear_term(np.zeros(3), 1.0, 0.0)
    g_b, _ = without.linear_term(np.zeros(3), 1.0, 2.5)
    np.testing.assert_array_equal(g_a, g_b)  # u_{k-1} no longer enters


def test_branch_solutions_are_recorded_and_the_cheaper_one_applied(traces):
    tr = traces["fir-setpoint"]
    pe, u = tr.groups["pe"], tr.u.values[:, 0]
    split = (pe["case_code"] == 2) & np.isfinite(pe["u_upper"]) & np.isfinite(pe["u_lower"])
    assert split.sum() > 10
    chosen_is_branch = np.isclose(u[split], pe["u_upper"][split]) | np.isclose(
        u[split], pe["u_lower"][split]
    )
    assert chosen_is_branch.all()
    assert (pe["u_upper"][split] >= pe["roots"][split, 1] - 1e-9).all()
    assert (pe["u_lower"][split] <= pe["roots"][split, 0] + 1e-9).all()


@pytest.mark.parametrize("signal", ["steady", "mean"])
def test_deviation_readings_run_and_differ_from_the_default(signal, traces):
    tr = run(_config("fir-setpoint", **{"fir.pe_signal": signal}))
    assert tr.steps == traces["fir-setpoint"].steps
    assert not np.array_equal(tr.u.values, traces["fir-setpoint"].u.values)


def test_bad_pe_signal_is_a_one_line_error():
    from empc_cli.errors import EmpcError

    with pytest.raises(EmpcError, match="pe_signal"):
        run(_config("fir-setpoint", **{"fir.pe_signal": "other"}))
    with pytest.raises(EmpcError, match="fir only"):
        run(_config("ss-full-state", **{"ss.pe_signal": "steady"}))


def test_with_p_equal_n_the_excitation_condition_forces_a_mean_input():
    """P = N (Figs 4.8, 4.12): 1'Omega_k 1 / N is the mean square of the N-step input sums,
    so Omega_k >= rho0 I keeps them away from zero; for a P-periodic input 1 is an
    eigenvector of Omega_k with eigenvalue (sum over a period)^2, so |mean u| >=
    sqrt(rho0) / P in the periodic limit."""
    rng = np.random.default_rng(0)
    N = P = 3
    for _ in range(50):
        u = rng.normal(size=P + N - 1)
        phis = np.array([u[j : j + N][::-1] for j in range(P)])
        omega = phis.T @ phis
        sums = phis.sum(axis=1)
        assert np.linalg.eigvalsh(omega)[0] <= np.mean(sums**2) + 1e-12
        period = rng.normal(size=P)
        seq = np.tile(period, 3)
        phis = np.array([seq[j + N : j + 2 * N][::-1] for j in range(P)])
        np.testing.assert_allclose(phis.T @ phis @ np.ones(N), period.sum() ** 2 * np.ones(N))


@pytest.mark.parametrize("regressor", ["inputs", "arma"])
@pytest.mark.parametrize("offset", [0.0, 0.37])
def test_regressor_rows_are_the_lag_vectors_of_the_definition(regressor: str, offset: float):
    """AdaptivePEMPC._rows against phi_i written out: inputs [u_i, ..., u_{i-n+1}] (4.24)
    (lag_regressors for the past rows), arma [u_i, y_i]; input entries minus the offset,
    u_k (the decision) as 0."""
    from empc_cli.estimation.rls import RLS
    from empc_cli.studies.pe_mpc.adaptive_mpc import AdaptivePEMPC, PESettings

    rng = np.random.default_rng(4)
    P, n_max = 5, 3 if regressor == "inputs" else 2
    pe = PESettings(P, n_max, 1.0, regressor)
    ctl = AdaptivePEMPC(
        OutputMPC(4, 1.0, 0.1, False), fir_model, RLS(np.zeros(3), np.eye(3)), lambda u, y: None,
        np.array([1.0, 0.5, 0.2]), 10, False, lambda k: 0.0, -1.0, 1.0, pe,
    )  # fmt: skip
    k = 9
    ctl.u_hist, ctl.y_hist = list(rng.normal(size=k)), list(rng.normal(size=k + 1))
    u, y = ctl.u_hist, ctl.y_hist
    for n in range(1, n_max + 1):
        rows = ctl._rows(n, offset)
        if regressor == "inputs":
            expected = [[0.0 if j == lag == 0 else u[k - j - lag] - offset for lag in range(n)]
                        for j in range(P)]  # fmt: skip
            z, past = lag_regressors(np.array(u) - offset, n, P)
            assert np.array_equal(rows[0, 1:], z) and np.array_equal(rows[1:], past)
        else:
            expected = [[0.0 if j == 0 else u[k - j] - offset, y[k - j]][:n] for j in range(P)]
        assert rows.shape == (P, n) and np.array_equal(rows, np.array(expected))
        assert rows.flags.c_contiguous  # as np.array(expected): the same BLAS sums

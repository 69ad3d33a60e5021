"""Chapter 3's readings of printed equations (issue 26, docs/deviations.md): the terminal
weight S (S = Q as (3.45) prints Qhat, or the DARE) and the prediction matrix Bhat ((3.42)'s
blocks, or the sums of powers (3.44) prints), each against a hand-checkable case and a
direct cvxpy formulation; the pitch wrapped in the attitude metrics (issue 26, item 14)."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import block_diag

from empc_cli.control.condensed import condense, prediction_matrices
from empc_cli.core.config import load_spec, spec_path
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv import model_casadi as auv_casadi
from empc_cli.studies.auv.metrics import auv_metrics, wrapped_pitch
from empc_cli.studies.auv.mpc import (
    AuvMpc,
    affine_at,
    increments,
    printed_input_matrix,
    stage_weight,
    terminal_weight,
)
from tests.helpers import auv_settings as settings
from tests.helpers import auv_state as state

NP = 30


@pytest.fixture(scope="module")
def spec() -> dict:
    return load_spec(spec_path("auv"))


@pytest.fixture(scope="module")
def params(spec: dict) -> auv.AuvParams:
    return auv.AuvParams.from_spec(spec)


def trim_model(params: auv.AuvParams):
    x_trim, beta_trim = auv.trim(params)
    return affine_at(x_trim, beta_trim, params, 0.2, NP)


def test_printed_bhat_is_the_sum_of_powers_and_the_cumulative_sum_of_the_342_blocks(params):
    """(3.44): block (i, j) = sum_{l=0}^{i-j} A^l B, e.g. (1, 0) = AB + B, the last row's
    first = sum_{l<Np} A^l B; (3.42)'s is A^(i-j) B; and (3.44) = (3.42) T."""
    model = trim_model(params)
    A, B = model.A[0], model.B[0]
    n = A.shape[0]
    gamma = prediction_matrices(model.A, model.B, model.c).Gamma
    printed = gamma @ increments(NP)
    powers = [np.linalg.matrix_power(A, k) for k in range(NP)]
    for i, j in [(0, 0), (1, 0), (1, 1), (5, 2), (NP - 1, 0), (NP - 1, NP - 1)]:
        block = printed[i * n : (i + 1) * n, j]
        want = sum(powers[k] @ B for k in range(i - j + 1))
        np.testing.assert_allclose(block, want[:, 0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(gamma[i * n : (i + 1) * n, j], (powers[i - j] @ B)[:, 0])
    np.testing.assert_allclose(printed[n : 2 * n, 0], (A @ B + B)[:, 0], rtol=1e-14)
    assert np.all(printed[: n * 3, 3:] == 0.0)  # lower block triangular


def test_printed_bhat_mispredicts_the_model_342_does_not(params):
    """The measured reason (3.42) is the default: along the LTI model's own Euler steps from
    the release point, (3.42) predicts the states exactly, (3.44) with the input sequence as
    the variable does not (its x_2 is A^2 x_0 + (AB + B) u_0 + B u_1)."""
    model = trim_model(params)
    pred = prediction_matrices(model.A, model.B, model.c)
    z0 = state(params, kappa=50.0)[1:]
    plan = 0.3 * np.cos(np.linspace(0.0, 3.0, NP))
    z, steps = z0.copy(), []
    for i in range(NP):
        z = model.A[i] @ z + model.B[i][:, 0] * plan[i] + model.c[i]
        steps.append(z)
    truth = np.concatenate(steps)
    ours = pred.Phi @ z0 + pred.Gamma @ plan + pred.w
    printed = pred.Phi @ z0 + pred.Gamma @ increments(NP) @ plan + pred.w
    np.testing.assert_allclose(ours, truth, rtol=1e-10, atol=1e-10)
    kappa = slice(3, None, 5)  # kappa of x_1 ... x_Np
    assert np.max(np.abs(printed[kappa] - truth[kappa])) > 1.0  # metres off over 6 s


def test_terminal_weight_q_gives_the_block_diagonal_qhat(spec, params):
    """S = Q: Qhat = blkdiag(Q, ..., Q) (3.45), so H = 2 (Gamma' (I kron Q) Gamma + R I)."""
    s = settings(spec, "C1", terminal_weight="Q")
    np.testing.assert_array_equal(terminal_weight(params, s), stage_weight(s))
    dare = terminal_weight(params, settings(spec, "C1", terminal_weight="dare"))
    assert dare[3, 3] > 10 * stage_weight(s)[3, 3]  # the DARE's S is another matrix
    mpc = AuvMpc(params, s)
    z0 = state(params, w=0.02, theta=-0.3, kappa=40.0)[1:]
    qp = mpc._lti.qp(z0, 150.0)
    gamma = mpc._lti.prediction.Gamma
    qhat = np.kron(np.eye(NP), stage_weight(s))
    np.testing.assert_allclose(qp.H, 2 * (gamma.T @ qhat @ gamma + 150.0 * np.eye(NP)), rtol=1e-12)


def direct_first_move(mpc: AuvMpc, x_hat: np.ndarray, printed: bool) -> float:
    """The MPC problem (3.30) written out in cvxpy from the numpy prediction model (no
    condensing code of ours): states X = Phi z0 + Bhat U + w with Bhat = Gamma (3.42) or
    Gamma T (3.44), Qhat = blkdiag(Q, ..., Q, S), R |U|^2, |U| <= beta_max."""
    s = mpc.s
    if s.model == "lti":
        x_trim, beta_trim = auv.trim(mpc.p)
        model = affine_at(x_trim, beta_trim, mpc.p, s.sample_time_s, s.horizon)
    else:
        model = mpc.prediction_model(x_hat, np.append(mpc.plan[1:], 0.0))
    pred = prediction_matrices(model.A, model.B, model.c)
    bhat = pred.Gamma @ increments(s.horizon) if printed else pred.Gamma
    z0 = x_hat[1:]
    qhat = block_diag(*([mpc.Q] * (s.horizon - 1)), mpc.S)
    U = cp.Variable(s.horizon)
    X = pred.Phi @ z0 + pred.w + bhat @ U
    R = mpc.input_weight(float(x_hat[auv.KAPPA]))
    cost = cp.quad_form(X, cp.psd_wrap(qhat)) + R * cp.sum_squares(U)
    problem = cp.Problem(cp.Minimize(cost), [cp.abs(U) <= s.beta_max_rad])
    problem.solve(solver=cp.CLARABEL)
    return float(U.value[0])


@pytest.mark.parametrize("matrix", ["3.42", "3.44"])
@pytest.mark.parametrize("weight", ["Q", "dare"])
@pytest.mark.parametrize("controller", ["C2", "C4", "C6"])
def test_first_move_is_that_of_a_direct_cvxpy_formulation(spec, params, controller, weight, matrix):
    mpc = AuvMpc(params, settings(spec, controller, terminal_weight=weight, input_matrix=matrix))
    x_hat = state(params, w=0.05, q=-0.02, theta=-0.4, kappa=8.0, x_f=0.001)
    want = direct_first_move(mpc, x_hat, matrix == "3.44")
    other = direct_first_move(mpc, x_hat, matrix != "3.44")
    beta, info = mpc.control(x_hat, 0)
    assert info["status"] == 0 and abs(beta[0]) < mpc.s.beta_max_rad  # bounds inactive
    assert beta[0] == pytest.approx(want, abs=1e-5)
    assert abs(want - other) > 0.02  # the two readings give different moves here


@pytest.mark.parametrize("held", [False, True])
def test_printed_bhat_qp_is_the_transformed_condense(spec, params, held):
    """The (3.44) QP of the compiled path (C kernel where built, else all CasADi) is
    condense's H, g of the (3.42) model with Gamma replaced by Gamma T, to 1e-12."""
    s = settings(spec, "C6" if held else "C4", input_matrix="3.44")
    mpc = AuvMpc(params, s)
    rng = np.random.default_rng(3)
    T = increments(NP)
    for _ in range(3):
        mpc.plan = rng.uniform(-0.5, 0.5, NP)
        x = state(params, w=0.1, q=-0.05, theta=-0.6, kappa=rng.uniform(10, 90), x_f=0.002)
        R = mpc.input_weight(x[auv.KAPPA])
        model = mpc.prediction_model(x, np.append(mpc.plan[1:], 0.0))
        ref = condense(model.A, model.B, x[1:], mpc.Q, 0.0, mpc.S, c=model.c)
        H_ref = T.T @ ref.H @ T + 2 * R * np.eye(NP)
        qp = mpc.condensed_qp(x, R)
        assert np.array_equal(qp.H, qp.H.T)
        scale = np.max(np.abs(H_ref))
        assert np.max(np.abs(qp.H - H_ref)) <= 1e-12 * scale
        np.testing.assert_allclose(qp.g, T.T @ ref.g, rtol=1e-11, atol=1e-9)
        assert qp.const == pytest.approx(ref.const, rel=1e-12)


@pytest.mark.skipif(
    not auv_casadi.condensed.BACKWARD_KERNEL_BUILT, reason="control._condense is not built"
)
@pytest.mark.parametrize("held", [False, True])
def test_printed_bhat_runs_through_the_kernel_and_the_fallback_alike(spec, params, held):
    """(3.44) is a transform of the (3.42) QP condensed with R = 0, the same numpy code after
    either path: the C kernel's and the all-CasADi QPs agree as closely as their (3.42) QPs."""
    s = settings(spec, "C3", terminal_weight="Q")
    weights = tuple(tuple(map(tuple, W)) for W in (stage_weight(s), terminal_weight(params, s)))
    factory = auv_casadi.held_qp if held else auv_casadi.ltv_qp
    full = (auv_casadi.held_condensed_qp if held else auv_casadi.ltv_condensed_qp)(
        params, 0.2, NP, weights
    )
    kernel, fallback = factory(params, 0.2, NP, weights), auv_casadi.Evaluator(full)
    assert isinstance(kernel, auv_casadi.KernelQp)
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = state(params, w=0.1, q=0.02, theta=-0.5, kappa=rng.uniform(10, 90))
        plan = rng.uniform(-0.5, 0.5) if held else rng.uniform(-0.5, 0.5, NP)
        a, b = kernel(x, plan, 0.0), fallback(x, plan, 0.0)
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) <= 1e-12 * scale
        pa, pb = printed_input_matrix(a, 400.0, NP), printed_input_matrix(b, 400.0, NP)
        assert np.max(np.abs(pa - pb)) <= 1e-11 * max(1.0, float(np.max(np.abs(pb))))
        if np.array_equal(a, b):
            assert np.array_equal(pa, pb)


def test_wrapped_pitch_reads_a_loop_as_level_flight():
    theta = np.array([0.0, -1.0, -1.6, -3.0, -3.2, -4.8, -2 * np.pi, -2 * np.pi - 0.1])
    wrapped = wrapped_pitch(theta)
    np.testing.assert_allclose(
        wrapped, [0.0, -1.0, -1.6, -3.0, 2 * np.pi - 3.2, 2 * np.pi - 4.8, 0.0, -0.1], atol=1e-12
    )
    assert np.count_nonzero(wrapped < -np.pi / 2) == 2  # -1.6, -3.0: nose past the vertical


def test_time_below_vertical_does_not_count_level_flight_after_a_loop(spec):
    """A trace whose pitch is -2 pi (a loop done, level again) for its whole second half has
    no time below the vertical there; unwrapped it would count the whole half (issue 26)."""
    from empc_cli.core.runner import resolve_config
    from empc_cli.studies.auv import run

    config = resolve_config("auv", {"mpc.controller": "C1", "run.offset_m": 20.0})
    config["run"]["duration_s"] = 20.0
    trace = run.run(config, None)
    theta = trace.x.values[:, auv.THETA]
    before = auv_metrics(trace)["time_theta_below_vertical_s"]
    half = theta.size // 2
    theta[half:] -= 2 * np.pi  # the same attitude, one turn further
    m = auv_metrics(trace)
    assert m["looped"]
    assert m["time_theta_below_vertical_s"] == before
    assert np.max(np.abs(theta[half:])) > np.pi  # unwrapped, all of it is below -pi/2


def test_every_reading_has_its_runs_and_the_spec_reading_is_one_of_them():
    from empc_cli.core.runner import EXPERIMENTS, resolve_config
    from empc_cli.studies.auv import cases
    from empc_cli.studies.auv.claims import CLAIMS

    exp = EXPERIMENTS["auv"]
    mpc = resolve_config("auv", {})["mpc"]
    assert (mpc["terminal_weight"], mpc["input_matrix"], mpc["horizon"]) in cases.READINGS
    assert len(cases.READINGS) == 12 and len(set(cases.READINGS)) == 12
    for claim in CLAIMS:  # every claim's every case has a run under every reading
        for reading in cases.READINGS:
            for case in claim.cases:
                config = resolve_config("auv", exp.cases[cases.reading_case(case, reading)])
                assert config["mpc"]["terminal_weight"] == reading[0]
                assert config["mpc"]["horizon"] == reading[2]
                assert config["mpc"]["controller"] == exp.cases[case]["mpc.controller"]
                if not case.startswith("C7"):
                    assert config["mpc"]["input_matrix"] == reading[1]


def test_readings_label_names_the_readings_that_hold():
    from empc_cli.studies.auv.tables import readings_label

    assert readings_label([]) == "holds under none of the 12 readings (tableS3_6)"
    assert readings_label([], seeded=True) == (
        "holds under none of the 12 readings (tableS3_6, seed 0)"
    )
    label = readings_label([("Q", "3.42", 20), ("Q", "3.42", 30), ("dare", "3.44", 40)])
    assert label == (
        "holds under 3 of 12 readings (tableS3_6): S=Q, Bhat (3.42), Np 20, 30; "
        "S=dare, Bhat (3.44), Np 40"
    )


def test_readings_table_writes_nothing_while_a_run_is_missing(tmp_path):
    from empc_cli.studies.auv.tables import readings_table

    assert readings_table(tmp_path, tmp_path, "note") == []
    assert not (tmp_path / "tables").exists()


def test_ledger_and_card_carry_the_readings(tmp_path):
    """The ledger's ``readings`` comes from the study's ``tables/*.readings.json``; the card
    prints it under the claim."""
    import json

    from empc_cli.claims import ClaimResult
    from empc_cli.report.gallery import _claims_html
    from empc_cli.report.ledger import claim_readings, read_claims, write_claims
    from empc_cli.studies.auv.claims import CLAIMS

    claim = next(c for c in CLAIMS if c.id == "auv-c2-50-fails")
    assert claim_readings(tmp_path) == {}
    (tmp_path / "tables").mkdir()
    label = "holds under 1 of 12 readings (tableS3_6): S=dare, Bhat (3.42), Np 20"
    (tmp_path / "tables" / "tableS3_6.readings.json").write_text(json.dumps({claim.id: label}))
    write_claims([ClaimResult(claim, False, 0.0, 7.9, 1)], tmp_path / "claims.json")
    (record,) = read_claims(tmp_path / "claims.json")
    assert record["readings"] == label
    assert label in _claims_html([record])
    assert "readings" not in _claims_html([{**record, "readings": None}])


def test_readings_table_evaluates_each_claim_on_its_readings_runs(tmp_path, monkeypatch):
    """Two readings (S = Q and dare at Np = 20) and one claim on short runs: the cells are
    the claim's predicate on that reading's trace (C1's first move from 20 m saturates with
    the DARE's S, not with S = Q at this horizon), and the label names the one that holds."""
    import json

    import pandas as pd

    from empc_cli.core.runner import EXPERIMENTS, resolve_config, trace_path
    from empc_cli.core.trace import write_trace
    from empc_cli.studies.auv import cases, claims, run, tables

    readings = (("Q", "3.42", 20), ("dare", "3.42", 20))
    monkeypatch.setattr(tables, "READINGS", readings)
    monkeypatch.setattr(tables, "READING_HORIZONS", (20,))
    claim = next(c for c in claims.CLAIMS if c.id == "auv-input-saturates")
    monkeypatch.setattr(claims, "CLAIMS", [claim])
    first = {}
    for reading in readings:
        case = cases.reading_case("C1-offset20", reading)
        overrides = {**EXPERIMENTS["auv"].cases[case], "run.duration_s": 1.0}
        trace = run.run(resolve_config("auv", overrides), None)
        write_trace(trace_path(tmp_path, "auv", case), trace)
        first[reading[0]] = float(trace.u.values[0, 0])
    assert first["dare"] == pytest.approx(0.5) and first["Q"] < 0.49
    written = tables.readings_table(tmp_path, tmp_path, "note")
    frame = pd.read_csv(tmp_path / "tables" / "tableS3_6.csv")
    assert list(frame["S"]) == ["Q", "dare"] and list(frame["holds Np=20"]) == [False, True]
    np.testing.assert_allclose(frame["value Np=20"], [first["Q"], first["dare"]])
    labels = json.loads((tmp_path / "tables" / "tableS3_6.readings.json").read_text())
    assert labels == {
        claim.id: "holds under 1 of 2 readings (tableS3_6): S=dare, Bhat (3.42), Np 20"
    }
    assert tmp_path / "tables" / "tableS3_6.md" in written

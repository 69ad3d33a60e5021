"""Claims added in issue 26 (items 10 and 13): each can fail on a trivial answer and holds on
an ideal one."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np

from empc_cli.core.runner import EXPERIMENTS, claims, resolve_config
from empc_cli.core.trace import Trace

BY_ID = {c.id: c for c in claims()}


@cache
def _ss_kalman() -> Trace:
    exp = EXPERIMENTS["pe-mpc"]
    return exp.run(resolve_config("pe-mpc", exp.cases["ss-kalman"]), None)


def _with(tr: Trace, name: str, values: np.ndarray) -> Trace:
    signal = getattr(tr, name)
    return replace(
        tr, **{name: replace(signal, values=values.reshape(signal.values.shape)), "metrics": {}}
    )


def test_the_plant_left_at_rest_fails_the_away_from_rest_claim() -> None:
    claim, tr = BY_ID["pe-ssk-leaves-rest"], _ss_kalman()
    holds, value = claim.predicate({"ss-kalman": tr})
    assert holds and value > 3
    at_rest = _with(tr, "u", np.zeros_like(tr.u.values))
    holds, value = claim.predicate({"ss-kalman": at_rest})
    assert not holds and value == 0.0


def test_the_sine_claim_passes_on_the_set_point_and_fails_on_zero() -> None:
    claim, tr = BY_ID["pe-ssk-follows-sine"], _ss_kalman()
    ideal = _with(tr, "y", tr.extra["setpoint"].values[:, 0].copy())
    holds, value = claim.predicate({"ss-kalman": ideal})
    assert holds and abs(value - 1.0) < 1e-9
    flat = _with(tr, "y", np.zeros_like(tr.y.values))
    holds, value = claim.predicate({"ss-kalman": flat})
    assert not holds and abs(value) < 1e-12


def test_the_measurement_itself_does_not_reject_the_tic_noise() -> None:
    from empc_cli.studies.pbr.claims import TIC_REJECTION, tic_error_ratio

    exp = EXPERIMENTS["pbr"]
    tr = exp.run(resolve_config("pbr", exp.cases["batch-ukf"]), None)
    assert tic_error_ratio(tr) <= TIC_REJECTION
    x_hat = tr.x_hat.values.copy()
    x_hat[:, tr.x_hat.names.index("TIC")] = tr.y.values[:, 0]
    raw = replace(tr, x_hat=replace(tr.x_hat, values=x_hat), metrics={})
    assert abs(tic_error_ratio(raw) - 1.0) < 1e-12


@cache
def _unobservable(case: str) -> Trace:
    exp = EXPERIMENTS["unobservable"]
    return exp.run(resolve_config("unobservable", exp.cases[case]), None)


def test_the_ekf_loop_s_collapsed_estimate_drifts_and_the_ukf_s_does_not() -> None:
    """unobs-ukf-no-drift on the EKF loop (x_hat stuck at 0 while x drifts) fails."""
    claim = BY_ID["unobs-ukf-no-drift"]
    holds, value = claim.predicate({"ukf": _unobservable("ukf")})
    assert holds, value
    holds, value = claim.predicate({"ukf": _unobservable("ekf")})
    assert not holds, value


def test_the_bayes_bound_is_low_where_the_state_is_observable() -> None:
    """The exact filter reads a drifting state (|x| ~ 1, x^3 informative) well: on the EKF
    loop's records its tracking ratio is far below the threshold, so the bound claim fails
    there; on the UKF loop (|x| ~ 0.3) it holds."""
    claim = BY_ID["unobs-bayes-ukf-loop"]
    holds, value = claim.predicate({"ukf": _unobservable("ukf")})
    assert holds, value
    holds, value = claim.predicate({"ukf": _unobservable("ekf")})
    assert not holds and value < 0.5, value


def test_a_claim_field_names_a_table_and_a_figure() -> None:
    from empc_cli.report.ledger import figure_ids

    assert figure_ids("table5_3;fig5_04") == ["table5_3", "fig5_04"]
    assert figure_ids("table5_3; fig3_02-03") == ["table5_3", "fig3_02", "fig3_03"]
    assert "fig5_04" in figure_ids(BY_ID["pbr-ukf-mse-below-ekf"].figure)


def test_check_prints_a_hypothesis_with_its_own_words(capsys) -> None:
    """empc check: HOLDS / DOES NOT HOLD for claims the thesis never made, counted apart; an
    expected hypothesis that does not hold still counts as failing (exit 1)."""
    from empc_cli.claims import ClaimResult
    from empc_cli.cli import _print_claims

    ours, thesis = BY_ID["unobs-bayes-ukf-loop"], BY_ID["unobs-ukf-tracks"]
    assert ours.hypothesis and ours.expected and not thesis.hypothesis
    rows = [
        ClaimResult(ours, True, 1.0, 0.97, 3),
        ClaimResult(ours, False, 0.0, 0.5, 3),
        ClaimResult(thesis, False, 0.0, 0.97, 3),
    ]
    counts = _print_claims(rows)
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert " HOLDS " in lines[1] and "ours, not in the thesis: Structural bound" in lines[1]
    assert " DOES NOT HOLD " in lines[2] and " FINDING " in lines[3]
    assert counts["holds"] == 1 and counts["does not hold"] == 1 and counts["finding"] == 1
    assert counts["fail"] == 1  # the expected hypothesis that did not hold
    assert "our hypotheses (not in the thesis): 1 hold, 1 do not" in lines[-1]


def test_here_leads_the_finding_text_and_names_seed_0_when_seeded() -> None:
    """Claim.here: what the traces show, before the statistic (issue 26, items 1-4)."""
    from empc_cli.claims import Claim, evaluate
    from empc_cli.report.ledger import claim_record
    from empc_cli.report.records import finding_text

    def here(traces):
        return f"x is {traces['c']}"

    kw = {"predicate": lambda t: (False, 2.0), "here": here, "expected": False}
    claim = Claim("k", "fig4_01", "the thesis says so", "a statistic", "< 1", "e", ("c",), **kw)
    unseeded = claim_record(evaluate(claim, [{"c": 5}]))
    assert unseeded["here"] == "x is 5"
    assert finding_text(unseeded).startswith("Thesis: the thesis says so. Here: x is 5; a stat")
    seeded = replace(claim, seeded=True)
    assert evaluate(seeded, [{"c": 7}, {"c": 8}]).here == "on seed 0, x is 7"
    assert evaluate(replace(claim, here=None), [{"c": 5}]).here == ""


def test_claims_read_the_metrics_their_run_recorded(tmp_path, short_unobservable_trace):
    """run_metrics: the recorded metrics of a trace read without its per-step data, the
    same numbers the metric function gives on the trace; a trivialised trace (metrics
    emptied) gets them computed from its replaced estimate."""
    from empc_cli.claims import run_metrics, trivial_estimate
    from empc_cli.core.trace import read_trace, write_trace
    from empc_cli.studies.unobservable.metrics import unobservable_metrics

    path = write_trace(tmp_path / "ukf.h5", short_unobservable_trace)
    lazy = read_trace(path, lazy=True)
    recorded = run_metrics(lazy, unobservable_metrics)
    assert "t" not in vars(lazy)  # no per-step data read
    assert recorded == unobservable_metrics(read_trace(path))
    zero = trivial_estimate(("ukf",))({"ukf": lazy})["ukf"]
    computed = run_metrics(zero, unobservable_metrics)
    assert computed == unobservable_metrics(zero) != recorded


def test_each_claim_is_evaluated_as_soon_as_its_runs_are_in(tmp_path, monkeypatch):
    """evaluate_claims: a claim is evaluated once its own runs are in, while the engine has
    the other claims' runs still to do (no serial tail of claims after every run), and gives
    what it gives with every trace already there."""
    from empc_cli.core import runner
    from empc_cli.core.engine import Engine
    from empc_cli.report import ledger
    from empc_cli.studies.unobservable.claims import CLAIMS

    chosen = [c for c in CLAIMS if c.id in ("unobs-ekf-control-zero", "unobs-pf-regulates")]
    monkeypatch.setattr(runner, "claims", lambda experiments=None: chosen)
    traces_then: dict[str, int] = {}
    evaluate = ledger.evaluate

    def recording(claim, per_seed):
        traces_then[claim.id] = len(list(tmp_path.rglob("*.h5")))
        return evaluate(claim, per_seed)

    monkeypatch.setattr(ledger, "evaluate", recording)
    with Engine(0) as engine:  # dearest first: the PF runs, then the EKF runs
        rows = ledger.evaluate_claims(tmp_path, 2, engine, None)
        assert traces_then == {"unobs-pf-regulates": 2, "unobs-ekf-control-zero": 4}
        again = ledger.evaluate_claims(tmp_path, 2, engine, None)  # every trace kept
    assert [r.claim.id for r in rows] == [c.id for c in chosen]  # in the claims' order
    for row, kept in zip(rows, again, strict=True):
        assert (row.passed, row.fraction, repr(row.values)) == (
            kept.passed,
            kept.fraction,
            repr(kept.values),
        )

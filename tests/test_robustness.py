"""Robustness over the priors: priors never reach a run, designs are reproducible, validity
rules reject what they state, and the analysis finds a planted dependence."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from empc_cli.core import robustness as rb
from empc_cli.core.config import config_sha256, load_priors, spec_path
from empc_cli.core.runner import resolve_config
from empc_cli.core.sweep import _TableWriter
from empc_cli.errors import EmpcError
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv import robustness as auv_rules

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ("auv", "pbr", "pe-mpc", "unobservable")


@pytest.mark.parametrize("name", STUDIES)
def test_priors_are_not_run_config(name, tmp_path):
    """resolve_config drops [priors]: the config and hash are those of the spec without it."""
    assert load_priors(name)
    assert "priors" not in resolve_config(name, {})
    text = spec_path(name).read_text()
    stripped = tmp_path / spec_path(name).name
    stripped.write_text(text[: text.index("\n[priors]")] + "\n")
    assert load_priors(name, tmp_path) == {}
    with_priors = config_sha256(resolve_config(name, {}))
    assert with_priors == config_sha256(resolve_config(name, {}, stripped))


@pytest.mark.parametrize("name", STUDIES)
def test_priors_cover_the_spec_and_derive_keeps_it(name):
    """Every prior names a spec key and contains its value; the spec's own set, with its
    derived values recomputed, is the spec (same hash)."""
    assert rb.priors(name)  # raises on an unknown key or a range leaving out the value
    same = rb.sample_config(name, {})
    assert config_sha256(same) == config_sha256(resolve_config(name, {}))


def test_auv_derived_propeller_speed_balances_thrust():
    """Independent of derive(): solve thrust(u0) = drag for a faster vehicle by bisection on
    the propeller curve, compare."""
    config = rb.sample_config("auv", {"plant.surge_speed_m_s": 1.6})
    p = auv.AuvParams.from_spec(config)
    x = np.zeros(6)
    x[0] = 1.6

    def net(nu: float) -> float:
        q = auv.AuvParams.from_spec(
            {**config, "plant": {**config["plant"], "propeller_speed_rev_s": nu}}
        )
        return float(auv.surge_force(x, 0.0, q))

    assert math.isclose(p.propeller_speed_rev_s, brentq(net, 0.1, 100.0), rel_tol=1e-9)
    assert p.propeller_speed_rev_s > 5.76  # faster vehicle, more thrust needed


def test_design_is_seeded_and_prefix_stable():
    small, large = rb.design("pe-mpc", 3), rb.design("pe-mpc", 6)
    assert small.sets == large.sets[:3]
    assert small.sets == rb.design("pe-mpc", 3).sets
    assert len({json.dumps(s, sort_keys=True) for s in large.sets}) == 6


@pytest.mark.parametrize(
    "name, point, reason",
    [
        ("auv", {"plant.damping_matrix[2][2]": 100.0}, "unstable trim"),
        ("pbr", {"continuous.mu_max_true": 0.01}, "washout (no steady state)"),
        (
            "pe-mpc",
            {"ss.kalman.sine_amplitude": 2.0, "ss.kalman.sine_period": 20.0},
            "sinusoid faster than the input bound allows",
        ),
        ("pe-mpc", {"fir.base.thetas[1]": [-0.5, -0.2, -0.3]}, "new FIR plant with reversed gain"),
        # x_hat0 = 0: the EKF would start on the unobservable point, its gain 0 from step one
        ("unobservable", {"estimator.x_hat0": 0.0}, "initial estimate outside 2 sd of P0"),
        ("unobservable", {"estimator.x_hat0": 0.79}, "initial estimate outside 2 sd of P0"),
    ],
)
def test_validity_rules_reject(name, point, reason):
    assert rb.invalid(name, rb.sample_config(name, {})) == ""
    assert rb.invalid(name, rb.sample_config(name, point)) == reason


def test_unobservable_rule_edge_and_symmetric_bound():
    """The 2-sd edge of the x_hat0 rule (sqrt(0.02) = 0.1414), computed here, not read from
    the rule; the drawn input bound gives u_min = -u_max."""
    edge = 2 * math.sqrt(0.02)
    inside = rb.sample_config("unobservable", {"estimator.x_hat0": 0.5 - 0.99 * edge})
    outside = rb.sample_config("unobservable", {"estimator.x_hat0": 0.5 + 1.01 * edge})
    assert rb.invalid("unobservable", inside) == ""
    assert rb.invalid("unobservable", outside) != ""
    config = rb.sample_config("unobservable", {"controller.u_max": 3.5})
    assert config["controller"]["u_min"] == -3.5


def test_the_study_claims_are_those_its_cases_decide():
    """The PBR study runs the particle filters (three FINDINGs read them) but leaves out the
    PF-vs-UKF timing; section 5.4's study evaluates every claim of the experiment."""
    from empc_cli.core.runner import claims

    pbr = {c.id for c in rb.experiment_claims("pbr")}
    assert {"pbr-pfpar-mse-below-ekf", "pbr-pf-mse-near-ukf", "pbr-pfpar-mu-toward-true"} <= pbr
    assert "pbr-pf-costlier-than-ukf" not in pbr
    unobs = {c.id for c in claims() if c.experiment == "unobservable"}
    assert {c.id for c in rb.experiment_claims("unobservable")} == unobs
    finding = [c for c in claims() if not c.expected and c.experiment in rb.ROBUST_CASES]
    assert all(rb.not_studied(c) == "" for c in finding)


def test_auv_default_is_non_minimum_phase():
    poles, zeros = auv_rules.poles_and_zeros(resolve_config("auv", {}))
    assert np.all(poles.real < 0) and np.any(zeros.real > 0)


@pytest.mark.parametrize(
    "share, expected",
    [(1.0, rb.LABELS[0]), (0.9, rb.LABELS[0]), (0.5, rb.LABELS[1]), (0.1, rb.LABELS[2])],
)
def test_labels(share, expected):
    assert rb.label(share) == expected


def test_summary_finds_a_planted_dependence(tmp_path):
    """Rows written by hand: pe-base-converges holds exactly when the new plant's first
    coefficient is above its median; the summary must give that share and name it."""
    samples, seeds = 8, 2
    des = rb.design("pe-mpc", samples)
    key = "fir.base.thetas[1][0]"
    cut = float(np.median([s[key] for s in des.sets]))
    writer = _TableWriter(rb.table_path(tmp_path, "pe-mpc"), sorted(des.points(seeds)[0]))
    for point in des.points(seeds):
        config = rb.sample_config("pe-mpc", point)
        row = {**point, "config_sha256": config_sha256(config), "status": "ok", "error": ""}
        row["wall_s"] = 0.0
        for claim in rb.experiment_claims("pe-mpc"):
            row[f"holds:{claim.id}"] = 1.0
            row[f"value:{claim.id}"] = 0.0
        row["holds:pe-base-converges"] = float(point[key] > cut)
        writer.add(row)
    writer.flush()
    rb.export(tmp_path, "pe-mpc", des, seeds, {"test": True})
    assert rb.study_status(tmp_path, "pe-mpc") == rb.Status(samples, 0, samples, seeds)
    frame = rb.summarise(tmp_path, "pe-mpc").set_index("claim")
    base = frame.loc["pe-base-converges"]
    assert base["share"] == 0.5 and base["label"] == "calibration-dependent"
    assert base["deciding parameters"].startswith(f"{key} (rho +")
    assert frame.loc["pe-sp-converges", "label"] == "holds robustly"
    assert rb.robustness_labels(tmp_path)["pe-base-converges"]["sets"] == samples
    like, text = rb.thesis_like(tmp_path, "pe-mpc")
    best = like.set_index("parameter").loc[key, "thesis-like set"]
    assert best > cut and "pe-base-converges" in text
    from empc_cli.claims import ClaimResult
    from empc_cli.report.ledger import read_claims, write_claims

    claim = next(c for c in rb.experiment_claims("pe-mpc") if c.id == "pe-base-converges")
    ledger = write_claims([ClaimResult(claim, True, 1.0, 0.0, 10)], tmp_path / "claims.json")
    assert read_claims(ledger)[0]["robustness"]["label"] == "calibration-dependent"


def test_unknown_study_and_no_priors():
    with pytest.raises(EmpcError, match="no robustness study"):
        rb.run_robustness("receding", 2, 1, Path("unused"), None, None)  # type: ignore[arg-type]
    with pytest.raises(EmpcError, match="no \\[priors\\]"):
        rb.priors("receding")


def test_cli_bad_samples_is_one_line_exit_2():
    res = subprocess.run(
        [sys.executable, "-m", "empc_cli", "robustness", "auv", "--samples", "0"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert res.returncode == 2 and "--samples" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_ledger_and_check_carry_the_label(tmp_path):
    """claims.json records the robustness of a claim; the check line of a FINDING shows it."""
    from empc_cli.claims import ClaimResult
    from empc_cli.cli import _robust_note
    from empc_cli.core.runner import claims
    from empc_cli.report.ledger import read_claims, write_claims

    claim = next(c for c in claims() if c.id == "pe-sp-tracks")  # a FINDING
    result = ClaimResult(claim, False, 0.2, 0.5, 10)
    robust = {
        claim.id: {"label": "structural finding", "share": 0.05, "ci95": [0, 0.2], "sets": 20}
    }
    assert _robust_note(result, robust).startswith(" [robustness: structural finding, thesis")
    assert "not studied, its study has not run" in _robust_note(result, {})
    passing = ClaimResult(claim, True, 0.9, 0.5, 10)
    assert _robust_note(passing, robust) == ""  # the label goes with FINDINGs
    (record,) = read_claims(write_claims([result], tmp_path / "claims.json"))
    # no study under tmp_path: the committed one is read (what an installed empc ships)
    assert rb.recorded(tmp_path, "pe-mpc") != tmp_path
    assert record["robustness"] == rb.robustness_labels(tmp_path)[claim.id]
    assert record["robustness"]["sets"] > 0


def _planted_study(tmp_path: Path, samples: int = 4, seeds: int = 2) -> rb.Design:
    """A pe-mpc study of hand-written rows (every claim holds), exported as ``empc
    robustness`` exports one."""
    des = rb.design("pe-mpc", samples)
    writer = _TableWriter(rb.table_path(tmp_path, "pe-mpc"), sorted(des.points(seeds)[0]))
    for point in des.points(seeds):
        config = rb.sample_config("pe-mpc", point)
        row = {**point, "config_sha256": config_sha256(config), "status": "ok", "error": ""}
        row |= {"wall_s": 1.0, "cpu_s": 0.5}
        row |= {f"holds:{c.id}": 1.0 for c in rb.experiment_claims("pe-mpc")}
        writer.add(row)
    writer.flush()
    rb.export(tmp_path, "pe-mpc", des, seeds, {"test": True})
    return des


def test_export_records_the_command_and_reads_back(tmp_path):
    """The exported study names its command, commit and date and is read from the CSV alone
    (the working table may be gone: a fresh clone has only the committed files)."""
    _planted_study(tmp_path)
    meta = json.loads(rb.meta_path(tmp_path, "pe-mpc").read_text())
    assert meta["command"] == "empc robustness pe-mpc --samples 4 --seeds 2"
    assert meta["commit"] and meta["date"].endswith("Z") and meta["rows_ok"] == 8
    shutil.rmtree(rb.table_path(tmp_path, "pe-mpc"))  # a table folder
    frame = rb.summarise(tmp_path, "pe-mpc")
    assert (frame["sets"] == 4).all() and (frame["label"] == "holds robustly").all()


def test_stale_rows_are_named_and_left_out(tmp_path):
    """A row whose config hash the current spec and priors no longer give (here: its hash
    edited, and the record's fingerprint from another spec) is stale: its set is left out
    and counted, and the check line says so."""
    _planted_study(tmp_path)
    rows = rb.rows_path(tmp_path, "pe-mpc")
    text = rows.read_text().splitlines()
    first = text[1].split(",")
    sha_column = text[0].split(",").index("config_sha256")
    first[sha_column] = "0" * 64
    rows.write_text("\n".join([text[0], ",".join(first), *text[2:]]) + "\n")
    meta_file = rb.meta_path(tmp_path, "pe-mpc")
    meta = json.loads(meta_file.read_text())
    meta_file.write_text(json.dumps(meta | {"fingerprint": "of another spec"}))
    status = rb.study_status(tmp_path, "pe-mpc")
    assert status == rb.Status(3, 1, 4, 2)
    assert rb.recorded(tmp_path, "pe-mpc") == tmp_path  # its own study, not the committed one
    (line,) = [line for line in rb.study_lines(tmp_path) if line.startswith("robustness pe-mpc")]
    assert "1 sets STALE" in line
    assert (rb.summarise(tmp_path, "pe-mpc")["sets"] == 3).all()


def test_rows_on_other_cases_are_rerun_and_serve_their_claims(tmp_path):
    """A row run on other cases (another ``cases`` digest, or a row without one that lacks a
    claim of the study: the study gained a case) is rerun by the next study; until then a
    set counts for a claim only where every seed has its value. A row on the current cases
    whose predicate raised (NaN) is not rerun."""
    _planted_study(tmp_path)
    assert rb._outdated(tmp_path, "pe-mpc") == frozenset()  # every claim present: current
    frame = rb._read_rows(rb.rows_path(tmp_path, "pe-mpc"))
    claim = rb.experiment_claims("pe-mpc")[0].id
    frame["cases"] = frame["cases"].astype(object)  # blank: rows written without a digest
    frame.loc[frame["set"] == 0, "cases"] = "0" * 16  # set 0: another case list
    frame.loc[frame["set"] == 1, f"holds:{claim}"] = math.nan  # set 1: no value, no digest
    frame.loc[frame["set"] == 2, "cases"] = rb.cases_digest("pe-mpc")
    frame.loc[frame["set"] == 2, f"holds:{claim}"] = math.nan  # a predicate that raised
    frame.to_csv(rb.rows_path(tmp_path, "pe-mpc"), index=False)
    assert rb.study_status(tmp_path, "pe-mpc") == rb.Status(4, 0, 4, 2, 2)
    summary = rb.summarise(tmp_path, "pe-mpc").set_index("claim")["sets"]
    assert summary[claim] == 2 and (summary.drop(claim) == 4).all()
    shutil.rmtree(rb.table_path(tmp_path, "pe-mpc"))  # a table folder
    rb._seed_table(tmp_path, "pe-mpc")
    hashes = rb._read_rows(rb.rows_path(tmp_path, "pe-mpc")).set_index("set")["config_sha256"]
    assert rb._outdated(tmp_path, "pe-mpc") == frozenset(hashes.loc[[0, 1]])


def test_a_study_resumes_from_its_exported_rows(tmp_path):
    """Without the working table (a fresh clone), the committed rows seed it: nothing reruns."""
    _planted_study(tmp_path)
    shutil.rmtree(rb.table_path(tmp_path, "pe-mpc"))  # a table folder
    from empc_cli.core.engine import Engine

    with Engine(workers=0) as engine:
        _, (ran, kept, failed) = rb.run_robustness("pe-mpc", 4, 2, tmp_path, engine, None)
    assert (ran, kept, failed) == (0, 8, 0)


def test_a_summary_is_worked_out_once_per_rows_file(tmp_path, monkeypatch):
    """``empc all`` asks for a study's summary three times (figure, table, ledger labels):
    the second call is the first's frame, not worked out again (a copy: a caller's edit
    stays its own), and a rewritten rows file is summarised anew."""
    _planted_study(tmp_path)
    claims = rb.experiment_claims
    calls = []
    monkeypatch.setattr(rb, "experiment_claims", lambda name: calls.append(name) or claims(name))
    first = rb.summarise(tmp_path, "pe-mpc")
    first["sets"] = -1
    calls.clear()
    again = rb.summarise(tmp_path, "pe-mpc")
    assert calls == [] and (again["sets"] == 4).all()
    rows = rb.rows_path(tmp_path, "pe-mpc")
    frame = rb._read_rows(rows)
    frame[frame["set"] != 3].to_csv(rows, index=False)
    assert (rb.summarise(tmp_path, "pe-mpc")["sets"] == 3).all() and calls


def test_the_washout_rule_stops_at_the_deciding_level():
    """pbr's rule asks whether max(growth) over the biomass levels is above 0; stopping at
    the first level that decides it gives the same answer on every list, NaN first, NaN
    later, all negative, one positive at the end, and evaluates no level after it."""
    from empc_cli.studies.pbr.robustness import _grows_somewhere

    rng = np.random.default_rng(0)
    nan = float("nan")
    lists = [[nan, -1.0], [-1.0, nan], [-1.0, nan, 2.0], [-2.0, -1.0], [-1.0, 0.0], [0.0, 1e-300]]
    for _ in range(300):
        values = rng.normal(-1.0, 1.0, rng.integers(1, 8)).tolist()
        values = [nan if rng.random() < 0.15 else v for v in values]
        lists.append(values)
    for values in lists:
        asked: list[int] = []

        def growth(x: int, values: list[float] = values, asked: list[int] = asked) -> float:
            asked.append(x)
            return values[x]

        got = _grows_somewhere(growth, list(range(len(values))))
        assert got == (not max(values) <= 0.0), values
        assert asked == list(range(len(asked))) and (not got or len(asked) <= len(values))
        if got and not math.isnan(values[0]):
            assert values[asked[-1]] > 0.0  # stopped at the first level above 0

"""Chapter 3 run wiring: short closed loops, the trace contents, reproducibility, metrics,
registry, and the ``empc run auv`` command line."""

from __future__ import annotations

import numpy as np
import pytest

from empc_cli.core.runner import EXPERIMENTS, resolve_config
from empc_cli.core.trace import Trace, read_trace, write_trace
from empc_cli.errors import EmpcError
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv import run as auv_run
from empc_cli.studies.auv.metrics import auv_metrics, median, reversals, settling_time
from tests.helpers import empc

SHORT = {"run.duration_s": 20.0, "run.offset_m": 20.0}


def short_config(controller: str, **overrides: object) -> dict:
    return resolve_config("auv", {**SHORT, "mpc.controller": controller, **overrides})


@pytest.fixture(scope="module")
def traces(tmp_path_factory) -> dict[str, Trace]:
    """20 s from 20 m for C1 and C4 with the EKF, written and read back."""
    folder = tmp_path_factory.mktemp("auv")
    out = {}
    for controller in ("C1", "C4"):
        path = write_trace(folder / f"{controller}.h5", auv_run.run(short_config(controller)))
        out[controller] = read_trace(path)
    return out


@pytest.mark.parametrize("controller", ["C1", "C4"])
def test_short_run_writes_a_valid_trace(traces, controller) -> None:
    trace = traces[controller]
    T = 100  # 20 s / 0.2 s
    assert trace.experiment == "auv" and trace.case == f"{controller}-offset20"
    assert trace.t_units == "s" and trace.t.shape == (T,) and trace.t[1] == pytest.approx(0.2)
    assert trace.x.names == ["u", "w", "q", "theta", "kappa", "x_f"]
    assert trace.x.units == ["m/s", "m/s", "rad/s", "rad", "m", "rad/s"]
    assert trace.u.names == ["beta"] and trace.u.units == ["rad"]
    assert trace.y.names == ["kappa_measured"] and trace.y.values.shape == (T, 1)
    assert trace.x_hat.values.shape == (T, 6) and trace.x_hat.names == trace.x.names
    np.testing.assert_array_equal(trace.x_hat.col("u"), 1.2)  # u held at u0, not estimated
    position = trace.extra["position"]
    assert position.names == ["x_c", "z_c", "theta_c"] and position.values.shape == (T, 3)
    assert np.isfinite(position.values).all()
    ctl = trace.groups["controller"]
    for name in (
        "cond_hessian",
        "status",
        "qp_status",
        "solve_time_s",
        "step_time_s",
        "linearise_time_s",
        "assemble_time_s",
        "cost",
        "weight_R",
    ):
        assert ctl[name].shape == (T,), name
    assert ctl["status"].dtype.kind == "i" and (ctl["status"] == 0).all()
    est = trace.groups["estimator"]
    assert est["P"].shape == (T, 6, 6) and est["gain"].shape == (T, 6, 1)
    assert (est["P"][:, 0, :] == 0).all() and (est["gain"][:, 0] == 0).all()
    beta = trace.u.values[:, 0]
    assert np.isfinite(beta).all() and np.abs(beta).max() <= 0.5
    assert beta[0] > 0.0  # from above the MPC dives first
    if controller == "C1":
        assert beta[0] == pytest.approx(0.5)  # at the bound (auv-input-saturates)
    kappa = trace.x.col("kappa")
    assert kappa[0] == 20.0 and kappa[-1] < 10.0  # descending towards the target
    z_c = position.col("z_c")
    assert z_c[-1] > 10.0  # z down: the vehicle went down
    assert trace.metrics == pytest.approx(auv_metrics(trace), nan_ok=True)


def test_weights_in_the_trace(traces) -> None:
    np.testing.assert_array_equal(traces["C1"].groups["controller"]["weight_R"], 150.0)
    kappa_hat = traces["C4"].x_hat.col("kappa")
    np.testing.assert_allclose(traces["C4"].groups["controller"]["weight_R"], kappa_hat**2 + 150)
    # (3.34): the larger weight during the descent gives a better-conditioned Hessian
    c4 = traces["C4"].metrics["median_cond_hessian_transient"]
    assert c4 < traces["C1"].metrics["median_cond_hessian_transient"]


def test_ekf_tracks_kappa_from_the_altimeter(traces) -> None:
    for trace in traces.values():
        assert trace.metrics["ekf_kappa_rms_error_m"] < 0.1  # altimeter noise sd 0.2 m
        error = trace.x_hat.col("kappa")[0] - trace.x.col("kappa")[0]
        assert abs(error) < 1.0  # the first reading fixes kappa_hat (P0 sd 100 m)


def test_same_seed_same_trace_other_seed_other_noise() -> None:
    first = auv_run.run(short_config("C5", **{"run.duration_s": 6.0}))
    again = auv_run.run(short_config("C5", **{"run.duration_s": 6.0}))
    other = auv_run.run(short_config("C5", **{"run.duration_s": 6.0, "run.seed": 7}))
    for name in ("x", "u", "y", "x_hat"):
        np.testing.assert_array_equal(getattr(first, name).values, getattr(again, name).values)
    np.testing.assert_array_equal(first.extra["position"].values, again.extra["position"].values)
    for name in ("P", "gain"):
        np.testing.assert_array_equal(
            first.groups["estimator"][name], again.groups["estimator"][name]
        )
    assert not np.array_equal(first.y.values, other.y.values)
    # the sea floor (xi) is the same in every run: same x_f
    np.testing.assert_array_equal(first.x.col("x_f"), other.x.col("x_f"))


def test_true_state_feedback_has_no_estimator_group() -> None:
    trace = auv_run.run(short_config("C3", **{"run.estimator": "true", "run.duration_s": 4.0}))
    assert "estimator" not in trace.groups
    np.testing.assert_array_equal(trace.x_hat.values, trace.x.values)
    assert np.isnan(trace.metrics["ekf_kappa_rms_error_m"])


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ({"run.offset_m": -5.0}, "run.offset_m = -5.0 must be > 0"),
        ({"run.estimator": "ukf"}, "run.estimator = 'ukf' must be one of"),
        ({"mpc.controller": "C9"}, "mpc.controller = 'C9' must be one of"),
        ({"run.substeps": 0}, "run.substeps = 0 must be >= 1"),
    ],
)
def test_bad_spec_values_are_empc_errors(override, fragment) -> None:
    with pytest.raises(EmpcError, match=fragment):
        auv_run.run(short_config("C1", **override))


def test_metric_definitions_on_synthetic_data() -> None:
    t = 0.2 * np.arange(10)
    kappa = np.array([5.0, 3.0, 1.2, 0.5, -1.0, 0.2, 0.1, 0.0, 0.0, 0.0])
    assert settling_time(t, kappa) == pytest.approx(0.8)  # last |kappa| >= 1 at t = 0.8
    assert np.isnan(settling_time(t, np.full(10, 2.0)))  # never settles
    assert settling_time(t, np.zeros(10)) == 0.0
    # moves +0.1, +0.01 (ignored), -0.2, +0.3, +0.1: sign changes among big moves = 2
    assert reversals(np.cumsum([0.0, 0.1, 0.01, -0.2, 0.3, 0.1])) == 2


def test_median_is_numpys_to_the_bit() -> None:
    """metrics.median (without numpy.ma) gives np.median's and np.nanmedian's bits: odd and
    even sizes on both sides of np.nanmedian's small-array path (600), ties, NaN, inf, all
    NaN, empty."""
    rng = np.random.default_rng(30)
    draws = [rng.lognormal(3, 4, n) for n in (1, 2, 3, 4, 599, 600, 601, 1000, 1001)]
    draws += [
        np.round(rng.normal(size=50), 1),
        np.array([np.inf, 1.0]),
        np.array([-np.inf, np.inf]),
    ]
    with_nan = [np.where(rng.random(d.size) < 0.2, np.nan, d) for d in draws]
    with_nan += [np.full(3, np.nan), np.array([])]
    with np.errstate(invalid="ignore"), pytest.warns(RuntimeWarning):  # numpy's all-NaN
        for values in draws + with_nan:
            for mine, numpys in (
                (median(values), np.median(values)),
                (median(values, skip_nan=True), np.nanmedian(values)),
            ):
                same_bits = np.array(mine).tobytes() == np.array(float(numpys)).tobytes()
                assert same_bits or (np.isnan(mine) and np.isnan(numpys)), values  # (NaN's sign)


def test_loop_detection_on_the_unwrapped_angle(traces) -> None:
    trace = traces["C1"]
    x = trace.x.values.copy()
    x[50:, auv.THETA] -= 2 * np.pi  # a loop: theta passes -pi
    looped = Trace(**{**trace.__dict__, "x": type(trace.x)(x, trace.x.names, trace.x.units)})
    m = auv_metrics(looped)
    assert m["looped"] and not m["converged"]
    assert not trace.metrics["looped"]


def test_registry_has_the_18_thesis_runs_c7_and_their_figures() -> None:
    exp = EXPERIMENTS["auv"]
    # 18 thesis runs + C7 x 20, 50, 100 m (table3_2), then tableS3_6's: the 18 under each of
    # the 12 readings (S x Bhat x Np) and C7's 3 under each of the 6 (S x Np)
    assert len(exp.cases) == 21 + 18 * 12 + 3 * 6
    assert exp.cases["C4-offset50-Sdare-B344-Np20"] == {
        "mpc.controller": "C4",
        "run.offset_m": 50.0,
        "mpc.terminal_weight": "dare",
        "mpc.input_matrix": "3.44",
        "mpc.horizon": 20,
    }
    assert "mpc.input_matrix" not in exp.cases["C7-offset100-SQ-Np40"]
    assert exp.cases["C7-offset50"] == {"mpc.controller": "C7", "run.offset_m": 50.0}
    assert exp.cases["C4-offset100"] == {"mpc.controller": "C4", "run.offset_m": 100.0}
    assert exp.figures["C1-offset20"] == ("fig3_02", "fig3_03")
    assert exp.figures["C6-offset100"] == ("fig3_32", "fig3_33")
    assert "fig3_34" in exp.figures["C3-offset100"] and "fig3_35" in exp.figures["C4-offset20"]
    figure_ids = [f for ids in exp.figures.values() for f in ids[:2]]
    assert sorted(figure_ids) == [f"fig3_{n:02d}" for n in range(2, 34)]
    config = resolve_config("auv", exp.cases["C3-offset50"])
    assert exp.case_of(config) == "C3-offset50" and exp.steps_of(config) == 1000


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--controller", "C1", "--offset", "-5"], "--offset"),
        (["--controller", "C9", "--offset", "20"], "'C9' is not one of"),
        (["--controller", "C1"], "give --controller and --offset, or --all"),
        (["--all", "--offset", "20"], "--all runs the 21 registered cases"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(args, fragment) -> None:
    res = empc("run", "auv", *args)
    assert res.returncode == 2, res.stderr
    assert fragment in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr


def test_cli_run_writes_the_trace_and_keeps_it(tmp_path) -> None:
    args = ("run", "auv", "--controller", "C6", "--offset", "30", "--duration", "2")
    res = empc(*args, "--seed", "3", "--results", str(tmp_path), "--quiet")
    assert res.returncode == 0, res.stderr
    trace = read_trace(tmp_path / "traces" / "auv" / "C6-offset30.h5")
    assert trace.steps == 10 and trace.seed == 3 and trace.x.col("kappa")[0] == 30.0
    again = empc(*args, "--seed", "3", "--results", str(tmp_path))
    assert "kept" in again.stdout


def _results(metrics: dict) -> dict:
    """The metrics that are results (wall times left out)."""
    return {k: v for k, v in metrics.items() if not k.endswith("time_s")}


@pytest.mark.parametrize("controller", ["C1", "C3", "C7"])
def test_a_metrics_only_run_takes_cond_over_the_transient_with_the_same_metrics(controller):
    """Inside core.runner.metrics_only (a sweep row) cond(H) is computed over the transient
    only, NaN after it, and every metric is the same number as in the full run."""
    from empc_cli.core.runner import metrics_only
    from empc_cli.studies.auv.metrics import transient_steps

    config = short_config(controller, **{"run.duration_s": 40.0, "run.offset_m": 10.0})
    full = auv_run.run(config)
    with metrics_only():
        part = auv_run.run(config)
    transient = transient_steps(full.t, full.x.col("kappa"))
    assert 0 < transient.sum() < transient.size  # settled inside the run: a part is left out
    cond_full = full.groups["controller"]["cond_hessian"]
    cond_part = part.groups["controller"]["cond_hessian"]
    np.testing.assert_array_equal(cond_part[transient], cond_full[transient])
    assert np.isnan(cond_part[~transient]).all() and np.isfinite(cond_full).all()
    assert _results(part.metrics) == _results(full.metrics)
    np.testing.assert_array_equal(part.u.values, full.u.values)


def test_a_sweep_row_is_a_metrics_only_run(monkeypatch):
    """core.sweep.metric_row runs inside metrics_only (and the full runs outside it)."""
    from empc_cli.core import runner
    from empc_cli.core.sweep import metric_row

    seen = []
    monkeypatch.setattr(
        auv_run, "auv_metrics", lambda trace: seen.append(runner.for_metrics_only()) or {}
    )
    config = short_config("C1", **{"run.duration_s": 1.0})
    metric_row("auv", {"mpc.controller": "C1"}, config)
    auv_run.run(config)
    assert seen == [True, False]

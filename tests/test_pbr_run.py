"""Photobioreactor runs: surrogate determinism, CSV path, filter moments vs Monte Carlo, CLI."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from empc_cli.core.runner import EXPERIMENTS, resolve_config
from empc_cli.core.trace import read_trace
from empc_cli.errors import EmpcError
from empc_cli.studies.pbr import data as pbr_data
from empc_cli.studies.pbr import figures as report_pbr
from empc_cli.studies.pbr import run as pbr
from tests.helpers import empc


def _config(**overrides):
    return resolve_config("pbr", {"run.mode": "continuous", **overrides})


@pytest.fixture(scope="module")
def surrogate_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("pbr") / "surrogate.csv"
    return pbr_data.write_csv(pbr_data.surrogate(_config(), 4), path)


def test_same_seed_same_data_for_every_filter_other_seed_other_data():
    a, b = pbr_data.surrogate(_config(), 3), pbr_data.surrogate(_config(), 3)
    np.testing.assert_array_equal(a.tic, b.tic)
    np.testing.assert_array_equal(a.X_offline, b.X_offline)
    c = pbr_data.surrogate(_config(), 4)
    assert not np.array_equal(np.isnan(a.tic), np.isnan(c.tic))
    exp = EXPERIMENTS["pbr"]
    runs = {
        f: exp.run(_config(**{"estimator.filter": f, "run.seed": 3}), None) for f in ("ekf", "ukf")
    }
    # the thesis's handling: the UKF sees the zero-order hold of the same samples the EKF
    # sees at the sample instants only
    y_ekf, y_ukf = runs["ekf"].y.values[:, 0], runs["ukf"].y.values[:, 0]
    sampled = np.isfinite(y_ekf)
    assert 0 < sampled.sum() < sampled.size and np.all(np.isfinite(y_ukf))
    np.testing.assert_array_equal(y_ekf[sampled], y_ukf[sampled])
    held = pbr.Replay(pbr_data.surrogate(_config(), 3), hold=True).tic
    np.testing.assert_array_equal(y_ukf, held)
    np.testing.assert_array_equal(runs["ekf"].x.values, runs["ukf"].x.values)
    again = exp.run(_config(**{"estimator.filter": "ukf", "run.seed": 3}), None)
    np.testing.assert_array_equal(again.x_hat.values, runs["ukf"].x_hat.values)


def test_the_surrogate_truth_is_computed_once_and_handed_out_as_a_copy():
    """Seeds of one mode share the true states (computed once per process): each data set
    gets the compiled trajectory's very numbers in its own array; another mu_max, other
    states."""
    from empc_cli.studies.pbr import model

    cfg = _config()
    first = pbr_data.surrogate(cfg, 5).x_true
    first[:] = 0.0  # a caller writing into its data set changes no other's
    again = pbr_data.surrogate(cfg, 6).x_true
    mode = cfg["continuous"]
    dt, substeps = float(cfg["run"]["dt_h"]), int(cfg["run"]["substeps"])
    u = pbr_data.input_profile(mode, np.arange(again.shape[0]) * dt)
    direct = model.trajectory(
        np.array([mode["X0"], mode["TIC0"]], dtype=float), float(mode["mu_max_true"]),
        np.ascontiguousarray(u[:-1]), dt, substeps, model.PbrParams.from_config(cfg["model"]),
    )  # fmt: skip
    assert again.tobytes() == direct.tobytes()
    other = pbr_data.surrogate(_config(**{"continuous.mu_max_true": 1.5 * mode["mu_max_true"]}), 5)
    assert not np.array_equal(other.x_true, again)


def test_surrogate_follows_the_spec():
    cfg = _config()
    data = pbr_data.surrogate(cfg, 0)
    cont = cfg["continuous"]
    gaps = np.diff(data.t[np.isfinite(data.tic)])
    assert gaps.min() >= 1.0 and gaps.max() <= 6.0  # U(1, 6) h rounded to the 0.5 h grid
    assert set(np.diff(data.t_offline)) <= set(cont["count_gaps_h"])
    assert data.u[0, 0] == cont["F_levels"][0] and data.u[-1, 0] == cont["F_levels"][-1]
    rel = data.X_offline / data.x_true[np.searchsorted(data.t, data.t_offline), 0] - 1.0
    assert 0.02 < rel.std() < 0.15  # 7 % counting noise


def test_csv_round_trip(surrogate_csv):
    original = pbr_data.surrogate(_config(), 4)
    loaded = pbr_data.load_csv(surrogate_csv, _config())
    np.testing.assert_allclose(loaded.t, original.t)
    np.testing.assert_allclose(loaded.u, original.u, rtol=1e-9)
    np.testing.assert_allclose(loaded.tic, original.tic, rtol=1e-9)
    np.testing.assert_allclose(loaded.X_offline, original.X_offline, rtol=1e-9)
    assert loaded.x_true is None


def _broken(path, frame):
    frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize(
    "change, fragment",
    [
        (lambda f: f.drop(columns="TIC_mol_per_l"), "missing column(s) TIC_mol_per_l"),
        (lambda f: f.assign(time_h=f["time_h"][::-1].to_numpy()), "strictly increasing"),
        (lambda f: f.assign(TIC_mol_per_l=f["TIC_mol_per_l"] * 1000), "TIC must be in mol/l"),
        (lambda f: f.assign(X_1e9cell_per_l=f["X_1e9cell_per_l"] * 1e9), "1e9 cell/l"),
        (lambda f: f.assign(F_in_l_per_h=f["F_in_l_per_h"] * 1000), "F in l/h"),
        (lambda f: f.assign(pH="seven"), "non-numeric"),
    ],
)
def test_bad_csv_is_a_clear_error(surrogate_csv, tmp_path, change, fragment):
    bad = _broken(tmp_path / "bad.csv", change(pd.read_csv(surrogate_csv)))
    with pytest.raises(EmpcError) as err:
        pbr_data.load_csv(bad, _config())
    assert fragment in str(err.value)


def test_csv_without_optional_columns_uses_the_spec(surrogate_csv, tmp_path):
    frame = pd.read_csv(surrogate_csv)[["time_h", "F_in_l_per_h", "TIC_mol_per_l"]]
    data = pbr_data.load_csv(_broken(tmp_path / "min.csv", frame), _config())
    assert np.all(data.u[:, 2] == _config()["continuous"]["pH"])
    assert data.t_offline.size == 0


def _prediction(kind, x0, P0, u, **options):
    """One filter prediction from (x0, P0), in filter coordinates; and the filter."""
    cfg = _config(**{"estimator.filter": kind})
    inner = pbr.make_filter(cfg, pbr_data.surrogate(cfg, 0), **options).inner
    inner.x_hat, inner.P = x0.copy(), P0.copy()
    inner.predict(u)
    return inner


def test_one_step_prediction_moments_match_monte_carlo():
    # Filter coordinates: X (1e9 cell/l), TIC (mmol/l); a smooth region of the model.
    x0, P0 = np.array([6.0, 4.4]), np.diag([0.8**2, 0.3**2])
    u = np.array([0.025, 120.0, 6.8, 0.02])
    ukf, ekf = _prediction("ukf", x0, P0, u), _prediction("ekf", x0, P0, u)
    f = _prediction("ukf", x0, P0, u, compiled_ukf=False).f  # the UKF's f: points as rows
    rng = np.random.default_rng(7)
    n = 8000
    Z = rng.multivariate_normal(x0, P0, n)
    W = rng.multivariate_normal(np.zeros(2), ukf.Q_w, n)
    F = f(Z, u, W)
    mc_m, mc_P = F.mean(axis=0), np.cov(F.T)
    se = np.sqrt(np.diag(mc_P) / n)
    assert np.all(np.abs(ukf.x_hat - mc_m) < 4 * se)
    np.testing.assert_allclose(np.diag(ukf.P), np.diag(mc_P), rtol=0.06)
    np.testing.assert_allclose(np.diag(ekf.P), np.diag(mc_P), rtol=0.06)
    # the EKF mean is f(x0): its second-order bias in TIC exceeds the UKF's
    assert abs(ekf.x_hat[1] - mc_m[1]) > abs(ukf.x_hat[1] - mc_m[1])


def test_parameter_filter_appends_mu_max_and_keeps_x_positive():
    trace = EXPERIMENTS["pbr"].run(
        _config(**{"estimator.filter": "ukf-param", "continuous.X_hat0": 0.3}), None
    )
    assert trace.x_hat.names == ["X", "TIC", "mu_max"]
    assert trace.x.names == ["X", "TIC"]
    assert np.all(trace.x_hat.col("X") >= trace.config["model"]["X_floor"])
    assert trace.groups["estimator"]["P"].shape == (trace.steps, 3, 3)


def test_cli_runs_data_file_and_exports(tmp_path, surrogate_csv):
    out = tmp_path / "s.csv"
    res = empc("data", "export", "pbr", "--out", str(out), "--seed", "4")
    assert res.returncode == 0, res.stderr
    assert pd.read_csv(out).equals(pd.read_csv(surrogate_csv))
    trace_file = tmp_path / "t.h5"
    res = empc(
        "run",
        "pbr",
        "--mode",
        "continuous",
        "--filter",
        "ekf",
        "--data",
        str(out),
        "--out",
        str(trace_file),
        "-q",
    )
    assert res.returncode == 0, res.stderr
    trace = read_trace(trace_file)
    assert trace.x is None and trace.metrics["data_source"] == "s.csv"
    assert len(trace.config["run"]["data_sha256"]) == 64


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["run", "pbr", "--mode", "continuous", "--filter", "pf-xyz"], "'pf-xyz' is not one of"),
        (["run", "pbr", "--mode", "batch", "--filter", "ekf", "--data", "x.csv"], "continuous"),
        (["run", "pbr", "--mode", "continuous", "--filter", "ekf", "--data", "x.csv"], "x.csv"),
    ],
)
def test_cli_bad_input_is_one_line(args, fragment, tmp_path):
    res = empc(*args, "--results", str(tmp_path))
    assert res.returncode == 2
    assert fragment in res.stderr and res.stderr.count("\n") == 1


def test_zero_order_hold_reuses_the_last_sample():
    data = pbr_data.surrogate(_config(), 2)
    held = pbr.Replay(data, hold=True)
    sampled = np.flatnonzero(np.isfinite(data.tic))
    for k in (sampled[1] - 1, sampled[1], sampled[-1], data.t.size - 1):
        last = sampled[sampled <= k][-1]
        assert held.measure(np.zeros(2), k, None)[0] == data.tic[last]
    assert np.isnan(pbr.Replay(data).measure(np.zeros(2), sampled[1] - 1, None)[0])


def _pf_run(filter_, **overrides):
    return EXPERIMENTS["pbr"].run(_config(**{"estimator.filter": filter_, **overrides}), None)


def test_every_filter_records_its_step_time_for_the_companion_table():
    traces = []
    for f in pbr.FILTERS:
        trace = _pf_run(f, **{"continuous.duration_h": 20.0, "estimator.pf_particles": 50})
        step = trace.groups["estimator"]["step_time_s"]
        assert step.shape == (trace.steps,) and np.all(step > 0)
        assert trace.metrics["median_filter_step_time_s"] == np.median(step)
        traces.append(trace)
    rows = report_pbr.tableS5_3_rows(traces)
    assert [r["filter"] for r in rows] == [report_pbr.FILTER_LABELS[f] for f in pbr.FILTERS]
    for row, trace in zip(rows, traces, strict=True):
        ms = 1e3 * np.median(trace.groups["estimator"]["step_time_s"])
        assert row["median time per filter step [ms]"] == pytest.approx(ms)
    assert rows[3]["thesis MSE (Table 5.3)"] == report_pbr.NONE  # no thesis value for a PF
    rows, shown = report_pbr.table5_3_rows(traces[:3], [{t.case: t for t in traces}] * 2)
    assert [r["seeds"] for r in rows] == [2, 2, 2]
    assert [r["MSE vs true X median"] for r in rows] == [r["MSE vs true X (seed)"] for r in rows]
    assert shown[0]["thesis MSE (Table 5.3)"] == "13.60"  # two decimals, as the thesis


def test_measurement_handling_per_filter():
    for how, ekf, ukf in (("thesis", False, True), ("zoh", True, True), ("samples", False, False)):
        for f, held in (("ekf", ekf), ("ukf", ukf), ("ukf-param", ukf)):
            config = _config(**{"estimator.filter": f, "run.measurement": how})
            assert pbr.holds_samples(config) is held
    with pytest.raises(EmpcError, match="run.measurement"):
        pbr.holds_samples(_config(**{"run.measurement": "hold"}))


def test_particle_filter_run_is_deterministic_for_a_seed():
    short = {"continuous.duration_h": 60.0, "estimator.pf_particles": 200, "run.seed": 2}
    a, b = _pf_run("pf-param", **short), _pf_run("pf-param", **short)
    np.testing.assert_array_equal(a.x_hat.values, b.x_hat.values)
    np.testing.assert_array_equal(a.groups["estimator"]["P"], b.groups["estimator"]["P"])
    other = _pf_run("pf-param", **short, **{"estimator.pf_stream": 2})
    assert not np.array_equal(a.x_hat.values, other.x_hat.values)  # the PF's own stream
    np.testing.assert_array_equal(a.y.values, other.y.values)  # same data set


def test_particle_floor_is_numpys_maximum_on_the_first_column():
    # the compiled floor of the PF's particles against its numpy form, a NaN and ties included
    Z = np.random.default_rng(1).normal(0.3, 0.5, size=(400, 3))
    Z[[0, 5], 0], Z[7, 0], Z[9, 1] = np.nan, 0.2, -5.0
    want = Z.copy()
    want[:, 0] = np.maximum(want[:, 0], 0.2)
    got = pbr._floor_first_column(Z, 0.2)
    assert got is Z  # in place
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got[0, 0]) and got[9, 1] == -5.0


def test_particle_filters_are_finite_positive_and_learn_mu_max():
    # X_hat0 = 0.3 with sd 1: a third of the prior lies below the floor before projection
    pf = _pf_run("pf", **{"continuous.X_hat0": 0.3})
    par = _pf_run("pf-param", **{"continuous.X_hat0": 0.3})
    assert pf.x_hat.names == ["X", "TIC"] and par.x_hat.names == ["X", "TIC", "mu_max"]
    floor = par.config["model"]["X_floor"]
    for trace in (pf, par):
        assert np.all(np.isfinite(trace.x_hat.values))
        assert np.all(np.isfinite(trace.groups["estimator"]["P"]))
        assert np.all(trace.x_hat.col("X") >= floor)
    var = par.groups["estimator"]["P"][:, 2, 2]
    assert var[-1] < 0.5 * var[0]  # the data carry information on mu_max
    # the joint filter's TIC estimate follows the samples (a broken likelihood would not)
    k = np.isfinite(par.y.values[:, 0])
    err = par.x_hat.col("TIC")[k] - par.y.values[k, 0]
    assert np.sqrt(np.mean(err**2)) < 2 * par.config["continuous"]["tic_sd"]


def test_cli_runs_the_parameter_particle_filter(tmp_path):
    out = tmp_path / "pf.h5"
    res = empc(
        "run", "pbr", "--mode", "continuous", "--filter", "pf-param", "--out", str(out), "-q"
    )
    assert res.returncode == 0, res.stderr
    trace = read_trace(out)
    assert trace.case == "continuous-pf-param" and trace.x_hat.names[-1] == "mu_max"


@pytest.mark.parametrize("mode", ["continuous", "batch"])
def test_compiled_ekf_equals_the_generic_ekf(mode):
    # model.ekf_update / ekf_predict (one compiled call each) against ExtendedKalmanFilter on
    # the same model, every step of a run (sample instants and NaN between): 1e-12
    cfg = _config(**{"estimator.filter": "ekf", "run.mode": mode})
    data = pbr.load_data(cfg)
    fast, ref = pbr.make_filter(cfg, data), pbr.make_filter(cfg, data, compiled_ekf=False)
    assert type(fast.inner).__name__ == "CompiledEkf"
    replay = pbr.Replay(data, hold=pbr.holds_samples(cfg))
    updates = 0
    for k in range(data.t.size):
        y = replay.measure(np.zeros(2), k, np.random.default_rng(0))
        updates += bool(np.isfinite(y[0]))
        for est in (fast, ref):
            est.update(y)
            est.predict(data.u[k])
        for name in ("x_hat", "P", "gain"):
            want = getattr(ref, name)
            atol = 1e-12 * abs(want).max()
            np.testing.assert_allclose(getattr(fast, name), want, rtol=1e-12, atol=atol)
    assert 0 < updates < data.t.size or mode == "batch"


def _fields(data: pbr_data.PbrData) -> dict:
    return {name: np.asarray(getattr(data, name)) for name in pbr_data.PbrData.__dataclass_fields__}


def _same(a: pbr_data.PbrData, b: pbr_data.PbrData) -> bool:
    fa, fb = _fields(a), _fields(b)
    return all(np.array_equal(fa[k], fb[k], equal_nan=fa[k].dtype.kind == "f") for k in fa)


def test_the_surrogate_is_drawn_once_per_inputs_and_handed_out_as_a_copy(monkeypatch):
    """A data set is drawn once for its exact inputs (the filters' own keys, the filter and
    the measurement handling are not among them) and each caller gets its own arrays; the
    same numbers as a fresh draw; another seed or data key, another data set."""
    pbr_data._DATA.clear()
    base = _config(**{"estimator.filter": "ekf"})
    first = pbr_data.surrogate(base, 7)
    first.tic[:] = 0.0  # a caller writing into its copy changes no other's
    other = _config(**{"estimator.filter": "ukf", "continuous.X_hat0": 2.5,
                       "continuous.sd_X0": 0.7, "run.measurement": "zoh"})  # fmt: skip
    calls = []
    monkeypatch.setattr(pbr_data, "_surrogate", lambda *a: calls.append(a) or None)
    shared = pbr_data.surrogate(other, 7)  # from the cache: no draw
    assert calls == []
    monkeypatch.undo()
    pbr_data._DATA.clear()
    fresh = pbr_data.surrogate(base, 7)
    assert _same(shared, fresh) and np.isfinite(fresh.tic).any()
    assert not _same(pbr_data.surrogate(base, 8), fresh)
    sd = 3.0 * base["continuous"]["tic_sd"]
    noisier = pbr_data.surrogate(_config(**{"continuous.tic_sd": sd}), 7)
    assert not _same(noisier, fresh)
    assert set(pbr_data.SURROGATE_KEYS) < set(base["continuous"])

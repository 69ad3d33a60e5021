"""The compiled augmented UKF (estimation.ukf.CompiledUkf with the kernels of section 5.4 and
of the PBR) against the numpy AugmentedUKF, its reference: the draw, single steps from the
same state, whole runs, the NaN skip, the Cholesky's jitter retry and its failure."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from empc_cli.core.runner import resolve_config
from empc_cli.estimation import AugmentedUKF, CompiledUkf, SigmaPointError
from empc_cli.estimation.ukf import prior_points
from empc_cli.studies.pbr import run as pbr
from empc_cli.studies.unobservable import run as unobservable

PBR_CASES = [("continuous", "ukf"), ("continuous", "ukf-param"), ("batch", "ukf")]


def _normwise(got: np.ndarray, want: np.ndarray) -> float:
    """max |got - want| / max |want| (0 where both are zero)."""
    scale = np.max(np.abs(want))
    return float(np.max(np.abs(got - want)) / scale) if scale > 0 else float(np.max(got != want))


def _assert_same(fast, ref, tol: float) -> None:
    for name in ("x_hat", "P", "gain"):
        got, want = getattr(fast, name), getattr(ref, name)
        assert got.shape == want.shape, name
        assert _normwise(got, want) <= tol, (name, _normwise(got, want))


def _sync(fast: CompiledUkf, ref: AugmentedUKF) -> None:
    """The reference's state (estimate, covariance and the points kept) copied into ``fast``."""
    fast.x_hat, fast.P = ref.x_hat.copy(), ref.P.copy()
    fast._X_x, fast._X_v = ref._X_x.copy(), ref._X_v.copy()


def _unobservable_pair(seed: int = 0):
    est = resolve_config("unobservable", {"estimator.filter": "ukf"})["estimator"]
    return unobservable.make_filter(est, seed), unobservable.make_filter(
        est, seed, compiled_ukf=False
    )


def _pbr_pair(mode: str, kind: str, seed: int = 0):
    cfg = resolve_config("pbr", {"run.mode": mode, "estimator.filter": kind, "run.seed": seed})
    data = pbr.load_data(cfg)
    fast, ref = pbr.make_filter(cfg, data), pbr.make_filter(cfg, data, compiled_ukf=False)
    return fast, ref, data, pbr.Replay(data, hold=pbr.holds_samples(cfg))


@pytest.mark.parametrize("seed", range(4))
def test_prior_points_equal_the_numpy_draw(seed):
    # the compiled draw of blkdiag(P, Q_w, R_v) (5.31)-(5.33) against AugmentedUKF's, for
    # random covariances of the three layouts (L = 3, 5, 7)
    rng = np.random.default_rng(seed)
    for n, n_v in ((1, 1), (2, 1), (3, 1), (2, 2)):
        A = rng.normal(size=(n, n))
        P, Q = A @ A.T + 0.1 * np.eye(n), np.diag(rng.uniform(0.1, 2.0, n))
        R = np.diag(rng.uniform(0.1, 2.0, n_v))
        x = rng.normal(size=n)
        ref = AugmentedUKF(lambda z, u, w: z, lambda z, v: v, Q, R, x, P, 0.7, 2.0, 1.0)
        X_x, X_v, status, jitter = prior_points(x, P, Q, R, ref.gamma)
        assert status == 0 and jitter == 0.0
        np.testing.assert_allclose(X_x, ref._X_x, rtol=0, atol=1e-14 * np.abs(ref._X_x).max())
        np.testing.assert_allclose(X_v, ref._X_v, rtol=0, atol=1e-14 * np.abs(ref._X_v).max())


@pytest.mark.parametrize("seed", range(3))
def test_unobservable_compiled_ukf_equals_the_numpy_ukf(seed):
    # ukf_update / ukf_predict (5.61) against AugmentedUKF on the same model: random
    # measurements (a NaN every 7th step) and inputs of both signs, 80 steps, 1e-12
    fast, ref = _unobservable_pair(seed)
    assert type(fast).__name__ == "CompiledUkf" and type(ref).__name__ == "AugmentedUKF"
    rng = np.random.default_rng(seed)
    skipped = 0
    for k in range(80):
        y = np.array([np.nan]) if k % 7 == 3 else rng.normal(0.0, 2.0, 1)
        u = rng.uniform(-1.0, 1.0, 1)
        for est in (fast, ref):
            est.update(y)
        _assert_same(fast, ref, 1e-12)
        if np.isnan(y[0]):
            skipped += 1
            assert np.all(fast.gain == 0.0)
        for est in (fast, ref):
            est.predict(u)
        _assert_same(fast, ref, 1e-12)
    assert skipped == 11


@pytest.mark.parametrize(("mode", "kind"), PBR_CASES)
@pytest.mark.parametrize("seed", [0, 3])
def test_pbr_compiled_ukf_steps_equal_the_numpy_ukf(mode, kind, seed):
    # model.ukf_update / ukf_predict (the numba map) against AugmentedUKF (the C map where
    # built) from the same state at every step of a run (sample instants, the hold, NaN before
    # the first sample in batch): each step to 1e-13 normwise; the reference's state is copied
    # in after each step, so the differences do not accumulate (that is the next test's)
    fast, ref, data, replay = _pbr_pair(mode, kind, seed)
    assert type(fast.inner).__name__ == "CompiledUkf"
    for k in range(data.t.size):
        y = replay.measure(np.zeros(2), k, np.random.default_rng(0))
        _sync(fast.inner, ref.inner)
        for est in (fast, ref):
            est.update(y)
        _assert_same(fast, ref, 1e-13)
        _sync(fast.inner, ref.inner)
        for est in (fast, ref):
            est.predict(data.u[k])
        _assert_same(fast, ref, 1e-13)
        np.testing.assert_allclose(fast.inner._X_x, ref.inner._X_x, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(fast.inner._X_v, ref.inner._X_v)


def _traces(name: str, overrides: dict, module, monkeypatch) -> tuple:
    """The run of ``overrides`` with the compiled UKF and with the numpy reference."""
    from empc_cli.core.runner import experiment

    config = resolve_config(name, overrides)
    fast = experiment(name).run(config, None)
    with monkeypatch.context() as m:
        m.setattr(module, "make_filter", functools.partial(module.make_filter, compiled_ukf=False))
        ref = experiment(name).run(config, None)
    return fast, ref


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(
    "case",
    [
        ("unobservable", {"estimator.filter": "ukf"}),
        ("pbr", {"run.mode": "continuous", "estimator.filter": "ukf"}),
        ("pbr", {"run.mode": "continuous", "estimator.filter": "ukf-param"}),
        ("pbr", {"run.mode": "batch", "estimator.filter": "ukf"}),
    ],
    ids=["unobservable-ukf", "continuous-ukf", "continuous-ukf-param", "batch-ukf"],
)
def test_compiled_ukf_traces_equal_the_reference_traces(case, seed, monkeypatch):
    # whole runs (the closed loop with the NMPC in section 5.4): the differences of rounding
    # accumulate over the steps; x_hat, P and the gain of every step agree to 2e-12 normwise
    # (measured at most 8.5e-13, the PBR UKF's gain), the metrics to 1e-9 relative
    name, overrides = case
    module = unobservable if name == "unobservable" else pbr
    fast, ref = _traces(name, {**overrides, "run.seed": seed}, module, monkeypatch)
    assert _normwise(fast.x_hat.values, ref.x_hat.values) <= 2e-12
    for key in ("P", "gain"):
        got, want = fast.groups["estimator"][key], ref.groups["estimator"][key]
        assert _normwise(got, want) <= 2e-12, key
    for key, want in ref.metrics.items():
        got = fast.metrics[key]
        if isinstance(want, str) or "time" in key:
            continue
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12, nan_ok=True), key


def _semidefinite_unobservable() -> tuple:
    """The 5.4 pair with P = 0: P^a = blkdiag(0, Q_w, R_v) has no Cholesky factor until the
    jitter is added (singular, positive semidefinite)."""
    fast, ref = _unobservable_pair()
    for est in (fast, ref):
        est.update(np.array([0.4]))
    _sync(fast, ref)
    for est in (fast, ref):
        est.P = np.zeros((1, 1))
    return fast, ref


def test_jitter_retry_gives_the_reference_points():
    _, _, status, jitter = prior_points(np.zeros(1), np.zeros((1, 1)), np.eye(1), np.eye(1), 1.0)
    assert status == 0 and jitter == pytest.approx(1e-9)  # the retry, and it succeeded
    fast, ref = _semidefinite_unobservable()
    for est in (fast, ref):
        est.predict(np.array([0.3]))
    _assert_same(fast, ref, 1e-12)
    np.testing.assert_allclose(fast._X_x, ref._X_x, rtol=1e-13)
    assert np.all(np.isfinite(fast._X_x)) and fast.P[0, 0] > 0.0


def test_jitter_retry_on_a_pbr_covariance():
    # a P with a negative last-ulp eigenvalue (X and TIC perfectly correlated, rounded):
    # the first Cholesky fails, the symmetrised + jittered one succeeds, in both filters
    fast, ref, data, _ = _pbr_pair("continuous", "ukf")
    P = np.array([[1.0, 1.0], [1.0, 1.0 - 1e-15]]) * 1e-3
    inner = fast.inner
    status, jitter = prior_points(inner.x_hat, P, inner.Q_w, inner.R_v, inner.gamma)[2:]
    assert status == 0 and jitter > 0.0  # retried
    _sync(fast.inner, ref.inner)
    for est in (fast.inner, ref.inner):
        est.P = P.copy()
        est.predict(data.u[0])
    _assert_same(fast.inner, ref.inner, 1e-12)


@pytest.mark.parametrize("bad", [np.array([[-1.0]]), np.array([[np.nan]])], ids=["neg", "nan"])
def test_a_covariance_without_a_factor_raises_as_the_reference(bad):
    # after the retry: SigmaPointError with the reference's message, the state unchanged
    fast, ref = _unobservable_pair()
    for est in (fast, ref):
        est.P = bad.copy()
    messages = []
    for est in (fast, ref):
        x_hat = est.x_hat.copy()
        with pytest.raises(SigmaPointError) as info:
            est.predict(np.array([0.3]))
        messages.append(str(info.value).replace(est.name, "UKF"))
        np.testing.assert_array_equal(est.x_hat, x_hat)
    assert messages[0] == messages[1]
    with pytest.raises(SigmaPointError, match="CompiledUkf"):
        CompiledUkf(
            unobservable.ukf_update, unobservable.ukf_predict, [[1.0]], [[1.0]], [0.0], bad,
            1.0, 2.0, 0.0,
        )  # fmt: skip


def test_a_ukf_failure_in_a_run_is_a_failed_sweep_row():
    # the loop lets SigmaPointError through as before: a sweep records the row as failed
    from empc_cli.core.sweep import metric_row

    config = resolve_config("unobservable", {"estimator.filter": "ukf"})
    config["estimator"]["P0"] = -1.0  # past the spec's check (P0 > 0): no Cholesky factor
    row = metric_row("unobservable", {}, config)
    assert row["status"] == "failed" and row["error"].startswith("SigmaPointError: CompiledUkf")

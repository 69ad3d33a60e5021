"""Bootstrap particle filter: convergence to the Kalman filter, resampling, determinism."""

import numpy as np
import pytest

from empc_cli.estimation import KalmanFilter, ParticleFilter
from empc_cli.estimation.particle import systematic_resample

# Linear Gaussian problem: 2 states, 1 measurement, 10 steps of a fixed input/measurement record.
A = np.array([[1.0, 0.1], [-0.2, 0.9]])
B = np.array([[0.0], [0.1]])
C = np.array([[1.0, 0.5]])
Q_W, R_V = np.diag([0.02, 0.01]), np.array([[0.1]])
X0, P0 = np.array([0.5, -0.2]), np.diag([0.2, 0.1])
STEPS = 10


def _record() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    u = np.sin(0.5 * np.arange(STEPS))[:, None]
    x, ys = X0 + rng.multivariate_normal(np.zeros(2), P0), []
    for k in range(STEPS):
        ys.append(C @ x + rng.normal(0.0, np.sqrt(R_V[0, 0]), 1))
        x = A @ x + B @ u[k] + rng.multivariate_normal(np.zeros(2), Q_W)
    return u, np.array(ys)


def _pf(n: int, seed: int, threshold: float = 0.5, constrain=None) -> ParticleFilter:
    return ParticleFilter(
        lambda X, u, W: X @ A.T + u @ B.T + W,
        lambda X, V: X @ C.T + V,
        Q_W,
        R_V,
        X0,
        P0,
        n_particles=n,
        resample_threshold=threshold,
        rng=np.random.default_rng(seed),
        constrain=constrain,
    )


def _final_errors(n: int, seed: int) -> tuple[float, float]:
    """Max |mean error| and max |covariance error| vs the KF after the last update."""
    u, ys = _record()
    kf, pf = KalmanFilter(A, B, C, Q_W, R_V, X0, P0), _pf(n, seed)
    for k in range(STEPS):
        kf.update(ys[k])
        pf.update(ys[k])
        if k < STEPS - 1:
            kf.predict(u[k])
            pf.predict(u[k])
    return float(np.max(np.abs(pf.x_hat - kf.x_hat))), float(np.max(np.abs(pf.P - kf.P)))


def test_pf_converges_to_kf_as_particles_grow():
    """Mean over 3 seeds of the error shrinks ~ 1/sqrt(N); at N = 1e4 mean within 0.02,
    covariance within 0.01 (KF posterior sd ~ 0.2-0.3, so a Monte-Carlo error of
    sd/sqrt(N_eff) with N_eff >= N/2 is ~ 0.004; the tolerances are ~5 of those)."""
    errs = {
        n: np.mean([_final_errors(n, seed) for seed in range(3)], axis=0) for n in (100, 10_000)
    }
    assert errs[10_000][0] < 0.02
    assert errs[10_000][1] < 0.01
    assert errs[10_000][0] < errs[100][0] / 3  # sqrt(100) = 10x in theory
    assert errs[10_000][1] < errs[100][1] / 3


def test_pf_deterministic_for_fixed_seed_and_differs_across_seeds():
    assert _final_errors(500, 7) == _final_errors(500, 7)
    assert _final_errors(500, 7) != _final_errors(500, 8)


def test_nan_measurement_skips_update():
    pf = _pf(200, 0)
    x_before, w_before = pf.x_hat.copy(), pf.weights.copy()
    pf.update(np.array([np.nan]))
    np.testing.assert_array_equal(pf.x_hat, x_before)
    np.testing.assert_array_equal(pf.weights, w_before)
    assert not np.any(pf.gain)


def test_interface_shapes():
    pf = _pf(200, 0)
    pf.update(np.array([0.3]))
    assert pf.x_hat.shape == (2,) and pf.P.shape == (2, 2) and pf.gain.shape == (2, 1)
    pf.predict(np.array([1.0]))
    assert pf.x_hat.shape == (2,)


def test_ess_trigger():
    """Threshold 1.0 resamples at every informative update; a tiny threshold never does
    on a weakly informative one (ESS stays near N)."""
    always, never = _pf(300, 0, threshold=1.0), _pf(300, 0, threshold=1e-3)
    for pf in (always, never):
        pf.update(np.array([0.4]))
    assert always.resample_count == 1 and np.allclose(always.weights, 1 / 300)
    assert never.resample_count == 0 and never.ess > 1e-3 * 300


def test_systematic_resample_is_the_searchsorted_of_the_positions():
    # the compiled walk against its definition in numpy: the same indices and the same draw
    for seed in range(20):
        rng = np.random.default_rng(seed)
        w = rng.random(500) ** 4
        w[rng.integers(0, 500, 50)] = 0.0  # zero weights: equal cumulative sums
        w /= w.sum()
        offset_rng = np.random.default_rng(seed + 100)
        positions = (offset_rng.random() + np.arange(w.size)) / w.size
        cumulative = np.cumsum(w)
        cumulative[-1] = 1.0
        want = np.searchsorted(cumulative, positions, side="right")
        got = systematic_resample(w, np.random.default_rng(seed + 100))
        np.testing.assert_array_equal(got, want)


def test_systematic_resample_counts():
    """Each index appears floor or ceil of N w_i times."""
    w = np.array([0.5, 0.3, 0.15, 0.05])
    counts = np.bincount(systematic_resample(w, np.random.default_rng(1)), minlength=4)
    assert counts.sum() == 4
    assert np.all(np.abs(counts - 4 * w) < 1.0)


@pytest.mark.parametrize("kwargs", [{"n": 1}, {"threshold": 0.0}, {"threshold": 1.5}])
def test_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        _pf(kwargs.get("n", 100), 0, kwargs.get("threshold", 0.5))


def test_constraint_applies_to_prior_and_propagation_only():
    def floor(X):
        X[:, 0] = np.maximum(X[:, 0], 0.4)
        return X

    plain = _pf(2000, 5)
    pf = _pf(2000, 5, constrain=floor)
    assert plain.particles[:, 0].min() < 0.4  # the prior does reach below the floor
    np.testing.assert_array_equal(pf.particles[:, 1], plain.particles[:, 1])  # same draws
    assert pf.particles[:, 0].min() == 0.4 and pf.x_hat[0] > plain.x_hat[0]
    u, ys = _record()
    for k in range(STEPS):
        pf.update(ys[k])
        pf.predict(u[k])
        assert pf.particles[:, 0].min() >= 0.4


@pytest.mark.parametrize("n_y", [1, 2])
def test_compiled_reweight_and_moments_equal_their_numpy_source(n_y):
    # reweight and weighted_moments are numba-compiled from numpy lines; .py_func runs those
    # lines as numpy (the reference): equal to 1e-12, a weight that underflowed to 0 included
    from empc_cli.estimation.particle import measurement_update, reweight, weighted_moments

    rng = np.random.default_rng(8)
    n = 500
    particles = rng.normal(size=(n, 3))
    weights = rng.random(n)
    weights[:3] = 0.0
    weights /= weights.sum()
    Y = np.ascontiguousarray(particles[:, :n_y] ** 2 + 0.1 * rng.normal(size=(n, n_y)))
    y = rng.normal(size=n_y)
    R_v = np.diag(rng.uniform(0.05, 0.2, n_y))
    R_inv = np.linalg.inv(R_v)
    x_hat, P = weighted_moments(weights, particles)
    x_ref, P_ref = weighted_moments.py_func(weights, particles)
    np.testing.assert_allclose(x_hat, x_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12, atol=1e-15)
    w, gain = reweight(particles, weights, x_hat, Y, y, R_v, R_inv)
    with np.errstate(divide="ignore"):
        w_ref, gain_ref = reweight.py_func(particles, weights, x_ref, Y, y, R_v, R_inv)
    np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(gain, gain_ref, rtol=1e-12, atol=1e-15)
    assert np.all(w[:3] == 0.0) and abs(w.sum() - 1.0) < 1e-12 and w.max() > 2.0 / n
    # the one-call update: its parts' numbers (bitwise), and its numpy source to 1e-12
    w2, gain2, ess, x2, P2 = measurement_update(particles, weights, Y, y, R_v, R_inv)
    x_post, P_post = weighted_moments(w, particles)
    for got, part in ((w2, w), (gain2, gain), (x2, x_post), (P2, P_post)):
        np.testing.assert_array_equal(got, part)
    assert ess == pytest.approx(1.0 / np.sum(w**2), rel=1e-14)  # numba's sum, not numpy's
    with np.errstate(divide="ignore"):
        ref = measurement_update.py_func(particles, weights, Y, y, R_v, R_inv)
    for got, want in zip((w2, gain2, ess, x2, P2), ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)


def test_diagonal_noise_factor_scales_the_draws_to_the_same_numbers():
    # Q_W is diagonal: predict multiplies the draws by the standard deviations; the matmul with
    # the Cholesky factor (the general path) gives the same particles, bit for bit
    scaled, product = _pf(2000, 4), _pf(2000, 4)
    assert scaled._Q_sd is not None
    product._Q_sd = None
    for k, u in enumerate(_record()[0]):
        for pf in (scaled, product):
            pf.predict(u)
        np.testing.assert_array_equal(scaled.particles, product.particles, err_msg=f"step {k}")


def test_moments_after_predict_are_those_of_the_propagated_cloud():
    from empc_cli.estimation.particle import weighted_moments

    pf = _pf(500, 2)
    pf.update(np.array([0.3]))
    pf.predict(np.array([1.0]))
    x_hat, P = weighted_moments(pf.weights, pf.particles)
    np.testing.assert_array_equal(pf.x_hat, x_hat)
    np.testing.assert_array_equal(pf.P, P)

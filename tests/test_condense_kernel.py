"""The C kernels of empc_cli/control/_condense.c: the backward condensing against condense
(the Gamma of (3.42)) on random models (H, g and const to 1e-12, H exactly symmetric), and
cond(H) against numpy's SVD (np.linalg.cond) and eigvalsh on random symmetric matrices, well
and ill conditioned, clustered, indefinite and not finite."""

from __future__ import annotations

import shutil
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from empc_cli.control import condensed
from empc_cli.control.condensed import condense, condense_backward

needs_kernel = pytest.mark.skipif(
    not condensed.BACKWARD_KERNEL_BUILT, reason="the C extension control._condense is not built"
)


def test_the_c_kernel_is_built_where_gcc_is():
    """Without gcc or the Python headers the all-CasADi fallback is expected; with them, a
    missing extension is a broken install."""
    headers = Path(sysconfig.get_paths()["include"], "Python.h")
    if shutil.which("gcc") is None or not headers.exists():
        pytest.skip("no gcc or no Python headers: the all-CasADi fallback is expected")
    assert condensed.BACKWARD_KERNEL_BUILT, "control._condense was not built (make venv again)"


def random_weight(rng: np.random.Generator, n: int, rank: int) -> np.ndarray:
    factor = rng.normal(size=(n, rank))
    return factor @ factor.T


def close(actual: np.ndarray, expected: np.ndarray, rel: float = 1e-12) -> bool:
    scale = max(1.0, float(np.max(np.abs(expected))))
    return bool(np.max(np.abs(np.asarray(actual) - expected)) <= rel * scale)


@needs_kernel
@pytest.mark.parametrize("held", [False, True])
@pytest.mark.parametrize(("n", "horizon"), [(5, 30), (5, 12), (3, 7), (7, 4), (5, 1), (1, 6)])
def test_kernel_is_condense_on_random_models(held: bool, n: int, horizon: int):
    """Random dense, non-symmetric A_i (a different one per step unless held), dense B_i,
    c_i, weights Q, S of full and of low rank; n = 5 is the kernel's unrolled case, the
    others its general loops."""
    rng = np.random.default_rng(11)
    count = 1 if held else horizon
    for Q, S in [
        (random_weight(rng, n, n), random_weight(rng, n, n)),
        (random_weight(rng, n, 1), random_weight(rng, n, max(n - 1, 1))),
    ]:
        for _ in range(3):
            A = rng.normal(0.0, 0.5, (count, n, n)) + np.eye(n)
            B, c = rng.normal(size=(count, n)), rng.normal(size=(count, n))
            z0, R = rng.normal(size=n), rng.uniform(0.1, 2.0)
            out = np.full(horizon * horizon + horizon + 1, np.nan)
            args = (A[0], B[0], c[0]) if held else (A, B, c)
            condense_backward(*args, z0, Q, S, R, out)
            reps = horizon if held else 1
            ref = condense(
                np.repeat(A, reps, 0),
                np.repeat(B, reps, 0)[:, :, None],
                z0,
                Q,
                R,
                S,
                c=np.repeat(c, reps, 0),
            )
            H = out[: horizon**2].reshape(horizon, horizon)
            assert np.array_equal(H, H.T)
            assert close(H, ref.H) and close(out[horizon**2 : -1], ref.g)
            assert close(out[-1], ref.const)


@needs_kernel
def test_kernel_rejects_wrong_sizes():
    n, horizon = 5, 4
    A, B, c = np.zeros((horizon, n, n)), np.zeros((horizon, n)), np.zeros((horizon, n))
    Q, z0 = np.eye(n), np.zeros(n)
    with pytest.raises(ValueError, match="wrong buffer sizes"):
        condense_backward(A, B, c, z0, Q, Q, 1.0, np.zeros(horizon * horizon + horizon))
    with pytest.raises(ValueError, match="wrong buffer sizes"):
        condense_backward(A[:3], B, c, z0, Q, Q, 1.0, np.zeros(horizon * horizon + horizon + 1))
    with pytest.raises(ValueError, match="wrong buffer sizes"):
        condense_backward(A, B, c, z0, np.eye(4), Q, 1.0, np.zeros(horizon * horizon + horizon + 1))


def matrix_with_eigenvalues(rng: np.random.Generator, eigenvalues: np.ndarray) -> np.ndarray:
    """A random orthogonal similarity of diag(eigenvalues), exactly symmetric."""
    Q, _ = np.linalg.qr(rng.normal(size=(eigenvalues.size, eigenvalues.size)))
    H = (Q * eigenvalues) @ Q.T
    return (H + H.T) / 2


@needs_kernel
@pytest.mark.parametrize("n", [1, 2, 7, 30, 45])
@pytest.mark.parametrize("condition", [1.0, 10.0, 1e3, 1e6, 1e10])
def test_kernel_cond_is_numpy_cond_on_random_spd(n: int, condition: float):
    """cond(H) of random SPD matrices with a known spectrum (log-spaced, or all but the
    extremes in one cluster, as the AUV's H) against the SVD's cond and the designed value:
    to ~n eps cond(H) relative, the accuracy of any backward-stable eigenvalue method."""
    rng = np.random.default_rng(int(condition) + n)
    spread = np.geomspace(1.0, condition, n)  # n = 1: [1.0], cond 1
    near_one = 1.0 + 1e-7 * (condition - 1.0)
    cluster = np.r_[1.0, np.full(max(n - 2, 0), near_one), condition][-n:] if n > 1 else spread
    designed = condition if n > 1 else 1.0
    stack = np.stack(
        [matrix_with_eigenvalues(rng, e * rng.uniform(0.1, 10.0)) for e in [spread, cluster] * 4]
    )
    cond = condensed.cond_hessians(stack)
    tol = 50 * n * np.finfo(float).eps * condition
    np.testing.assert_allclose(cond, np.linalg.cond(stack), rtol=tol, atol=0)
    np.testing.assert_allclose(cond, condensed.cond_hessians_eigvalsh(stack), rtol=tol, atol=0)
    np.testing.assert_allclose(cond, designed, rtol=tol + 1e-12, atol=0)


@needs_kernel
def test_kernel_cond_special_matrices():
    """Diagonal and tridiagonal input (no reflection needed), identity, indefinite,
    singular, not finite, an empty stack; the kernel's answers are the oracle's."""
    rng = np.random.default_rng(11)
    tri = np.diag(rng.uniform(1, 5, 6)) + np.diag(np.full(5, 0.5), 1) + np.diag(np.full(5, 0.5), -1)
    indefinite = matrix_with_eigenvalues(rng, np.array([-1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    singular = np.zeros((6, 6))
    singular[0, 0] = 1.0
    not_finite = np.eye(6)
    not_finite[2, 3] = np.nan
    infinite = np.eye(6)
    infinite[4, 4] = np.inf
    stack = np.stack(
        [np.diag(np.arange(1.0, 7.0)), tri, np.eye(6), indefinite, singular, not_finite, infinite]
    )
    cond = condensed.cond_hessians(stack)
    assert cond[0] == pytest.approx(6.0, rel=1e-14) and cond[2] == 1.0
    assert cond[1] == pytest.approx(np.linalg.cond(tri), rel=1e-13)
    assert cond[3] == np.inf and cond[4] == np.inf
    assert np.isnan(cond[5]) and np.isnan(cond[6])
    np.testing.assert_array_equal(np.isnan(condensed.cond_hessians_eigvalsh(stack)), np.isnan(cond))
    assert condensed.cond_hessians(np.empty((0, 30, 30))).shape == (0,)


@needs_kernel
def test_kernel_cond_takes_a_list_as_its_stack():
    """A list of (n, n) arrays (the MPC's H of every step, views into other arrays) gives
    the stack's values; matrices of two sizes, a non-square one, a wrong dtype or a wrong
    output size are refused."""
    rng = np.random.default_rng(5)
    flats = [rng.normal(size=(30 * 30 + 31)) for _ in range(4)]
    views = [(f[:900].reshape(30, 30) + f[:900].reshape(30, 30).T) / 2 for f in flats]
    np.testing.assert_array_equal(
        condensed.cond_hessians(views), condensed.cond_hessians(np.stack(views))
    )
    wrong = (
        [np.eye(3), np.eye(4)],
        [np.zeros((3, 4))],
        [np.eye(3, dtype=np.float32)],
    )
    for matrices in wrong:
        with pytest.raises(ValueError, match="square float64"):
            condensed._condense.conditions(matrices, np.empty(len(matrices)))
    with pytest.raises(ValueError, match="one float64 per matrix"):
        condensed._condense.conditions([np.eye(3)], np.empty(2))

"""The C kernel of the backward condensing (empc_cli/control/_condense.c) against condense
(the Gamma of (3.42)) on random models: H, g and const to 1e-12, H exactly symmetric."""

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

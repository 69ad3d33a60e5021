"""The closed loop every experiment shares: measure, estimate, control, step the plant.

Per step k (do-mpc's three lines, plus recording):

1. ``y_k = plant.measure(x_k, k, rng)``
2. ``estimator.update(y_k)`` -> ``x_hat_k|k`` (full state feedback when there is no estimator)
3. ``u_k, info = controller.control(x_hat_k, k)``; ``info`` is recorded under ``controller/``;
   a non-finite x, x_hat, u, P or cost stops the run (:class:`RunFailed`, no trace)
4. ``x_{k+1} = plant.step(x_k, u_k, k, rng)``; ``estimator.predict(u_k)``

All randomness comes from the one ``numpy.random.Generator`` passed in. Arrays are
preallocated on first use (no ``np.append`` per step).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from empc_cli.errors import RunFailed


class Plant(Protocol):
    def measure(self, x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray: ...

    def step(
        self, x: np.ndarray, u: np.ndarray, k: int, rng: np.random.Generator
    ) -> np.ndarray: ...


class Estimator(Protocol):
    x_hat: np.ndarray
    P: np.ndarray
    gain: np.ndarray

    def update(self, y: np.ndarray) -> None: ...

    def predict(self, u: np.ndarray) -> None: ...


class Controller(Protocol):
    def control(self, x_hat: np.ndarray, k: int) -> tuple[np.ndarray, dict[str, object]]: ...


class Recorder:
    """Per-step values by name, in arrays of shape (T, ...) allocated on first use."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.data: dict[str, np.ndarray] = {}

    def put(self, name: str, k: int, value: object) -> np.ndarray:
        """Record ``value`` at step ``k``; returns the array of ``name``."""
        arr = self.data.get(name)
        if arr is None:
            v = np.asarray(value)
            dtype = v.dtype if v.dtype.kind in "iub" else float
            fill = -1 if v.dtype.kind in "iu" else (False if v.dtype.kind == "b" else np.nan)
            arr = self.data[name] = np.full((self.steps, *v.shape), fill, dtype=dtype)
        arr[k] = value
        return arr

    def group(self, prefix: str) -> dict[str, np.ndarray]:
        """The recorded arrays whose names start with ``prefix/``, prefix stripped."""
        cut = len(prefix) + 1
        return {n[cut:]: a for n, a in self.data.items() if n.startswith(prefix + "/")}


StepHook = Callable[[int, Recorder], None]


@dataclass
class LoopResult:
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    rec: Recorder


def simulate(
    plant: Plant,
    controller: Controller,
    x0: np.ndarray,
    steps: int,
    rng: np.random.Generator,
    estimator: Estimator | None = None,
    hooks: list[StepHook] | None = None,
) -> LoopResult:
    """Run ``steps`` closed-loop steps from ``x0``; ``hooks`` run after each step.

    numpy's overflow / invalid / divide warnings are off inside the loop: a diverging run is
    stopped at its first non-finite value by ``_guard_finite``, whose one-line message names
    it, instead of numpy's two-line warning printed beside that message."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _simulate(plant, controller, x0, steps, rng, estimator, hooks)


def _simulate(
    plant: Plant,
    controller: Controller,
    x0: np.ndarray,
    steps: int,
    rng: np.random.Generator,
    estimator: Estimator | None,
    hooks: list[StepHook] | None,
) -> LoopResult:
    rec = Recorder(steps)
    x = np.array(x0, dtype=float)
    known_x = bool(np.all(np.isfinite(x)))  # a data replay has no true state (x is NaN)
    # After its first put (step 0) each recorded array is written in place, ``arr[k] = value``
    # as ``Recorder.put`` does for a known name, without the call and its lookup: the loop
    # runs ~3 million steps per build (docs/performance.md).
    rec_x = rec_u = rec_y = rec_x_hat = rec_P = rec_gain = np.empty(0)  # set at step 0
    info_slots: dict[str, np.ndarray] = {}  # info key -> the array of "controller/<key>"
    for k in range(steps):
        y = plant.measure(x, k, rng)
        if type(y) is not np.ndarray or not y.ndim:
            y = np.atleast_1d(y)
        P: object = 0.0
        if estimator is not None:
            estimator.update(y)
            x_hat = _float_copy(estimator.x_hat)
            P = estimator.P  # read once: the recorder copies it, the guard reads it
            if k:
                rec_P[k] = P
                rec_gain[k] = estimator.gain
            else:
                rec_P = rec.put("estimator/P", k, P)
                rec_gain = rec.put("estimator/gain", k, estimator.gain)
        else:
            x_hat = x.copy()
        u, info = controller.control(x_hat, k)
        if type(u) is not np.ndarray or u.dtype != np.float64 or not u.ndim:
            u = np.atleast_1d(np.asarray(u, dtype=float))
        if k:
            rec_x[k], rec_u[k], rec_y[k], rec_x_hat[k] = x, u, y, x_hat
        else:
            rec_x, rec_u = rec.put("x", k, x), rec.put("u", k, u)
            rec_y, rec_x_hat = rec.put("y", k, y), rec.put("x_hat", k, x_hat)
        total = _finite_sum(x, known_x, x_hat, u, P)
        for name, value in info.items():
            arr = info_slots.get(name)
            if arr is None:
                info_slots[name] = rec.put(f"controller/{name}", k, value)
            else:
                arr[k] = value
            if "cost" in name:
                total += _sum_of(value)
        if not math.isfinite(total):  # some value is not finite, or the sum overflowed
            state = {"x": x} if known_x else {}
            _guard_finite(k, **state, x_hat=x_hat, u=u, P=P, **_costs(info))
        for hook in hooks or ():
            hook(k, rec)
        x = plant.step(x, u, k, rng)
        if type(x) is not np.ndarray or x.dtype != np.float64:
            x = np.asarray(x, dtype=float)
        if estimator is not None:
            estimator.predict(u)
    return LoopResult(rec.data["x"], rec.data["u"], rec.data["y"], rec.data["x_hat"], rec)


def _float_copy(value: object) -> np.ndarray:
    """``np.array(value, dtype=float)``: a fresh float array (``copy`` when it is one)."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value.copy(order="K")
    return np.array(value, dtype=float)


def _sum_of(value: object) -> float:
    """The sum of a value's entries (NaN for a value that is not a number or an array): the
    loop's fast finiteness check before :func:`_guard_finite`, by Python's ``sum`` of
    ``tolist`` (~5x faster than ``ndarray.sum`` on a few entries)."""
    try:
        if isinstance(value, np.ndarray):
            return sum(value.ravel().tolist())
        return float(value)  # type: ignore[arg-type]
    except TypeError:
        return math.nan


def _finite_sum(x: np.ndarray, known_x: bool, x_hat: np.ndarray, u: np.ndarray, P: object) -> float:
    """The sum of every entry of x (when known), x_hat, u and P: finite only when each is
    (the fast path of the guard; the exact per-value check runs only when it is not)."""
    total = sum(x_hat.ravel().tolist()) + sum(u.ravel().tolist()) + _sum_of(P)
    return total + sum(x.ravel().tolist()) if known_x else total


def _costs(info: dict[str, object]) -> dict[str, object]:
    """The controller's cost values (info keys that name a cost)."""
    return {name: value for name, value in info.items() if "cost" in name}


def _guard_finite(k: int, **values: object) -> None:
    """Stop the run when a state, estimate, input, covariance or cost is not finite, naming
    the first such value. The exact check: the loop calls it only when its one sum of all the
    values (:func:`_finite_sum`, :func:`_sum_of`) is not finite; an overflowing sum of finite
    values passes here."""
    for name, value in values.items():
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise RunFailed(f"non-finite {name} at step {k} (the run diverged); no trace written")

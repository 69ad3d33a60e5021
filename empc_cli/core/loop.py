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

    def put(self, name: str, k: int, value: object) -> None:
        arr = self.data.get(name)
        if arr is None:
            v = np.asarray(value)
            dtype = v.dtype if v.dtype.kind in "iub" else float
            fill = -1 if v.dtype.kind in "iu" else (False if v.dtype.kind == "b" else np.nan)
            arr = self.data[name] = np.full((self.steps, *v.shape), fill, dtype=dtype)
        arr[k] = value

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
    info_names: dict[str, str] = {}  # info key -> its recorded name, "controller/<key>"
    for k in range(steps):
        y = np.atleast_1d(plant.measure(x, k, rng))
        P: object = 0.0
        if estimator is not None:
            estimator.update(y)
            x_hat = np.array(estimator.x_hat, dtype=float)
            P = estimator.P  # read once: the recorder copies it, the guard reads it
            rec.put("estimator/P", k, P)
            rec.put("estimator/gain", k, estimator.gain)
        else:
            x_hat = x.copy()
        u, info = controller.control(x_hat, k)
        u = np.atleast_1d(np.asarray(u, dtype=float))
        rec.put("x", k, x)
        rec.put("u", k, u)
        rec.put("y", k, y)
        rec.put("x_hat", k, x_hat)
        for name, value in info.items():
            full = info_names.get(name)
            if full is None:
                full = info_names[name] = f"controller/{name}"
            rec.put(full, k, value)
        state = {"x": x} if known_x else {}
        _guard_finite(k, **state, x_hat=x_hat, u=u, P=P, **_costs(info))
        for hook in hooks or ():
            hook(k, rec)
        x = np.asarray(plant.step(x, u, k, rng), dtype=float)
        if estimator is not None:
            estimator.predict(u)
    return LoopResult(rec.data["x"], rec.data["u"], rec.data["y"], rec.data["x_hat"], rec)


def _costs(info: dict[str, object]) -> dict[str, object]:
    """The controller's cost values (info keys that name a cost)."""
    return {name: value for name, value in info.items() if "cost" in name}


def _guard_finite(k: int, **values: object) -> None:
    """Stop the run when a state, estimate, input, covariance or cost is not finite.

    Fast path: one sum of all values is finite only when every value is; an overflowing sum
    of finite values falls through to the exact per-value check, which then passes. An
    array's few entries are summed by Python (``tolist``): ~5x faster than ``ndarray.sum``
    at these sizes, and this check runs at every step of every run.
    """
    total = 0.0
    try:
        for value in values.values():
            if isinstance(value, np.ndarray):
                total += sum(value.ravel().tolist())
            else:
                total += float(value)  # type: ignore[arg-type]
    except TypeError:  # a value that is not a number or an array: the exact check names it
        total = math.nan
    if math.isfinite(total):
        return
    for name, value in values.items():
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise RunFailed(f"non-finite {name} at step {k} (the run diverged); no trace written")

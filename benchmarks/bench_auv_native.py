"""Per-call time of the AUV runs' CasADi functions: CasADi's VM against their compiled C.

    python benchmarks/bench_auv_native.py [--calls N]

For each per-step function of a C1-C7 run at the spec's parameters (the plant's RK4 step,
the EKF's update and predict, C3/C4's 30 affine models along the plan, C5/C6's one model,
C7's models + J(U) and its cost alone), compiled by ``model_casadi.native`` into a temporary
cache: its VM instructions, the time of hashing its C code (once per process and function),
and the median time per call of the bare evaluation and of ``Evaluator.evaluate`` (with the
copies into its input buffers), VM and compiled in alternating blocks of N calls, 5 each.
docs/performance.md has the numbers.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from empc_cli.core.runner import resolve_config
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv import model_casadi as mc
from empc_cli.studies.auv.mpc import MpcSettings, stage_weight, terminal_weight
from empc_cli.studies.auv.run import EkfSettings


def functions() -> dict[str, tuple[object, tuple]]:
    """name -> (VM function, one set of inputs) at the spec's parameters."""
    config = resolve_config("auv", {})
    p, dt = auv.AuvParams.from_spec(config), config["mpc"]["sample_time_s"]
    ekf, s = EkfSettings.from_spec(config), MpcSettings.from_spec(config)
    horizon, R = s.horizon, s.input_weight
    x, _ = auv.trim(p)
    x[auv.KAPPA] = 50.0
    plan = np.linspace(-0.2, 0.2, horizon)
    P = np.eye(auv.N_STATES - 1).ravel()
    weights = tuple(tuple(map(tuple, W)) for W in (stage_weight(s), terminal_weight(p, s)))
    return {
        "plant step": (mc.plant_step(p, dt, config["run"]["substeps"]), (x, np.zeros(3), 0.1, 0.5)),
        "EKF update": (
            mc.ekf_update(tuple(auv.MEASUREMENT_MATRIX[1:]), ekf.measurement_noise_var),
            (x[1:], P, 49.0),
        ),
        "EKF predict": (mc.ekf_predict(p, dt, ekf.process_noise_var), (x[1:], P, 0.1)),
        "C3/C4 models": (mc.affine_models(p, dt, horizon), (x, plan)),
        "C5/C6 model": (mc.affine_models(p, dt, 0), (x, 0.1)),
        "C7 models + J": (mc.affine_models_cost(p, dt, horizon, *weights, R), (x, plan)),
        "C7 cost": (mc.rollout_cost(p, dt, horizon, *weights, R), (x, plan)),
    }


def per_call_us(call: Callable[[], object], calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="empc-native-") as cache:
        mc.NATIVE_CACHE, mc.COMPILE_MISSING = Path(cache), True
        measure(args.calls)


def measure(calls: int) -> None:
    """Print the table (the functions compiled into mc.NATIVE_CACHE)."""
    print(f"us per call, medians of 5 alternating blocks of {calls} calls")
    print(
        f"{'function':<15}{'instr.':>7}{'hash ms':>8}{'bare VM':>9}{'bare C':>8}"
        f"{'eval VM':>9}{'eval C':>8}{'VM/C':>6}"
    )
    for name, (function, inputs) in functions().items():
        start = time.perf_counter()
        mc.native_library(function)  # type: ignore[arg-type]
        hash_ms = (time.perf_counter() - start) * 1e3
        compiled = mc.native(function)  # type: ignore[arg-type]
        if not mc.is_native(compiled):
            raise SystemExit(f"{name}: not compiled (no C compiler?)")
        vm, fast = mc.Evaluator(function), mc.Evaluator(compiled)  # type: ignore[arg-type]
        times: dict[str, list[float]] = {"bare VM": [], "bare C": [], "eval VM": [], "eval C": []}
        for _ in range(5):
            for label, evaluator in (("VM", vm), ("C", fast)):
                evaluator.evaluate(*inputs)
                times[f"bare {label}"].append(per_call_us(evaluator._evaluate, calls))
                call = functools.partial(evaluator.evaluate, *inputs)
                times[f"eval {label}"].append(per_call_us(call, calls))
        med = {label: statistics.median(values) for label, values in times.items()}
        print(
            f"{name:<15}{function.n_instructions():>7}{hash_ms:>8.1f}"  # type: ignore[attr-defined]
            f"{med['bare VM']:>9.2f}{med['bare C']:>8.2f}{med['eval VM']:>9.2f}"
            f"{med['eval C']:>8.2f}{med['eval VM'] / med['eval C']:>6.2f}"
        )


if __name__ == "__main__":
    main()

"""Step-time benchmark of the chapter 5 filters: python benchmarks/bench_filters.py [STEPS] [--cpu]

The same table as ``empc bench pbr`` and ``empc bench unobservable --steps STEPS`` (default
50): per filter, the median, 90th percentile and maximum of the update + predict wall time
per step, from one run of each filter's case, and for the section 5.4 loops the NMPC step
(``controller/solve_time_s``). Only the run API (``resolve_config``, ``experiment``) is used,
so the script also runs against an older checkout of empc for a before/after comparison: run
the two interleaved and compare ratios (the machine is shared).

``--cpu``: the run modules' ``time.perf_counter`` is replaced by ``time.thread_time`` (CPU time
of the thread), so a step that the scheduler interrupts is not charged for the wait; on a
loaded machine this compares versions far more steadily than wall time (it still counts what
sharing costs the caches).
"""

import os
import sys
import time
import types

import numpy as np

from empc_cli.core.runner import experiment, resolve_config

CASES = {"pbr": ("ekf", "ukf", "ukf-param", "pf", "pf-param"), "unobservable": ("ekf", "ukf", "pf")}


def use_cpu_time() -> None:
    """Make the timed steps of the chapter 5 runs read the thread's CPU time."""
    import importlib

    clock = types.SimpleNamespace(perf_counter=time.thread_time)
    for name in (
        "empc_cli.studies.pbr.run",
        "empc_cli.studies.unobservable.run",
        "empc_cli.control.nmpc",
    ):
        importlib.import_module(name).time = clock


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--cpu"]
    steps = int(args[0]) if args else 50
    cpu = "--cpu" in sys.argv[1:]
    if cpu:
        use_cpu_time()
    clock = "thread CPU" if cpu else "wall"
    print(f"cores={os.cpu_count()}, numpy {np.__version__}; median/p90/max us per step ({clock})")
    from empc_cli.studies.pbr import model  # the PBR rows kernel (older checkouts: numba only)

    print(f"PBR rows kernel: {getattr(model, 'ROWS_KERNEL', 'numba')}")
    for name, filters in CASES.items():
        for kind in filters:
            overrides = {"estimator.filter": kind}
            if name == "unobservable":
                overrides["run.steps"] = steps
            trace = experiment(name).run(resolve_config(name, overrides), None)
            rows = {kind: trace.groups["estimator"]["step_time_s"]}
            if "solve_time_s" in trace.groups.get("controller", {}):
                rows[f"nmpc({kind})"] = trace.groups["controller"]["solve_time_s"]
            for label, seconds in rows.items():
                times = np.asarray(seconds) * 1e6
                print(
                    f"{name:<13}{label:<10}{np.median(times):>10.1f}"
                    f"{np.percentile(times, 90):>10.1f}{times.max():>12.1f}"
                )


if __name__ == "__main__":
    main()

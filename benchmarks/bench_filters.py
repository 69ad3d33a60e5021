"""Step-time benchmark of the chapter 5 filters: python benchmarks/bench_filters.py [STEPS]

The same table as ``empc bench pbr`` and ``empc bench unobservable --steps STEPS`` (default
50): per filter, the median, 90th percentile and maximum of the update + predict wall time
per step, from one run of each filter's case. Only the run API (``resolve_config``,
``experiment``) is used, so the script also runs against an older checkout of empc for a
before/after comparison: run the two interleaved and compare ratios (the machine is shared).
"""

import os
import sys

import numpy as np

from empc_cli.core.runner import experiment, resolve_config

CASES = {"pbr": ("ekf", "ukf", "ukf-param", "pf", "pf-param"), "unobservable": ("ekf", "ukf", "pf")}


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    print(f"cores={os.cpu_count()}, numpy {np.__version__}; median/p90/max us per filter step")
    for name, filters in CASES.items():
        for kind in filters:
            overrides = {"estimator.filter": kind}
            if name == "unobservable":
                overrides["run.steps"] = steps
            trace = experiment(name).run(resolve_config(name, overrides), None)
            times = np.asarray(trace.groups["estimator"]["step_time_s"]) * 1e6
            print(
                f"{name:<13}{kind:<10}{np.median(times):>10.1f}"
                f"{np.percentile(times, 90):>10.1f}{times.max():>12.1f}"
            )


if __name__ == "__main__":
    main()

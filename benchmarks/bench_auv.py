"""Step-time benchmark of the chapter 3 MPC loops: python benchmarks/bench_auv.py [STEPS]

The same as ``empc bench auv --steps STEPS``: closed loops of every AUV controller, C1-C6
(section 3.3) and C7 (SQP nonlinear MPC), with the EKF from 100 m (the default spec
otherwise), per-step medians of the linearisation (rollout, Jacobians, prediction matrices),
QP assembly (condensing), condition number, solver call, C7's line search, EKF step and the
whole controller step (median and max), and the ratio (whole step) / (solver call).
"""

import os
import sys

import numpy as np

from empc_cli.core.runner import resolve_config
from empc_cli.studies.auv.run import benchmark


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 500
    delta = resolve_config("auv", {})["mpc"]["sample_time_s"]
    config = resolve_config("auv", {"run.offset_m": 100.0, "run.duration_s": steps * delta})
    print(f"cores={os.cpu_count()}, numpy {np.__version__}")
    print(benchmark(config))


if __name__ == "__main__":
    main()

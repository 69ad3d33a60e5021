"""Per-step cost of every registered case: python benchmarks/bench_run_costs.py [PASSES]

The measurement behind ``empc_cli.core.engine.STEP_COST_S`` (the order of a command's runs,
dearest first). Every registered case of every experiment with a closed loop is resolved and
run in this process, once to load the compiled kernels and then PASSES times (default 2); a
case's cost is the minimum of its passes of wall time / steps. Prints each case and, per
entry of STEP_COST_S (experiment and controller or filter, "" for the rest), the median over
its cases beside the value in the table. Relative values are what the order uses.
"""

import sys
import time
from collections import defaultdict

import numpy as np

from empc_cli.core.engine import STEP_COST_S
from empc_cli.core.runner import EXPERIMENTS, resolve_config


def main(passes: int) -> None:
    seconds: dict[tuple[str, str], list[float]] = defaultdict(list)
    kinds: dict[tuple[str, str], tuple[str, int]] = {}
    for p in range(passes + 1):
        for name, exp in EXPERIMENTS.items():
            if name not in STEP_COST_S:  # not a closed loop of many steps (receding horizon)
                continue
            for case, overrides in exp.cases.items():
                t0 = time.perf_counter()
                config = resolve_config(name, dict(overrides))
                exp.run(config, None)
                elapsed = time.perf_counter() - t0
                kind = config.get("mpc", {}).get("controller") or config.get("estimator", {}).get(
                    "filter", ""
                )
                steps = exp.steps_of(config)
                kinds[(name, case)] = (str(kind), steps)
                if p > 0:  # pass 0 compiles or loads the kernels
                    seconds[(name, case)].append(elapsed / steps)
    entries: dict[tuple[str, str], list[float]] = defaultdict(list)
    print(f"{'experiment':<13}{'case':<32}{'kind':<10}{'steps':>6}{'ms/step':>9}")
    for (name, case), values in seconds.items():
        kind, steps = kinds[(name, case)]
        entry = kind if kind in STEP_COST_S[name] else ""
        entries[(name, entry)].append(min(values))
        print(f"{name:<13}{case:<32}{kind:<10}{steps:>6}{min(values) * 1e3:>9.3f}")
    print(f"\n{'entry of STEP_COST_S':<24}{'cases':>6}{'median s/step':>15}{'in the table':>14}")
    for (name, entry), values in sorted(entries.items()):
        table = STEP_COST_S[name].get(entry, float("nan"))
        label = f"{name} {entry!r}"
        print(f"{label:<24}{len(values):>6}{np.median(values):>15.2e}{table:>14.2e}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)

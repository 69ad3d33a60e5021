"""CPU time of whole C7 runs (figS3_1's sweep rows): python benchmarks/bench_c7_runs.py

One C7 closed loop (1,000 steps, the spec otherwise) per offset (30, 70, 110, 150 m) and
seed (0, 2), after one short run that loads or builds the CasADi functions; prints each
run's process CPU time in seconds and their total as one JSON line, and whether C7's
functions ran as compiled C (``model_casadi.native_of``, filled by ``empc warm``) or in
CasADi's virtual machine. To compare two checkouts, run it from outside both in alternating
fresh processes (``cd /tmp && PYTHONPATH=<checkout> python <checkout>/benchmarks/...``) and
take the medians of the per-round ratios (docs/performance.md, "C7's SQP evaluations").
"""

import json
import time

import empc_cli
from empc_cli.studies.auv import model_casadi

OFFSETS_M = (30, 70, 110, 150)
SEEDS = (0, 2)


def main() -> None:
    empc_cli.run("auv", "C7-offset100", seed=0, overrides={"run.duration_s": 2.0})
    seconds = {}
    for offset in OFFSETS_M:
        for seed in SEEDS:
            t0 = time.process_time()
            overrides = {"run.offset_m": float(offset)}
            empc_cli.run("auv", "C7-offset100", seed=seed, overrides=overrides)
            seconds[f"{offset}:{seed}"] = round(time.process_time() - t0, 4)
    compiled = getattr(model_casadi, "is_native", None)  # absent in older checkouts
    kinds = {
        fast.name(): compiled is not None and compiled(fast)
        for _, fast in getattr(model_casadi, "_native", {}).values()
    }
    seconds["total"] = round(sum(seconds.values()), 4)
    print(json.dumps({"cpu_s": seconds, "compiled_c": kinds}))


if __name__ == "__main__":
    main()

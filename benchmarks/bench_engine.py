"""Break-even of the run engine: python benchmarks/bench_engine.py [RUNS ...]

For each run count n, two fresh processes make the same n PBR runs (continuous EKF, seeds
0..n-1, metrics only): one in-process, one on a cold 2-worker Dask LocalCluster (start-up,
worker imports and the runs). Prints both wall times and their ratio; the smallest n where
the cluster wins is the break-even that the engine's cost model (``CLUSTER_START_S`` and the
runs' expected seconds, ``empc_cli.core.engine``) should reproduce. The machine is shared:
run the pairs interleaved and read the ratios. For whole commands, in-process against 1 and
2 workers and against an older tree, see bench_sweep.py.
"""

import subprocess
import sys

CHILD = """
import sys, time
start = time.perf_counter()
from empc_cli.core.runner import experiment, resolve_config
from empc_cli.core.engine import Engine

def one(seed):
    cfg = resolve_config("pbr", {"estimator.filter": "ekf", "run.seed": seed})
    return experiment("pbr").run(cfg, None).metrics["mse_counts"]

n, workers = int(sys.argv[1]), int(sys.argv[2])
rows = []
with Engine(workers=workers) as engine:
    engine.map(one, [(s,) for s in range(n)], lambda i, f: rows.append(f.result()))
assert len(rows) == n
print(time.perf_counter() - start)
"""  # workers=2 given explicitly: the Engine uses Dask whatever the count


def timed(n: int, workers: int) -> float:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(n), str(workers)], capture_output=True, text=True
    )
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    return float(out.stdout.split()[-1])


def main() -> None:
    counts = [int(a) for a in sys.argv[1:]] or [1, 2, 4, 8, 16]
    print(f"{'runs':>5}{'in-process s':>14}{'dask 2 s':>10}{'ratio':>8}")
    for n in counts:
        local, dask = timed(n, 0), timed(n, 2)
        print(f"{n:>5}{local:>14.2f}{dask:>10.2f}{local / dask:>8.2f}")


if __name__ == "__main__":
    main()

"""Sweep throughput on Dask: python benchmarks/bench_sweep.py [RUNS] [DURATION_S]

A fixed metrics-only AUV sweep (C1/C4 from 20-100 m, seeds, ``DURATION_S`` simulated
seconds each) run three ways: a plain loop in this process, a LocalCluster with 1 worker
and one with 2 workers. Prints runs per second, the scaling ratio 2 / 1 workers, and the
engine overhead per task, (1-worker time - loop time) / runs. Cluster start-up is timed
separately and left out of the throughput. Dask workers run with one BLAS thread
(``OMP_NUM_THREADS=1``); run with the same for a fair loop: ``OMP_NUM_THREADS=1
OPENBLAS_NUM_THREADS=1 python benchmarks/bench_sweep.py``.
"""

import os
import sys
import time

from empc_cli.core.engine import dask_client, run_tasks
from empc_cli.core.runner import resolve_config
from empc_cli.core.sweep import grid, metric_row, with_seeds


def points(runs: int, duration: float) -> list[dict]:
    axes = {
        "mpc.controller": ["C1", "C4"],
        "run.offset_m": [20.0, 40.0, 60.0, 80.0, 100.0],
        "run.duration_s": [duration],
    }
    return with_seeds(grid(axes), -(-runs // 10))[:runs]


def on_cluster(workers: int, todo: list[dict]) -> tuple[float, float]:
    """(start-up s, sweep s) of the tasks on a fresh LocalCluster of ``workers``."""
    start = time.perf_counter()
    with dask_client(workers, None) as client:
        client.wait_for_workers(workers)
        ready = time.perf_counter()
        rows: list[dict] = []
        args = [("auv", p, resolve_config("auv", p)) for p in todo]
        run_tasks(client, metric_row, args, lambda i, f: rows.append(f))
        assert len(rows) == len(todo)
        return ready - start, time.perf_counter() - ready


def main() -> None:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    duration = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    todo = points(runs, duration)
    print(f"cores={os.cpu_count()}, {len(todo)} AUV runs of {duration:g} s (metrics only)")
    # warm-up: imports and first-call set-up, as a worker has
    metric_row("auv", todo[0], resolve_config("auv", todo[0]))
    start = time.perf_counter()
    for p in todo:
        metric_row("auv", p, resolve_config("auv", p))
    loop = time.perf_counter() - start
    print(f"plain loop: {loop:.2f} s, {len(todo) / loop:.2f} runs/s")
    timings = {}
    for workers in (1, 2):
        boot, sweep = on_cluster(workers, todo)
        timings[workers] = sweep
        print(
            f"dask {workers} worker(s): start-up {boot:.2f} s, sweep {sweep:.2f} s, "
            f"{len(todo) / sweep:.2f} runs/s"
        )
    print(f"scaling ratio 2/1 workers: {timings[1] / timings[2]:.2f}x")
    print(f"overhead per task (1 worker vs loop): {(timings[1] - loop) / len(todo) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()

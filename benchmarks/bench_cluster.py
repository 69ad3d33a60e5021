"""What a Dask cluster costs, and a 10^5-run robustness study on 100 workers, on paper:
python benchmarks/bench_cluster.py [ROUNDS]

Measures, in fresh clusters and in this process (ROUNDS times each, default 3; medians):

- worker start-up: a LocalCluster of 2 single-threaded worker processes (empc's own
  ``dask_client``) from its creation until both workers are up, then until both have run the
  warm plugin for the AUV study (``Engine.warm``: the study's imports);
- per-task overhead: the round trip of an empty batch (``run_batch([])``), one at a time
  (latency) and 400 with the engine's limit in flight (throughput: wall time / tasks);
- run time per run of each robustness study (one ``claim_row`` of its first design set:
  every case of the study, claims evaluated, no trace), in this process after one warm-up
  row, beside the engine's expected cost (``row_cost``);
- the client's side: seconds per row of the table writer (a sweep's rows flushed as the
  engine does).

The provenance of ``empc_cli.core.engine.CLUSTER_START_S`` and ``TASK_OVERHEAD_S``. Then
prints, per study, the extrapolated wall time of a robustness study of 10^5 runs (rows x
cases) on W = 100 workers, the formula written out:

    T = T_start + N_rows * t_row / W + N_tasks * t_task / W,
    N_tasks = ceil(N_rows * t_row / BATCH_S)   (batches of BATCH_S expected seconds)

with the client's limits beside it: the scheduler must hand out W / (t_row * rows per task)
tasks per second (it does ~1 / t_task in this measurement), and the client must write
N_rows / T rows per second (it can 1 / t_write). A cluster's start-up is that of its
workers in parallel: T_start is the 2-worker figure (each worker starts and warms alone).
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from empc_cli.core.engine import BATCH_S, Engine, dask_client, run_batch, run_tasks
from empc_cli.core.robustness import ROBUST_CASES, claim_row, design, row_cost, sample_config
from empc_cli.core.sweep import _TableWriter
from empc_cli.core.threads import one_blas_thread

RUNS = 10**5
WORKERS = 100


def start_up() -> tuple[float, float]:
    """(s until 2 workers are up, s until they have also warmed the AUV study)."""
    start = time.perf_counter()
    with Engine(2) as engine:
        engine.client.wait_for_workers(2)
        up = time.perf_counter() - start
        engine.warm(["auv"])
        return up, time.perf_counter() - start


def overhead(tasks: int = 400) -> tuple[float, float]:
    """(s per empty batch one at a time, s per empty batch with the engine's limit in flight)."""
    with dask_client(2, None) as client:
        client.wait_for_workers(2)
        client.submit(run_batch, [], pure=False).result()  # first contact
        t0 = time.perf_counter()
        for _ in range(50):
            client.submit(run_batch, [], pure=False).result()
        latency = (time.perf_counter() - t0) / 50
        t0 = time.perf_counter()
        run_tasks(client, run_batch, [([],)] * tasks, lambda i, f: f.result())
        return latency, (time.perf_counter() - t0) / tasks


def row_seconds(name: str) -> tuple[float, float]:
    """(s of one claim_row of the study's first set in this process, its expected cost)."""
    point = design(name, 1).points(1)[0]
    config = sample_config(name, point)
    with one_blas_thread():
        claim_row(name, point, config)  # warm-up: imports, compiled kernels
        t0 = time.perf_counter()
        row = claim_row(name, point, config)
        elapsed = time.perf_counter() - t0
    assert row["status"] == "ok", row["error"]
    return elapsed, row_cost(name, config)


def write_seconds(rows: int = 2000, flush_every: int = 50) -> float:
    """Seconds per row of the table writer, flushed every ``flush_every`` rows."""
    with tempfile.TemporaryDirectory() as folder:
        writer = _TableWriter(Path(folder) / "t.h5", ["run.seed"])
        t0 = time.perf_counter()
        for i in range(rows):
            writer.add(
                {"run.seed": i, "config_sha256": f"{i:064x}", "status": "ok", "error": "",
                 "wall_s": 1.0, "holds:a": 1.0, "value:a": 0.5}
            )  # fmt: skip
            if len(writer.rows) >= flush_every:
                writer.flush()
        writer.flush()
        return (time.perf_counter() - t0) / rows


def main(rounds: int) -> None:  # noqa: PLR0914 - one table of many columns
    starts = [start_up() for _ in range(rounds)]
    up = statistics.median(s[0] for s in starts)
    warm = statistics.median(s[1] for s in starts)
    trips = [overhead() for _ in range(rounds)]
    latency = statistics.median(t[0] for t in trips)
    per_task = statistics.median(t[1] for t in trips)
    write = statistics.median(write_seconds() for _ in range(rounds))
    print(f"worker start-up (2 workers, LocalCluster): up {up:.2f} s, warm (AUV) {warm:.2f} s")
    print(f"empty batch: round trip {latency * 1e3:.1f} ms, in a stream {per_task * 1e3:.2f} ms")
    print(f"table writer: {write * 1e3:.2f} ms per row (flushes of 50 rows)")
    print(
        f"\nT = T_start + N_rows*t_row/W + N_tasks*t_task/W, N_tasks = ceil(N_rows*t_row/{BATCH_S:g})"
    )
    print(
        f"T_start = {warm:.2f} s, t_task = {per_task * 1e3:.2f} ms, W = {WORKERS}, runs = {RUNS:,}"
    )
    head = f"{'study':<13}{'cases':>6}{'t_row s':>9}{'expected':>9}{'t_run s':>9}"
    print(f"{head}{'N_rows':>8}{'N_tasks':>9}{'T s':>9}{'T h':>7}{'rows/s':>8}{'tasks/s':>9}")
    for name, cases in ROBUST_CASES.items():
        measured = [row_seconds(name) for _ in range(rounds)]
        t_row, expected = statistics.median(m[0] for m in measured), measured[0][1]
        rows = math.ceil(RUNS / len(cases))
        tasks = math.ceil(rows * t_row / BATCH_S)
        total = warm + rows * t_row / WORKERS + tasks * per_task / WORKERS
        print(
            f"{name:<13}{len(cases):>6}{t_row:>9.3f}{expected:>9.3f}{t_row / len(cases):>9.3f}"
            f"{rows:>8}{tasks:>9}{total:>9.0f}{total / 3600:>7.2f}{rows / total:>8.1f}"
            f"{tasks / total:>9.1f}"
        )
    print(
        f"limits: the scheduler ~{1 / per_task:.0f} tasks/s, the client's table writer "
        f"~{1 / write:.0f} rows/s"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)

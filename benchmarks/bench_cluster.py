"""What a Dask cluster costs, and a 10^5-run robustness study on 100 workers, on paper:
python benchmarks/bench_cluster.py [ROUNDS]   |   python benchmarks/bench_cluster.py phases [ROUNDS]

Measures, in fresh clusters and in this process (ROUNDS times each, default 3; medians):

- worker start-up: a LocalCluster of 2 single-threaded worker processes (empc's own
  ``dask_client``) from its creation until both workers are up, then until both have run the
  warm plugin for the AUV study (``Engine.warm``: the study's imports);
- per-task overhead of an empty batch (``run_batch([])``): its round trip one at a time
  (latency), in a stream with the engine's limit of one task per worker thread in flight,
  and with 400 tasks all in flight (the scheduler's cost per task: its throughput limit);
- run time of each robustness study (one ``claim_row`` of its first design set: every case
  of the study, claims evaluated, no trace) in this process after one warm-up row, beside
  the engine's expected cost (``row_cost``);
- the client's cost per row: the point's config (``sample_config``), its hash and pickled
  bytes (``MetricsSweep``), and the table writer's append (flushes of 50 rows).

The provenance of ``empc_cli.core.engine.CLUSTER_START_S`` and ``TASK_OVERHEAD_S``. Then
prints, per study, the extrapolated wall time of a robustness study of 10^5 runs (rows x
cases per row) on W = 100 workers, the formula written out:

    T = max(T_start + N_rows * t_row / W + N_tasks * t_stream / W,   (the workers)
            N_tasks * t_sched,                                       (the scheduler)
            N_rows * t_client)                                       (the client)
    N_tasks = ceil(N_rows * t_row / batch_seconds(W))   (the engine's batches)

``phases``: where a 2-worker sweep's wall time goes (16 C7 runs, metrics only): cluster up,
workers warm, runs, table flushed, cluster closed, with Dask's default worker start
(``spawn``: a fresh interpreter that imports everything) and with ``fork`` (the workers
inherit this process's imports), alternating; empc uses ``spawn``.

T_start is the 2-worker figure (on a cluster each worker starts and warms in parallel on
its own machine); the three lines are the three resources that work at once, so the
slowest one sets the time.
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from empc_cli.core.config import config_sha256
from empc_cli.core.engine import Engine, batch_seconds, dask_client, run_batch, run_tasks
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


def overhead(tasks: int = 400) -> tuple[float, float, float]:
    """Seconds per empty batch: one at a time, in a stream of one per worker thread in
    flight (the engine's), and all in flight (the scheduler's throughput)."""
    with dask_client(2, None) as client:
        client.wait_for_workers(2)
        client.submit(run_batch, [], pure=False).result()  # first contact
        t0 = time.perf_counter()
        for _ in range(50):
            client.submit(run_batch, [], pure=False).result()
        latency = (time.perf_counter() - t0) / 50
        t0 = time.perf_counter()
        run_tasks(client, run_batch, [([],)] * tasks, lambda i, f: f.result(), batch=2)
        stream = (time.perf_counter() - t0) / tasks
        t0 = time.perf_counter()
        client.gather(client.map(run_batch, [[]] * tasks, pure=False))
        return latency, stream, (time.perf_counter() - t0) / tasks


def client_seconds(name: str, rows: int = 20) -> float:
    """Seconds per row of the client's side before the table: config, hash, pickled bytes."""
    import pickle

    points = design(name, rows).points(1)[:rows]
    t0 = time.perf_counter()
    for point in points:
        config = sample_config(name, point)
        config_sha256(config)
        row_cost(name, config)
        pickle.dumps(config, protocol=pickle.HIGHEST_PROTOCOL)
    return (time.perf_counter() - t0) / len(points)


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
    latency, stream, sched = (statistics.median(t[i] for t in trips) for i in range(3))
    write = statistics.median(write_seconds() for _ in range(rounds))
    print(f"worker start-up (2 workers, LocalCluster): up {up:.2f} s, warm (AUV) {warm:.2f} s")
    print(
        f"empty batch: round trip {latency * 1e3:.1f} ms, in the engine's stream "
        f"{stream * 1e3:.2f} ms, all in flight {sched * 1e3:.2f} ms"
    )
    print(f"table writer: {write * 1e3:.3f} ms per row (flushes of 50 rows)")
    batch = batch_seconds(WORKERS)
    print(
        "\nT = max(T_start + N_rows*t_row/W + N_tasks*t_stream/W, N_tasks*t_sched, N_rows*t_client)"
    )
    print(f"N_tasks = ceil(N_rows*t_row/batch), batch = batch_seconds({WORKERS}) = {batch:g} s")
    print(
        f"T_start = {warm:.2f} s, t_stream = {stream * 1e3:.2f} ms, t_sched = "
        f"{sched * 1e3:.2f} ms, W = {WORKERS}, runs = {RUNS:,}"
    )
    head = f"{'study':<13}{'cases':>6}{'t_row s':>9}{'expected':>9}{'t_client':>9}"
    print(f"{head}{'N_rows':>8}{'N_tasks':>8}{'workers':>8}{'sched':>7}{'client':>7}{'T s':>7}")
    for name, cases in ROBUST_CASES.items():
        measured = [row_seconds(name) for _ in range(rounds)]
        t_row, expected = statistics.median(m[0] for m in measured), measured[0][1]
        t_client = statistics.median(client_seconds(name) for _ in range(rounds)) + write
        rows = math.ceil(RUNS / len(cases))
        tasks = math.ceil(rows * t_row / batch)
        on_workers = warm + rows * t_row / WORKERS + tasks * stream / WORKERS
        on_scheduler, on_client = tasks * sched, rows * t_client
        total = max(on_workers, on_scheduler, on_client)
        print(
            f"{name:<13}{len(cases):>6}{t_row:>9.3f}{expected:>9.3f}{t_client * 1e3:>7.2f}ms"
            f"{rows:>8}{tasks:>8}{on_workers:>8.0f}{on_scheduler:>7.0f}{on_client:>7.0f}"
            f"{total:>7.0f}"
        )


def phases(method: str) -> list[tuple[str, float]]:
    """Seconds from the start to each phase of a 2-worker 16-run C7 sweep (``method``:
    the workers' start, ``spawn`` or ``fork``), in this (fresh) process."""
    import dask

    from empc_cli.core.sweep import MetricsSweep, auv_grid

    dask.config.set({"distributed.worker.multiprocessing-method": method})
    start = time.perf_counter()
    marks: list[tuple[str, float]] = []
    points = auv_grid(["C7"], [10.0 * i for i in range(1, 17)])
    with tempfile.TemporaryDirectory() as folder:
        sweep = MetricsSweep("auv", points, Path(folder) / "t.h5", None)
        marks.append(("resolved", time.perf_counter() - start))
        with Engine(2) as engine:
            engine.client.wait_for_workers(2)
            marks.append(("up", time.perf_counter() - start))
            engine.warm(["auv"])
            marks.append(("warm", time.perf_counter() - start))
            engine.run(sweep.tasks)
            marks.append(("runs", time.perf_counter() - start))
            sweep.writer.flush()
        marks.append(("closed", time.perf_counter() - start))
    return marks


def main_phases(rounds: int) -> None:
    import subprocess

    for r in range(rounds):
        for method in ("spawn", "fork"):
            child = [sys.executable, __file__, "phase", method]
            out = subprocess.run(child, capture_output=True, text=True, check=True).stdout
            print(f"round {r + 1} {method:<5}: {out.strip()}", flush=True)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "phases":
        main_phases(int(sys.argv[2]) if len(sys.argv) > 2 else 3)
    elif len(sys.argv) > 2 and sys.argv[1] == "phase":  # one fresh process per measurement
        print(" ".join(f"{label} {t:5.1f}" for label, t in phases(sys.argv[2])))
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)

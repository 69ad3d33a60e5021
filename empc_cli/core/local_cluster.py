"""A local Dask cluster in processes of its own, apart from the client's process.

The client (:func:`empc_cli.core.engine.dask_client`) starts one launcher process
(:func:`launch`): it imports distributed and the command's studies once, forks the worker
processes from itself while it has no thread yet (so each worker starts warm, and a fork is
safe), then runs the scheduler and writes its address on its standard output. Each worker is
a plain :class:`distributed.Worker` with one thread, no nanny: nothing of the cluster runs on
the client's event loop, whose GIL the client's own runs hold while the cluster starts (a
LocalCluster's scheduler and nannies run there: it came up in ~10 s instead of ~1 s while the
client ran tasks; docs/performance.md).

The launcher is the leader of a session of its own: a Ctrl-C at the terminal reaches the
client alone, which then ends the cluster. Everything ends when the client closes the
launcher's standard input (also when the client dies): the launcher kills and reaps its
workers and exits; the client kills the whole session if it does not. A worker whose
launcher dies is killed by the kernel (Linux) or leaves when it loses the scheduler.
"""

from __future__ import annotations

import asyncio
import os
import signal
import sys
from collections.abc import Sequence

# our own cluster's Dask settings (in the launcher, so in its scheduler and workers alike)
SETTINGS = {
    # a task whose worker died fails (KilledWorker) instead of running again elsewhere
    "distributed.scheduler.allowed-failures": 0,
    # no statistical profiler thread in each worker taking the GIL every 10 ms
    "distributed.worker.profile.enabled": False,
}
# one BLAS / OpenMP thread per worker (distributed's nanny sets the same for its workers);
# in the launcher's environment only, never in the client's
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
WORKER_DEATH_TIMEOUT_S = 30  # a worker that cannot reach the scheduler that long leaves


def launch(workers: int, names: Sequence[str]) -> None:
    """The launcher's body: ``workers`` warm workers with the studies ``names``, then the
    scheduler (its address printed on one line) until standard input closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the client handles a Ctrl-C
    import logging

    import dask
    import distributed  # noqa: F401 - imported once, before the forks

    from empc_cli.core.warm import warm_process

    dask.config.set(SETTINGS)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    try:
        warm_process(names)
    except Exception:  # noqa: BLE001 - then the first task imports them, and says why
        pass
    pipes: list[int] = []
    pids: list[int] = []
    for _ in range(workers):
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(write)
            for other in pipes:
                os.close(other)
            _worker(read)
            os._exit(0)
        os.close(read)
        pipes.append(write)
        pids.append(pid)
    try:
        asyncio.run(_scheduler(pipes))
    finally:
        _end(pids)


def _end(pids: Sequence[int]) -> None:
    """The workers killed (they hold nothing the client needs once it closes) and reaped,
    so that the client's resource usage counts them (benchmarks/bench_sweep.py); then this
    process ends at once, without the scheduler's graceful close."""
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
    sys.stdout.flush()
    os._exit(0)


async def _scheduler(pipes: Sequence[int]) -> None:
    from distributed import Scheduler

    async with Scheduler(host="127.0.0.1", port=0, dashboard=False) as scheduler:
        for pipe in pipes:
            os.write(pipe, scheduler.address.encode())
            os.close(pipe)
        sys.stdout.write(scheduler.address + "\n")
        sys.stdout.flush()
        # until the client closes our standard input (or dies)
        await asyncio.get_running_loop().run_in_executor(None, sys.stdin.buffer.read)


def _worker(pipe: int) -> None:
    """A forked worker: waits for the scheduler's address, then serves until it closes."""
    _die_with_parent()
    address = os.read(pipe, 4096).decode()
    os.close(pipe)
    if not address:
        return  # the launcher ended before its scheduler started

    async def serve() -> None:
        from distributed import Worker

        async with Worker(
            address,
            nthreads=1,
            memory_limit=0,  # no memory monitor: runs hold small arrays
            dashboard=False,
            death_timeout=WORKER_DEATH_TIMEOUT_S,
        ) as worker:
            await worker.finished()

    asyncio.run(serve())


def _die_with_parent() -> None:
    """Linux: the kernel kills this process when the launcher ends (PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


# the launcher's command line: this module, found on the client's sys.path (a caller may have
# put the package there by hand), run with the worker count and the study names
LAUNCHER = (
    "import json, sys; sys.path[:0] = json.loads(sys.argv[1]); "
    "from empc_cli.core.local_cluster import launch; "
    "launch(int(sys.argv[2]), sys.argv[3:])"
)

"""The run engine: independent runs as tasks on Dask (``dask.distributed``).

Every command that runs more than one case (``empc run all``, ``empc sweep``, ``empc check``,
``empc all``, ``empc baseline``) sends its runs here. An :class:`Engine` is a local cluster of
worker processes (one single-threaded worker per core) or an existing cluster given by its
scheduler address; the cluster starts on first use, so a command with nothing to run starts
none. Tasks are submitted with a bounded number in flight and reported as they complete.

Workers receive resolved configs, never spec file names, so a remote worker needs the
``empc`` package but not the spec files; trace paths are sent as absolute paths (a remote
cluster writing traces needs a file system shared with the client; ``--metrics-only``
sweeps return their rows to the client and need none).

A Dask task is a batch of runs of about :data:`BATCH_S` expected seconds (:func:`run_cost`),
so that Dask's per-task overhead is a small part of it; each run's result is delivered on
its own as its batch completes (a run that raises fails its own row, a killed worker its
own batch). Workers import the studies when they start (a worker plugin), not in their
first task. With the default workers a measured cost model chooses between this process and
a local cluster (:meth:`Engine.on_workers`). A local cluster starts in a thread of its own
while this process runs the first tasks of the queue; its workers are forked warm from a
forkserver, and killed once every result is in (:func:`dask_client`).
"""

from __future__ import annotations

import concurrent.futures
import logging
import math
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from empc_cli.core.config import config_sha256
from empc_cli.core.files import atomic_write
from empc_cli.core.runner import Job, Outcome, compile_notice, execute, experiment
from empc_cli.core.threads import one_blas_thread
from empc_cli.errors import EmpcError

if TYPE_CHECKING:
    from distributed import Client, Future
    from rich.progress import Progress


SCHEDULER_TIMEOUT_S = 10.0  # to connect to --scheduler, and again for its first bytes


def _scheduler_answers(address: str) -> None:
    """A TCP scheduler address accepts a connection and sends its handshake (a Dask server
    writes first) within :data:`SCHEDULER_TIMEOUT_S` each: a port that accepts and never
    answers was a hang of minutes inside the client's handshake."""
    import socket
    from urllib.parse import urlsplit

    url = urlsplit(address if "://" in address else f"tcp://{address}")
    if url.scheme not in ("tcp", "tls") or not url.hostname:
        return  # another transport (inproc, ucx): the client's own timeout
    try:
        port = url.port or 8786
    except ValueError:
        raise EmpcError(f"--scheduler {address!r}: the port is not a number") from None
    where = f"the Dask scheduler {address!r}"
    try:
        with socket.create_connection((url.hostname, port), SCHEDULER_TIMEOUT_S) as sock:
            sock.settimeout(SCHEDULER_TIMEOUT_S)
            if not sock.recv(1):
                raise EmpcError(f"{where} closed the connection without a word")
    except TimeoutError:
        raise EmpcError(f"{where} did not answer within {SCHEDULER_TIMEOUT_S:g} s") from None
    except OSError as exc:
        raise EmpcError(f"cannot reach {where}: {exc.strerror or exc}") from None


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """SIGINT blocked while the local cluster starts its processes, which inherit the mask
    (and so never see a Ctrl-C): Ctrl-C at the terminal reaches the whole process group, and
    only this process must handle it (one line, the cluster closed), where each worker printed
    a traceback. Unblocked at once here: a Ctrl-C during the start is delivered then, not
    lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


# How a local cluster starts its worker processes (distributed's default is "spawn": each
# worker a fresh interpreter that imports numpy, distributed and the studies itself).
# "forkserver": one single-threaded server process, started once per client process, imports
# them (its preload) and forks each worker from itself, warm. "fork" would copy this
# threaded client process, which is unsafe.
WORKER_START_METHOD = "forkserver"
PRELOAD = ("numpy", "scipy.linalg", "distributed", "empc_cli.core.runner", "empc_cli.core.trace")


def _forkserver_preload(modules: Sequence[str]) -> None:
    """The modules the forkserver imports once, before it forks any worker. Set here, not by
    distributed (which would import each of its optional packages into this process first to
    build its own list); takes effect only when the server starts (once per process)."""
    import multiprocessing

    import distributed.utils

    multiprocessing.get_context("forkserver").set_forkserver_preload(list(modules))
    distributed.utils._forkserver_preload_set = True


@contextmanager
def dask_client(
    workers: int | None, scheduler: str | None, preload: Sequence[str] = ()
) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, else of a new local cluster of processes.

    The local cluster has ``workers`` single-threaded worker processes (default: one per
    core), started by :data:`WORKER_START_METHOD` (``preload``: modules the worker processes
    import before they start, besides :data:`PRELOAD`), and gives up on a task whose worker
    died instead of retrying it elsewhere.
    """
    from distributed import Client

    if scheduler is not None:
        _scheduler_answers(scheduler)
        try:
            client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise EmpcError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None
        with client:
            yield client
        return
    with _caller_state_kept():
        yield from _local_client(workers, preload)


@contextmanager
def _caller_state_kept() -> Iterator[None]:
    """This process's environment and forkserver preload as they were once the block ends: a
    local cluster's nannies write their pre-spawn variables (``OMP_NUM_THREADS=1``, ...,
    ``PYTHONHASHSEED``, ``__DASK_PARENT_PID``) into ``os.environ``, and
    :func:`_forkserver_preload` sets the process's preload, and starting a worker fixes the
    default start method (multiprocessing's preparation data asks for it: a caller's own
    ``set_start_method`` would then fail); an API caller keeps its own."""
    import multiprocessing.context
    import multiprocessing.forkserver

    import distributed.utils

    environ = dict(os.environ)
    preload = list(getattr(multiprocessing.forkserver._forkserver, "_preload_modules", []))
    preload_set = getattr(distributed.utils, "_forkserver_preload_set", False)
    default = multiprocessing.context._default_context
    start_method = default._actual_context  # None: not chosen yet
    try:
        yield
    finally:
        for key in set(os.environ) - set(environ):
            del os.environ[key]
        for key, value in environ.items():
            if os.environ.get(key) != value:
                os.environ[key] = value
        multiprocessing.forkserver.set_forkserver_preload(preload)
        distributed.utils._forkserver_preload_set = preload_set
        default._actual_context = start_method


def _local_client(workers: int | None, preload: Sequence[str]) -> Iterator[Client]:
    """A client of a new local cluster (:func:`dask_client`)."""
    import dask
    from distributed import Client, LocalCluster

    if WORKER_START_METHOD == "forkserver":
        _forkserver_preload([*PRELOAD, *preload])
    settings = {
        "distributed.scheduler.allowed-failures": 0,
        "distributed.worker.multiprocessing-method": WORKER_START_METHOD,
        # not distributed's 64 kB (memory back to the system at once): our runs allocate and
        # free small arrays all the time; measured (sweep96, under load): the runs' summed
        # wall_s on 1 worker 25.0-25.4 s with it, 17.7 s without; in-process 18.2 s, 20.9 s
        # with MALLOC_TRIM_THRESHOLD_=65536 set
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    }
    with dask.config.set(settings), _workers_ignore_sigint():
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: never collides with another cluster
            silence_logs=logging.ERROR,
        )
        with cluster:
            client = Client(cluster)  # not its context: that may be entered in another thread
            try:
                yield client
                _stop_workers(cluster)  # every result is in: close in ~0.1 s, not 1-3 s
            finally:
                client.close()


def _stop_workers(cluster: Any) -> None:
    """Kill the local cluster's worker processes (their nannies told not to restart them):
    called once every result is in and the traces are synced, when the workers hold nothing,
    so the cluster then closes at once instead of through each worker's graceful shutdown
    (2.3-3.1 s measured for 2 warm workers under load). A command that ends by an exception
    (Ctrl-C) closes the cluster the graceful way."""
    for nanny in list(cluster.workers.values()):
        nanny.auto_restart = False
        pid = getattr(getattr(nanny.process, "process", None), "pid", None)
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


class Task(NamedTuple):
    """One call ``fn(*args)`` for the engine; ``done(future)`` takes its result."""

    fn: Callable[..., Any]
    args: tuple[Any, ...]
    done: Callable[[Future], None]
    cost: float = 0.0  # expected seconds: the order (dearest first), batches and the choice
    experiment: str = ""  # the study it runs, if any: workers import it when they start


def run_tasks(
    client: Client,
    fn: Callable[..., Any] | None,
    args: Sequence[tuple[Any, ...]],
    done: Callable[[int, Future], None],
    batch: int | None = None,
) -> None:
    """Submit ``fn(*a)`` for each ``a`` with at most ``batch`` in flight; ``done(i, future)``.

    ``fn`` None: each ``a`` is ``(fn, *args)`` (a stream of different calls).
    ``batch`` defaults to twice the cluster's worker threads, so a sweep of 10^5 runs never
    holds more than a few futures; ``done`` is called as each task completes (any order).
    """
    from distributed import as_completed

    limit = batch or 2 * max(1, sum(client.nthreads().values()))
    todo = iter(enumerate(args))
    index: dict[str, int] = {}
    pending = as_completed()

    def submit_next() -> None:
        item = next(todo, None)
        if item is not None:
            call = (fn, *item[1]) if fn is not None else item[1]
            future = client.submit(*call, pure=False)
            index[future.key] = item[0]
            pending.add(future)

    for _ in range(limit):
        submit_next()
    for future in pending:
        submit_next()  # first: the worker gets its next task while done() works here
        done(index.pop(future.key), future)
        future.release()


# Seconds per closed-loop step of one run, by experiment and controller or filter: the ORDER
# of a command's tasks (dearest first: a long run must not be among the last ones while the
# other worker idles), the runs per Dask task (BATCH_S) and the default engine's choice.
# provenance: benchmarks/bench_run_costs.py 2, every registered case run in one process
# (resolve + run wall time / steps, the minimum of two passes after a warm-up pass, the
# median over the cases of each entry), on the idle 2 cores after the sixth pass (compiled
# UKF, C7's and C1-C6's compiled CasADi functions; docs/performance.md); a missing entry
# counts DEFAULT_STEP_COST_S. A wrong value costs only time (a longer tail, larger or
# smaller batches, the other choice), never a result.
STEP_COST_S = {
    "auv": {"C7": 3.7e-4, "": 1.2e-4},
    "unobservable": {"pf": 1.2e-3, "ukf": 9.7e-4, "": 2.9e-4},
    "pbr": {"pf": 2.8e-4, "pf-param": 3.2e-4, "": 3.7e-5},
    "pe-mpc": {"": 2.0e-4},
}
DEFAULT_STEP_COST_S = 1e-3


def run_cost(job: Job) -> float:
    """Expected seconds of one run: steps x :data:`STEP_COST_S` (0 when unknown)."""
    try:
        exp = experiment(job.experiment)
        steps = exp.steps_of(job.config)
        kind = job.config.get("mpc", {}).get("controller") or job.config.get("estimator", {}).get(
            "filter", ""
        )
    except Exception:  # a config the cost cannot read runs anyway, in the given order
        return 0.0
    costs = STEP_COST_S.get(job.experiment, {})
    return steps * costs.get(str(kind), costs.get("", DEFAULT_STEP_COST_S))


# What a Dask task costs beyond its runs, and when a cluster pays off. The engine sends runs
# in batches of at least BATCH_S expected seconds (run_cost), so that a worker's wait for its
# next task (TASK_OVERHEAD_S, a round trip: one task per worker thread is in flight) is a
# small share of a task, and a killed worker loses one batch; on a large cluster a batch
# also lasts workers x SCHEDULER_TASK_S / SCHEDULER_SHARE, so the scheduler, which handles
# tasks one at a time, is busy at most that share of the time (100 workers: 7 s batches).
# With the default workers (no --workers, no --scheduler) a command's runs go to a local
# cluster only when its start-up plus the work shared by the workers (plus the wait of
# each batch) is expected to take less than the work in this process; while the cluster
# starts this process does OVERLAP_SHARE x CLUSTER_START_S of the work itself (overlap):
#     CLUSTER_START_S + ((work - here) / PARALLEL_EFFICIENCY + batches * TASK_OVERHEAD_S)
#         / workers < work,   here = min(work, OVERLAP_SHARE * CLUSTER_START_S)
# provenance: CLUSTER_START_S: benchmarks/bench_worker_start.py (2 rounds under load,
# 2026-12-25, forkserver workers: a command's process until 2 workers have warmed the AUV
# study and run a task, 2.69 and 3.08 s; spawn: 3.48 and 3.56 s); OVERLAP_SHARE:
# benchmarks/bench_overlap.py (2 rounds under load 6-8: 0.35 and 0.49, median 0.42);
# benchmarks/bench_cluster.py 2 on the 2 cores shared with other jobs (load
# 4-5, 2026-12-25; docs/performance.md, "Dask workers"): an empty batch 22 ms
# in the engine's stream (TASK_OVERHEAD_S) and 6.7 ms with 400 in flight (SCHEDULER_TASK_S);
# PARALLEL_EFFICIENCY: 2 workers' speed-up / 2, the lower end of the 1.7-2.1x measured on the
# idle machine before issue 30 (docs/performance.md, "The engine"); under load 4-5
# benchmarks/bench_sweep.py gave 0.36 on the 96-row C7 sweep (in-process / (2 x (2-worker
# time - CLUSTER_START_S)), one round), where the cluster does not pay off at all. The idle
# rerun of these scripts replaces these figures. A wrong value costs time, never a result:
# both ways make the same rows.
BATCH_S = 1.0
SCHEDULER_SHARE = 0.1
CLUSTER_START_S = 2.9
OVERLAP_SHARE = 0.42
TASK_OVERHEAD_S = 0.02
SCHEDULER_TASK_S = 0.007
PARALLEL_EFFICIENCY = 0.85
UNKNOWN_TASK_S = 1.0  # a task without an expected cost (Task.cost 0), for the choice only


def batch_seconds(workers: int) -> float:
    """Expected seconds of one batch on a cluster of ``workers`` worker threads."""
    return max(BATCH_S, workers * SCHEDULER_TASK_S / SCHEDULER_SHARE)


def batches(tasks: Sequence[Task], seconds: float = BATCH_S) -> list[list[Task]]:
    """``tasks`` (in their order) cut into consecutive batches of at least ``seconds`` of
    expected work each (the last one may be less); a task without a cost is a batch alone."""
    out: list[list[Task]] = []
    current: list[Task] = []
    total = 0.0
    for task in tasks:
        if task.cost <= 0:
            out.append([task])
            continue
        current.append(task)
        total += task.cost
        if total >= seconds:
            out.append(current)
            current, total = [], 0.0
    if current:
        out.append(current)
    return out


def run_batch(calls: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]) -> list[Any]:
    """On a worker: ``fn(*args)`` for each call, one after another; per call ``(True,
    result)`` or ``(False, exception)``, so one failing run fails its own row only."""
    import pickle

    out: list[Any] = []
    for fn, args in calls:
        try:
            out.append((True, fn(*args)))
        except Exception as exc:  # delivered to its own task's done, as Dask does
            try:
                pickle.dumps(exc)
            except Exception:  # an exception that cannot travel: its type and message
                exc = RuntimeError(f"{type(exc).__name__}: {exc}")
            out.append((False, exc))
    return out


def _settled(ok: bool, value: Any) -> concurrent.futures.Future:
    future: concurrent.futures.Future = concurrent.futures.Future()
    if ok:
        future.set_result(value)
    else:
        future.set_exception(value)
    return future


def warm_process(names: Sequence[str]) -> None:
    """What a worker's first run of these studies would import: their run, metrics and
    claims modules (and the compiled C kernels those load). numba's kernels still load from
    their cache on their first call."""
    import importlib

    from empc_cli.core.runner import EXPERIMENTS

    for module in study_modules(names):
        importlib.import_module(module)
    for name in names:
        EXPERIMENTS[name].claims()


def study_modules(names: Sequence[str]) -> list[str]:
    """The modules of these studies' runs and claims, by name (a study package's ``run``
    module too, which its declaration imports only on the first run)."""
    import sys
    from importlib.util import find_spec

    from empc_cli.core.runner import EXPERIMENTS

    modules: list[str] = []
    for name in names:
        try:
            exp = EXPERIMENTS[name]
        except Exception:  # noqa: BLE001 - the task itself reports an unknown study
            continue
        for fn in (exp.run, exp.claims, exp.steps_of):
            module = getattr(fn, "__module__", None)
            if module and module not in modules:
                modules.append(module)
            # a study package declares its run lazily (its __init__ imports .run on the first
            # call): the run module itself is what a worker's first task would import
            package = sys.modules.get(module or "")
            run = f"{module}.run"
            if getattr(package, "__path__", None) and run not in modules and find_spec(run):
                modules.append(run)
    return modules


def _warm_plugin(names: Sequence[str]) -> Any:
    from distributed.diagnostics.plugin import WorkerPlugin

    class WarmWorker(WorkerPlugin):
        """Imports the studies once when a worker starts (or joins), not in its first task."""

        def __init__(self, names: Sequence[str]) -> None:
            self.names = tuple(names)

        def setup(self, worker: Any) -> None:
            try:
                warm_process(self.names)
            except Exception:  # noqa: BLE001 - then the first task imports them, and says why
                pass

    return WarmWorker(names)


class Engine:
    """Where a command's runs execute; use as a context manager (closes the cluster).

    ``workers``: local worker processes (default one per core; 0 runs every task in this
    process, one after another, without Dask: for debugging and small jobs); ``scheduler``:
    address of an existing cluster (``tcp://HOST:PORT``), used instead of a local one. With
    the default workers, the cost model above decides per stream of tasks whether a local
    cluster pays off, unless the cluster is already up; one cluster serves all of a
    command's streams. ``say`` (e.g. a line on stderr) is told each choice once.
    """

    def __init__(
        self,
        workers: int | None = None,
        scheduler: str | None = None,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.workers, self.scheduler, self.say = workers, scheduler, say
        self._stack = ExitStack()
        self._client: Client | None = None
        self._said: set[str] = set()
        self._warm: set[str] = set()  # studies the workers import when they start
        self._starting: concurrent.futures.Future | None = None  # the client, once up

    def __enter__(self) -> Engine:
        self._stack.enter_context(one_blas_thread())  # for the runs done in this process
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._starting is not None:  # a cluster still starting: up first, then closed
            concurrent.futures.wait([self._starting])
            self._starting = None
        try:
            self._stack.__exit__(*exc)  # an exception (Ctrl-C): the graceful close
        finally:
            self._client = None

    @property
    def client(self) -> Client:
        """The cluster's client, started on first use."""
        return self.start()

    def start(self, names: Sequence[str] = ()) -> Client:
        """The cluster's client, started now unless it is up; a new local cluster's worker
        processes import the modules of the studies ``names`` before they start."""
        if self._client is None and self._starting is not None:
            starting, self._starting = self._starting, None
            self._client = starting.result()
        if self._client is None:
            preload = study_modules(names)
            client = dask_client(self.workers, self.scheduler, preload)
            self._client = self._stack.enter_context(client)
        return self._client

    def _start_in_background(self, names: Sequence[str]) -> concurrent.futures.Future:
        """The local cluster started (its workers warm with ``names``) by a thread of its own
        while this one goes on; the future's result is the client."""
        if self._starting is None:
            starting: concurrent.futures.Future = concurrent.futures.Future()
            preload = study_modules(names)

            def start() -> None:
                # as _workers_ignore_sigint in the main thread: a Ctrl-C is this process's
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
                try:
                    client = dask_client(self.workers, self.scheduler, preload)
                    up = self._stack.enter_context(client)
                    self._warm_on(up, names)
                except BaseException as exc:  # noqa: BLE001 - raised where it is waited for
                    starting.set_exception(exc)
                else:
                    starting.set_result(up)

            threading.Thread(target=start, name="empc-cluster-start", daemon=True).start()
            self._starting = starting
        return self._starting

    def warm(self, names: Sequence[str]) -> None:
        """The cluster's workers import these studies once, now and when a worker (re)joins
        (a worker plugin), instead of in their first task of each."""
        self._warm_on(self.client, names)

    def _warm_on(self, client: Client, names: Sequence[str]) -> None:
        new = sorted(set(names) - self._warm)
        if new:
            name = "empc-warm-" + "-".join(new)
            client.register_plugin(_warm_plugin(new), name=name)
            self._warm.update(new)

    def map(
        self,
        fn: Callable[..., Any],
        args: Sequence[tuple[Any, ...]],
        done: Callable[[int, Future], None],
        cost: float = 0.0,
    ) -> None:
        """``fn(*a)`` for every ``a`` on the cluster, ``done(i, future)`` as each completes
        (``cost``: expected seconds of one call, for the batches and the choice)."""
        self.run([Task(fn, a, partial(done, i), cost) for i, a in enumerate(args)])

    def run(self, tasks: Sequence[Task]) -> None:
        """Every task in one stream on the cluster, dearest first (so no long run is left
        to the end while the other worker idles), in batches (:func:`batch_seconds`); each
        ``task.done(future)`` as its batch completes.

        One stream for all of a command's runs, sweep rows and figures keeps every worker
        busy until the last task: separate batches each end on a tail with one worker idle.
        """
        if not tasks:
            return
        try:
            self._run(tasks)
        finally:  # the traces the tasks wrote without fsync reach the disk now
            self._sync()

    def _sync(self) -> None:
        """Flush every written file to disk: this machine's (``os.sync``; a local cluster
        shares its page cache) and, with a remote scheduler, every worker's machine."""
        if self.scheduler is not None and self._client is not None:
            self._client.run(os.sync)
        os.sync()

    def local_workers(self) -> int:
        """Worker processes of the local cluster (started or not)."""
        return self.workers or os.cpu_count() or 1

    def on_workers(self, count: int, seconds: float | None = None) -> bool:
        """``count`` tasks of ``seconds`` expected work in all (default
        :data:`UNKNOWN_TASK_S` each) would run on the cluster's workers, not in this
        process; tells ``say`` the choice (once per kind of choice)."""
        if count <= 0:
            return False
        if self.scheduler is not None:
            return self._chose(True, f"the Dask scheduler {self.scheduler}")
        if self.workers == 0:
            return self._chose(False, "in this process (--workers 0)")
        if self.workers is not None:
            return self._chose(True, f"a local Dask cluster of {self.workers} workers (--workers)")
        if self._client is not None:
            return True  # already up (and said)
        work = count * UNKNOWN_TASK_S if seconds is None else seconds
        workers = self.local_workers()
        cluster = cluster_seconds(work, len_batches(count, work), workers)
        pays = workers > 1 and cluster < work
        where = f"a local Dask cluster of {workers} workers" if pays else "in this process"
        other = f"~{cluster:.1f} s on {workers} Dask workers" if not pays else "in this process"
        return self._chose(
            pays,
            f"{where}: {count} tasks, ~{work:.1f} s of work expected (against {other}; "
            f"cost model: empc_cli.core.engine)",
        )

    def _chose(self, cluster: bool, text: str) -> bool:
        if self.say is not None and text not in self._said:
            self._said.add(text)
            self.say(f"engine: {text}")
        return cluster

    def _run(self, tasks: Sequence[Task]) -> None:
        order = sorted(range(len(tasks)), key=lambda i: -tasks[i].cost)  # stable for ties
        work = sum(t.cost if t.cost > 0 else UNKNOWN_TASK_S for t in tasks)
        queue = [tasks[i] for i in order]
        if not self.on_workers(len(tasks), work):
            for task in queue:
                _run_here(task)
            return
        names = sorted({t.experiment for t in tasks if t.experiment})
        if self._client is None and self.scheduler is None:
            # overlap: this process runs tasks from the front of the queue while the local
            # cluster starts, and hands the rest to the workers once they are up and warm
            starting = self._start_in_background(names)
            here = 0
            while here < len(queue) and not starting.done():
                _run_here(queue[here])
                here += 1
            queue = queue[here:]
            if not queue:
                return  # all done here; the cluster (still starting) serves the next stream
        self.start(names)
        self.warm(names)
        threads = sum(self.client.nthreads().values())
        groups = batches(queue, batch_seconds(threads))
        calls = [(run_batch, [(t.fn, t.args) for t in group]) for group in groups]

        def done(j: int, future: Future) -> None:
            try:
                results = future.result()
            except Exception as exc:  # the batch was lost (its worker died): each run fails
                results = [(False, exc)] * len(groups[j])
            for task, (ok, value) in zip(groups[j], results, strict=True):
                task.done(_settled(ok, value))

        # one batch per worker thread in flight: a worker holds only the batch it runs, so
        # one that dies loses that batch alone (Dask fails every task a dead worker held)
        run_tasks(self.client, None, calls, done, batch=max(1, threads))


def _run_here(task: Task) -> None:
    """``task`` in this process, its result (or exception) through the future to its done."""
    future: concurrent.futures.Future = concurrent.futures.Future()
    try:
        future.set_result(task.fn(*task.args))
    except Exception as exc:  # delivered through the future, as Dask does
        future.set_exception(exc)
    task.done(future)


def len_batches(count: int, work: float) -> int:
    """About how many batches :func:`batches` makes of ``count`` tasks of ``work`` seconds."""
    return max(1, min(count, math.ceil(work / BATCH_S)))


def cluster_seconds(work: float, tasks: int, workers: int) -> float:
    """Expected wall time of ``work`` seconds in ``tasks`` batches on a new local cluster of
    ``workers`` (the formula above: this process works while the cluster starts)."""
    here = min(work, OVERLAP_SHARE * CLUSTER_START_S)
    shared = (work - here) / PARALLEL_EFFICIENCY + tasks * TASK_OVERHEAD_S
    return CLUSTER_START_S + shared / workers


def _execute(job: Job, force: bool) -> Outcome:
    # no fsync per trace (~10-25 ms each, measured): its checksum detects a torn one and
    # Engine.run syncs the file system once when the batch ends (docs/reliability.md)
    return execute(experiment(job.experiment), job.config, job.path, force=force, sync=False)


def job_tasks(
    jobs: Sequence[Job],
    progress: Progress | None,
    label: str,
    force: bool = False,
) -> tuple[dict[Path, Outcome], list[Task]]:
    """The tasks of the jobs whose trace is missing or stale, and the outcome per trace path
    (kept traces now, the others filled in as their tasks complete). Jobs with the same path
    run once; so do jobs with the same experiment and config under different paths (a
    figure run and the claims' seed run with the spec's own seed: 26 of the 1,343 traces of
    `empc all`): the trace is the same, so it is copied to the other paths (or copied at once
    from a current one). One progress bar (``label``) counts completed runs."""
    from empc_cli.core.trace import stored_config_sha256

    unique = {job.path: job for job in jobs}
    outcomes: dict[Path, Outcome] = {}
    groups: dict[tuple[str, str], list[Job]] = {}  # same run, several paths
    for job in unique.values():
        groups.setdefault((job.experiment, config_sha256(job.config)), []).append(job)
    todo: list[list[Job]] = []
    for (_, sha), group in groups.items():
        current = [] if force else [j for j in group if stored_config_sha256(j.path) == sha]
        for job in current:
            outcomes[job.path] = Outcome(job.path, True, 0.0)
        missing = [j for j in group if j.path not in outcomes]
        if current and missing:  # the same run's trace exists under another path
            for job in missing:
                copy_trace(current[0].path, job.path)
                outcomes[job.path] = Outcome(job.path, False, 0.0)
        elif missing:
            todo.append(missing)
    count = sum(len(group) for group in todo)
    for name in dict.fromkeys(group[0].experiment for group in todo):
        compile_notice(name)  # before the bar: a first compile is not a frozen 0/N
    bar = None if progress is None or not count else progress.add_task(label, total=count)

    def done(group: list[Job], future: Future) -> None:
        ran = future.result()
        first, *others = group
        outcomes[first.path] = Outcome(first.path, ran.skipped, ran.seconds)
        for job in others:
            copy_trace(first.path, job.path)
            outcomes[job.path] = Outcome(job.path, False, 0.0)
        if progress is not None and bar is not None:
            progress.advance(bar, len(group))

    tasks = [
        Task(
            _execute,
            (group[0]._replace(path=group[0].path.absolute()), force),
            partial(done, group),
            run_cost(group[0]),
            group[0].experiment,
        )
        for group in todo
    ]
    return outcomes, tasks


def copy_trace(source: Path, target: Path) -> None:
    """The trace at ``source`` also at ``target`` (same run: same config, same bytes),
    written like a trace of the engine (atomic, no fsync: Engine.run syncs)."""
    atomic_write(target, Path(source).read_bytes(), sync=False)


def run_jobs(
    jobs: Sequence[Job],
    engine: Engine,
    progress: Progress | None,
    label: str,
    force: bool = False,
) -> dict[Path, Outcome]:
    """Each job's trace: kept when it exists with the same config hash, else run on ``engine``.

    Jobs with the same path run once. One progress bar (``label``) counts completed runs.
    Returns the outcome per trace path (as given).
    """
    outcomes, tasks = job_tasks(jobs, progress, label, force)
    engine.run(tasks)
    return outcomes

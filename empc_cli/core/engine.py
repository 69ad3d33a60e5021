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
a local cluster (:meth:`Engine.on_workers`). A local cluster runs in processes of its own
(:mod:`empc_cli.core.local_cluster`: its workers forked warm, no part of it on this
process's event loop) and starts while this process runs the first tasks of the queue; it is
killed once every result is in (:func:`dask_client`).
"""

from __future__ import annotations

import concurrent.futures
import itertools
import math
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from empc_cli.core.config import config_sha256
from empc_cli.core.files import atomic_write
from empc_cli.core.runner import Job, Outcome, compile_notice, execute, experiment
from empc_cli.core.threads import one_blas_thread
from empc_cli.core.warm import warm_process
from empc_cli.errors import EmpcError, interrupted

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
def dask_client(
    workers: int | None, scheduler: str | None, names: Sequence[str] = ()
) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, else of a new local cluster of processes.

    The local cluster (:mod:`empc_cli.core.local_cluster`) runs in processes of its own:
    ``workers`` single-threaded worker processes (default: one per core), forked warm with
    the studies ``names`` imported, and a scheduler that gives up on a task whose worker
    died instead of retrying it elsewhere. It is killed when the client closes (every result
    is in and the traces are synced, or an exception such as Ctrl-C ends the command).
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
    count = workers or os.cpu_count() or 1
    with _launched(count, names) as address:
        client = Client(address, timeout=f"{LOCAL_CLUSTER_TIMEOUT_S:g}s")
        try:
            client.wait_for_workers(count, timeout=LOCAL_CLUSTER_TIMEOUT_S)
            yield client
        finally:
            client.close()


LOCAL_CLUSTER_TIMEOUT_S = 60.0  # for a local cluster's scheduler and workers to come up
LAUNCHER_CLOSE_S = 5.0  # for the launcher to end its workers and itself, else killed


@contextmanager
def _launched(workers: int, names: Sequence[str]) -> Iterator[str]:
    """The launcher of a local cluster (:mod:`empc_cli.core.local_cluster`) started, its
    scheduler's address; its whole session killed on exit."""
    import json
    import subprocess
    import sys

    from empc_cli.core.local_cluster import LAUNCHER, THREAD_VARIABLES

    env = {**os.environ, **{name: "1" for name in THREAD_VARIABLES}}
    command = [sys.executable, "-c", LAUNCHER, json.dumps(sys.path), str(workers), *names]
    proc = subprocess.Popen(
        command,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
        start_new_session=True,  # a Ctrl-C at the terminal is this process's alone
    )
    assert proc.stdout is not None and proc.stdin is not None
    try:
        address = proc.stdout.readline().decode().strip()
        if not address:
            raise EmpcError(f"the local Dask cluster did not start (exit code {proc.wait()})")
        yield address
    finally:
        proc.stdin.close()  # the launcher kills its workers and exits (no graceful close)
        try:
            proc.wait(timeout=LAUNCHER_CLOSE_S)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever of the session is left
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        proc.stdout.close()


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
    args: Iterable[tuple[Any, ...]],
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
# tasks one at a time, is busy at most that share of the time (100 workers: 2.1 s batches).
# With the default workers (no --workers, no --scheduler) a command's runs go to a local
# cluster only when its start-up plus the work shared by the workers (plus the wait of
# each batch) is expected to take less than the work in this process; while the cluster
# starts this process does OVERLAP_SHARE x CLUSTER_START_S of the work itself (overlap):
#     CLUSTER_START_S + ((work - here) / PARALLEL_EFFICIENCY + batches * TASK_OVERHEAD_S)
#         / workers < work,   here = min(work, OVERLAP_SHARE * CLUSTER_START_S)
# provenance (2026-12-25, the local cluster in processes of its own, core/local_cluster.py;
# all measured UNDER LOAD 2-5 from other jobs on the 2 cores, so preliminary: the lead's idle
# rerun of these scripts replaces them):
# - CLUSTER_START_S: benchmarks/bench_overlap.py, 3 rounds at load 3.3-4.1: the cluster up
#   and warm while this process runs tasks 4.29, 3.21 and 1.57 s (median 3.21); with this
#   process idle benchmarks/bench_worker_start.py gives 1.19 and 1.64 s (medians of 3);
# - OVERLAP_SHARE: the same bench_overlap.py rounds, this process's speed meanwhile against
#   its speed alone: 0.68, 0.97, 0.72 (median 0.72);
# - TASK_OVERHEAD_S and SCHEDULER_TASK_S: bench_cluster.py's overhead(), 2 rounds at load
#   2.3: an empty batch 8.80 / 8.65 ms in the engine's stream, 2.50 / 1.72 ms each with 400
#   in flight (the scheduler's cost per task; median 2.1 ms);
# - PARALLEL_EFFICIENCY: benchmarks/bench_sweep.py --command sweep96 --engines 0,2, 3
#   interleaved rounds at load 3.8-4.6: CPU seconds of the whole command (all its processes)
#   in-process 24.4 s against 33.1 s on 2 workers (medians): the work costs 1/0.74 as much
#   CPU on the workers (Dask's share, and two busy processes contending on the shared
#   cores); the wall-time form in-process / (2 x (2-worker time - CLUSTER_START_S)) gave
#   0.43 there, load-bound.
# A wrong value costs time, never a result: both ways make the same rows.
BATCH_S = 1.0
MIN_BATCH_S = 0.2  # the shortest batch at a stream's end: TASK_OVERHEAD_S is 5 % of it
SCHEDULER_SHARE = 0.1
CLUSTER_START_S = 3.2
OVERLAP_SHARE = 0.72
TASK_OVERHEAD_S = 0.009
SCHEDULER_TASK_S = 0.0021
PARALLEL_EFFICIENCY = 0.74
UNKNOWN_TASK_S = 1.0  # a task without an expected cost (Task.cost 0), for the choice only


def batch_seconds(workers: int) -> float:
    """Expected seconds of one batch on a cluster of ``workers`` worker threads."""
    return max(BATCH_S, workers * SCHEDULER_TASK_S / SCHEDULER_SHARE)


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
        processes import the studies ``names`` before they start."""
        if self._client is None and self._starting is not None:
            starting, self._starting = self._starting, None
            self._client = starting.result()
        if self._client is None:
            client = dask_client(self.workers, self.scheduler, names)
            self._client = self._stack.enter_context(client)
        return self._client

    def _start_in_background(self, names: Sequence[str]) -> concurrent.futures.Future:
        """The local cluster started (its workers warm with ``names``) by a thread of its own
        while this one goes on; the future's result is the client, once its workers are up."""
        if self._starting is None:
            starting: concurrent.futures.Future = concurrent.futures.Future()

            def start() -> None:
                try:
                    up = self._stack.enter_context(dask_client(self.workers, None, names))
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
        queue = TaskQueue([tasks[i] for i in order])
        if not self.on_workers(len(tasks), work):
            while (task := queue.take()) is not None:
                _run_here(task)
            return
        names = sorted({t.experiment for t in tasks if t.experiment})
        if self._client is None and self.scheduler is None:
            # overlap: a local cluster starts (in processes of its own) while this process
            # runs tasks from the front of the queue, one at a time, until the workers are
            # up; from then on a thread hands the rest to the workers, in batches, and this
            # process takes no new task (2 workers on 2 cores: a third busy process slows
            # them as much as it adds)
            starting = self._start_in_background(names)
        else:
            self.start(names)
            self.warm(names)
            starting = None
        stream = _Stream(queue, starting or _done_future(self.client))
        try:
            while starting is not None and not starting.done():
                task = queue.take()
                if task is None:
                    break
                _run_here(task)
                stream.deliver(block=False)
            if stream.idle():
                return  # all done here; the cluster (still starting) serves the next stream
            stream.deliver(block=True)
        finally:
            stream.stop.set()
        self.start(names)


class TaskQueue:
    """The tasks of a stream, dearest first, taken from the front by this process (one at a
    time) and by the thread that feeds the workers (a batch at a time), under a lock."""

    def __init__(self, tasks: list[Task]) -> None:
        self.tasks, self.next, self.lock = tasks, 0, threading.Lock()
        self.left = sum(t.cost for t in tasks if t.cost > 0)  # expected seconds not taken
        self.batches = 0  # taken by the feeding thread

    def take(self) -> Task | None:
        with self.lock:
            if self.next >= len(self.tasks):
                return None
            task = self.tasks[self.next]
            self.next += 1
            self.left -= max(task.cost, 0.0)
            return task

    def take_batch(self, seconds: float, workers: int) -> list[Task]:
        """The next tasks of at least ``seconds`` expected work together (fewer once the
        work left is short: the last batches end together on every worker, as
        :func:`tail_batch_seconds`); a task without a cost alone."""
        with self.lock:
            size = tail_batch_seconds(seconds, self.left, workers)
            group: list[Task] = []
            total = 0.0
            while self.next < len(self.tasks):
                task = self.tasks[self.next]
                if task.cost <= 0 and group:
                    break
                group.append(task)
                self.next += 1
                self.left -= max(task.cost, 0.0)
                total += max(task.cost, 0.0)
                if task.cost <= 0 or total >= size:
                    break
            if group:
                self.batches += 1
            return group


class _Stream:
    """A thread that feeds ``queue``'s tasks to the cluster (once ``starting`` gives its
    client) in batches, one per worker thread in flight, and hands each batch's results to
    the thread that calls :meth:`deliver`, which calls each task's ``done``."""

    def __init__(self, queue: TaskQueue, starting: concurrent.futures.Future) -> None:
        import queue as queues

        self.queue, self.starting = queue, starting
        self.results: queues.Queue = queues.Queue()
        self.stop = threading.Event()
        self.ended = False
        self.thread = threading.Thread(target=self._feed, name="empc-stream", daemon=True)
        self.thread.start()

    def idle(self) -> bool:
        """Every task taken by this process and none by the feeding thread: nothing to wait
        for (the feeding thread stops)."""
        with self.queue.lock:
            if self.queue.next >= len(self.queue.tasks) and self.queue.batches == 0:
                self.stop.set()
                return True
        return False

    def deliver(self, block: bool) -> None:
        """Each task's ``done`` with its result, for the batches in so far; ``block``: until
        the stream ends (an error of the feeding thread raised here)."""
        import queue as queues

        while not self.ended:
            try:
                item = self.results.get(block=block)
            except queues.Empty:
                return
            if item is None:
                self.ended = True
            elif isinstance(item, BaseException):
                self.ended = True
                raise item
            else:
                group, results = item
                for task, (ok, value) in zip(group, results, strict=True):
                    task.done(_settled(ok, value))

    def _feed(self) -> None:
        try:
            client = self.starting.result()
            if not self.stop.is_set():
                self._stream(client)
        except BaseException as exc:  # noqa: BLE001 - raised in the delivering thread
            self.results.put(exc)
        finally:
            self.results.put(None)

    def _stream(self, client: Client) -> None:
        threads = max(1, sum(client.nthreads().values()))
        seconds = batch_seconds(threads)
        groups: dict[int, list[Task]] = {}
        index = itertools.count()

        def calls() -> Iterator[tuple[Any, ...]]:
            while not self.stop.is_set():
                group = self.queue.take_batch(seconds, threads)
                if not group:
                    return
                groups[next(index)] = group
                yield (run_batch, [(t.fn, t.args) for t in group])

        def done(j: int, future: Future) -> None:
            group = groups.pop(j)  # only the batches in flight are held here
            try:
                results = future.result()
            except Exception as exc:  # the batch was lost (its worker died): each run fails
                results = [(False, exc)] * len(group)
            self.results.put((group, results))

        # one batch per worker thread in flight: a worker holds only the batch it runs, so
        # one that dies loses that batch alone (Dask fails every task a dead worker held)
        run_tasks(client, None, calls(), done, batch=threads)


def _done_future(value: Any) -> concurrent.futures.Future:
    future: concurrent.futures.Future = concurrent.futures.Future()
    future.set_result(value)
    return future


def tail_batch_seconds(seconds: float, left: float, workers: int) -> float:
    """The expected seconds of the next batch: ``seconds``, or less once the work ``left``
    is under ``2 x workers`` such batches (a batch of a quarter of the work left per worker,
    at least :data:`MIN_BATCH_S`), so the workers' last batches end close together."""
    return max(MIN_BATCH_S, min(seconds, left / (2 * max(1, workers))))


def _run_here(task: Task) -> None:
    """``task`` in this process, its result (or exception) through the future to its done."""
    future: concurrent.futures.Future = concurrent.futures.Future()
    try:
        future.set_result(task.fn(*task.args))
    except Exception as exc:  # delivered through the future, as Dask does
        if interrupted(exc):  # a Ctrl-C inside compiled code: the command stops
            raise
        future.set_exception(exc)
    task.done(future)


def len_batches(count: int, work: float) -> int:
    """About how many batches the stream makes (:meth:`TaskQueue.take_batch`) of ``count``
    tasks of ``work`` seconds."""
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
    arrived: Callable[[list[Path]], None] | None = None,
) -> tuple[dict[Path, Outcome], list[Task]]:
    """The tasks of the jobs whose trace is missing or stale, and the outcome per trace path
    (kept traces now, the others filled in as their tasks complete). Jobs with the same path
    run once; so do jobs with the same experiment and config under different paths (a
    figure run and the claims' seed run with the spec's own seed: 26 of the 1,343 traces of
    `empc all`): the trace is the same, so it is copied to the other paths (or copied at once
    from a current one). One progress bar (``label``) counts completed runs;
    ``arrived(paths)`` is told the trace paths of each completed task once they are written."""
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
        if arrived is not None:
            arrived([job.path for job in group])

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

"""Parameter sweeps: many independent runs over a grid, in parallel on local cores.

Each grid point is a dict of dotted-key overrides; its trace goes to
``results/traces/<experiment>/sweep/<case>.h5`` and is skipped when it already exists with
the same config hash (an interrupted sweep resumes). Runs are independent tasks on Dask
(``dask.distributed``): a ``LocalCluster`` of worker processes (one per core) by default, or
an existing cluster given by its scheduler address; tasks are submitted in bounded batches.
"""

from __future__ import annotations

import itertools
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.progress import Progress

from empc_cli.config import load_spec, spec_path
from empc_cli.errors import EmpcError
from empc_cli.runs import Outcome, execute, experiment, resolve_config

if TYPE_CHECKING:
    from distributed import Client, Future


def parse_values(text: str) -> list[float]:
    """``"10:150:10"`` (inclusive start:stop:step) or ``"20,50,100"`` -> floats."""
    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            n = int(round((stop - start) / step)) + 1
            return [start + i * step for i in range(n) if start + i * step <= stop + 1e-9]
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise EmpcError(f"malformed range {text!r} (use START:STOP:STEP or a,b,c)") from None


def sweep_path(results: Path, name: str, case: str, seed: int | None = None) -> Path:
    """Trace of a sweep run; a point that sets ``run.seed`` has it in the file name."""
    stem = case if seed is None else f"{case}-seed{seed}"
    return results / "traces" / name / "sweep" / f"{stem}.h5"


def grid(axes: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Cartesian product of dotted-key value lists."""
    keys = list(axes)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*axes.values())]


def _run_point(name: str, overrides: dict[str, Any], results: Path) -> Outcome:
    exp = experiment(name)
    config = resolve_config(name, overrides)
    seed = overrides.get("run.seed")
    return execute(exp, config, sweep_path(results, name, exp.case_of(config), seed))


@contextmanager
def dask_client(workers: int | None, scheduler: str | None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, else of a new local cluster of processes.

    The local cluster has ``workers`` single-threaded worker processes (default: one per
    core) and gives up on a task whose worker died instead of retrying it elsewhere.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise EmpcError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None
        with client:
            yield client
        return
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        with cluster, Client(cluster) as client:
            yield client


def run_tasks(
    client: Client,
    fn: Callable[..., Any],
    args: Sequence[tuple[Any, ...]],
    done: Callable[[int, Future], None],
    batch: int | None = None,
) -> None:
    """Submit ``fn(*a)`` for each ``a`` with at most ``batch`` in flight; ``done(i, future)``.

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
            future = client.submit(fn, *item[1], pure=False)
            index[future.key] = item[0]
            pending.add(future)

    for _ in range(limit):
        submit_next()
    for future in pending:
        done(index.pop(future.key), future)
        future.release()
        submit_next()


def run_sweep(
    name: str,
    points: list[dict[str, Any]],
    results: Path,
    workers: int | None,
    progress: Progress | None,
    scheduler: str | None = None,
) -> list[Outcome]:
    """Run every grid point on Dask, one trace each; one progress bar fed by completions."""
    experiment(name)  # unknown names fail before any process starts
    for point in points:  # and so do malformed overrides
        resolve_config(name, point)
    task = None if progress is None else progress.add_task(f"sweep {name}", total=len(points))
    outcomes: list[Outcome] = []

    def done(_: int, future: Future) -> None:
        outcomes.append(future.result())
        if progress is not None and task is not None:
            progress.advance(task)

    with dask_client(workers, scheduler) as client:
        run_tasks(client, _run_point, [(name, p, results) for p in points], done)
    return sorted(outcomes, key=lambda o: o.path)


def auv_grid(
    controllers: list[str] | None = None, offsets: list[float] | None = None
) -> list[dict[str, Any]]:
    """The AUV offset sweep: the spec's [sweep] table unless controllers/offsets are given."""
    table = load_spec(spec_path("auv")).get("sweep", {})
    controllers = controllers or list(table.get("controllers", ()))
    offsets = offsets or parse_values(str(table.get("offsets_m", "")))
    if not controllers or not offsets:
        raise EmpcError("the AUV sweep needs controllers and offsets ([sweep] table or options)")
    if min(offsets) <= 0:
        raise EmpcError(f"offsets must be positive, got {min(offsets):g}")
    return grid({"mpc.controller": controllers, "run.offset_m": offsets})

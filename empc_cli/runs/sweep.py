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
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from rich.progress import Progress
from tables import NaturalNameWarning

from empc_cli.config import config_sha256, load_spec, spec_path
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
            dashboard_address=":0",  # any free port: never collides with another cluster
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


def _flat_keys(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat_keys(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def grid_key(name: str, key: str) -> str:
    """Dotted config key of a ``--grid`` key: ``mpc.controller``, or a unique leaf
    (``controller``) or leaf stem (``offset`` for ``run.offset_m``)."""
    keys = _flat_keys(resolve_config(name, {}))
    if key in keys:
        return key
    leaf = [k for k in keys if k.rsplit(".", 1)[-1] == key]
    stem = [k for k in keys if k.rsplit(".", 1)[-1].startswith(f"{key}_")]
    found = leaf or stem
    if len(found) != 1:
        why = "ambiguous" if found else "unknown"
        raise EmpcError(f"{why} grid key {key!r} for {name} (use a dotted key, e.g. run.seed)")
    return found[0]


def parse_grid(name: str, items: list[str]) -> dict[str, list[Any]]:
    """``["controller=C1,C3", "offset=10:150:5"]`` -> dotted key -> values (typed like the spec)."""
    defaults = _flat_keys(resolve_config(name, {}))
    axes: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise EmpcError(f"malformed grid {item!r} (use KEY=VALUES, e.g. offset=10:150:5)")
        dotted = grid_key(name, key.strip())
        kind = type(defaults[dotted])
        if kind in (int, float) and kind is not bool:
            values: list[Any] = [kind(v) for v in parse_values(text)]
        elif kind is bool:
            values = [v.strip().lower() in ("1", "true", "yes") for v in text.split(",")]
        else:
            values = [v.strip() for v in text.split(",") if v.strip()]
        if not values:
            raise EmpcError(f"malformed grid {item!r}: no values")
        axes[dotted] = values
    return axes


def with_seeds(points: list[dict[str, Any]], seeds: int | None) -> list[dict[str, Any]]:
    """Each point once per seed 0..seeds-1 (``run.seed``); unchanged when ``seeds`` is None."""
    if seeds is None:
        return points
    if seeds < 1:
        raise EmpcError(f"--seeds must be at least 1, got {seeds}")
    return [{**p, "run.seed": s} for p in points for s in range(seeds)]


TABLE_KEY = "runs"
FIXED_COLUMNS = ("config_sha256", "status", "error", "wall_s")
ERROR_CHARS = 240


def metric_row(name: str, point: dict[str, Any]) -> dict[str, Any]:
    """Run one point without a trace: its grid values, hash, metrics, status and wall time.

    A run that raises gives a row with status ``failed`` and the error, never an exception.
    """
    config = resolve_config(name, point)
    row: dict[str, Any] = {**point, "config_sha256": config_sha256(config)}
    start = time.perf_counter()
    try:
        metrics = experiment(name).run(config, None).metrics
        row.update(status="ok", error="")
    except Exception as exc:  # a failed run is a row, the sweep goes on
        metrics = {}
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:ERROR_CHARS])
    row["wall_s"] = time.perf_counter() - start
    for key, value in metrics.items():
        row[key] = value if isinstance(value, str) else float(value)
    return row


def read_table(path: Path) -> pd.DataFrame:
    """The sweep table, the last row of each config hash (a rerun failed row replaced)."""
    if not path.exists():
        raise EmpcError(f"no sweep table {path}")
    try:
        frame = pd.read_hdf(path, TABLE_KEY)
    except (OSError, KeyError, ValueError) as exc:
        raise EmpcError(f"sweep table {path} is not readable: {exc}") from None
    return frame.drop_duplicates("config_sha256", keep="last").reset_index(drop=True)


class _TableWriter:
    """Appends rows to one HDF5 table (pandas ``HDFStore``, format ``table``)."""

    def __init__(self, path: Path, grid_keys: list[str]) -> None:
        self.path = path
        self.grid_keys = grid_keys
        self.columns: list[str] | None = None
        self.rows: list[dict[str, Any]] = []
        if path.exists():
            with pd.HDFStore(path, mode="r") as store:
                if TABLE_KEY in store:
                    self.columns = list(store.select(TABLE_KEY, stop=0).columns)

    def finished(self) -> set[str]:
        """Config hashes with an ``ok`` row (resume skips them)."""
        if self.columns is None:
            return set()
        done = pd.read_hdf(self.path, TABLE_KEY, columns=["config_sha256", "status"])
        return set(done.loc[done["status"] == "ok", "config_sha256"])

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)

    def flush(self) -> None:
        """Append the buffered rows; the columns are fixed by the first row that ran."""
        if not self.rows:
            return
        if self.columns is None:
            ran = [r for r in self.rows if r["status"] == "ok"] or self.rows
            fixed = [*self.grid_keys, *FIXED_COLUMNS]
            self.columns = fixed + sorted(k for k in ran[0] if k not in fixed)
        frame = pd.DataFrame(self.rows).reindex(columns=self.columns)
        for col in frame.columns:
            if frame[col].dtype == object:
                frame[col] = frame[col].fillna("").astype(str)
        sizes = {c: ERROR_CHARS if c == "error" else 64 for c in frame if frame[c].dtype == object}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NaturalNameWarning)  # dotted column names
            with pd.HDFStore(self.path, mode="a") as store:
                store.append(TABLE_KEY, frame, format="table", min_itemsize=sizes, index=False)
        self.rows = []


def run_metrics_sweep(
    name: str,
    points: list[dict[str, Any]],
    table: Path,
    workers: int | None,
    progress: Progress | None,
    scheduler: str | None = None,
    task: Callable[[str, dict[str, Any]], dict[str, Any]] = metric_row,
    flush_every: int = 50,
) -> tuple[int, int, int]:
    """One row per point appended to ``table``; points with an ``ok`` row are not rerun.

    A run that raises, or whose worker died, is a ``failed`` row (rerun by the next call).
    Returns (rows written, rows kept, failed rows written).
    """
    experiment(name)
    hashes = [config_sha256(resolve_config(name, p)) for p in points]
    writer = _TableWriter(table, sorted({k for p in points for k in p}))
    done = writer.finished()
    todo = [(p, h) for p, h in zip(points, hashes, strict=True) if h not in done]
    bar = None if progress is None else progress.add_task(f"sweep {name}", total=len(todo))
    failed = 0

    def collect(i: int, future: Future) -> None:
        nonlocal failed
        try:
            row = future.result()
        except Exception as exc:  # the worker died (KilledWorker) or the task was lost
            point, sha = todo[i]
            msg = f"{type(exc).__name__}: {exc}"[:ERROR_CHARS]
            row = {**point, "config_sha256": sha, "status": "failed", "error": msg, "wall_s": 0.0}
        failed += row["status"] != "ok"
        writer.add(row)
        if len(writer.rows) >= flush_every:
            writer.flush()
        if progress is not None and bar is not None:
            progress.advance(bar)

    try:
        if todo:
            with dask_client(workers, scheduler) as client:
                run_tasks(client, task, [(name, p) for p, _ in todo], collect)
    finally:
        writer.flush()
    return len(todo), len(points) - len(todo), failed

"""Parameter sweeps: many independent runs over a grid, on the run engine (Dask).

Each grid point is a dict of dotted-key overrides. With traces, a point's trace goes to
``results/traces/<experiment>/sweep/<case>.h5`` and is skipped when it already exists with
the same config hash; metrics only, a point is one row of one HDF5 table, skipped when an
``ok`` row of its config hash exists. Either way an interrupted sweep resumes.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from empc_cli.core.config import config_sha256, load_spec, spec_path
from empc_cli.core.engine import Engine, Task, run_cost, run_jobs
from empc_cli.core.files import atomic_write, locked
from empc_cli.core.overrides import dotted_key, flat_keys
from empc_cli.core.runner import (
    EXPERIMENTS,
    Job,
    Outcome,
    experiment,
    metrics_only,
    resolve_config,
)
from empc_cli.core.schema import validate_overrides
from empc_cli.errors import EmpcError, interrupted, note

if TYPE_CHECKING:  # pandas and PyTables (~0.5 s to import) only where a table is read or written
    import pandas as pd
    from distributed import Future
    from rich.progress import Progress


def check_size(lengths: list[int], max_runs: int) -> int:
    """Runs of a grid with axes of ``lengths`` (counted before the grid is built)."""
    runs = math.prod(lengths)
    if runs > max_runs:
        raise EmpcError(f"the grid has {runs:,} runs, more than {max_runs:,}: raise --max-runs")
    return runs


def parse_values(text: str, max_runs: int | None = None) -> list[float]:
    """``"10:150:10"`` (inclusive start:stop:step) or ``"20,50,100"`` -> finite floats; a
    range of more than ``max_runs`` values is refused before it is built."""
    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if not all(map(math.isfinite, (start, stop, step))) or step <= 0 or stop < start:
                raise ValueError
            n = int(round((stop - start) / step)) + 1
            if max_runs is not None:
                check_size([n], max_runs)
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


def run_sweep(
    name: str,
    points: list[dict[str, Any]],
    results: Path,
    engine: Engine,
    progress: Progress | None,
) -> list[Outcome]:
    """Run every grid point on the engine, one trace each; one progress bar."""
    exp = experiment(name)  # unknown names fail before any process starts
    jobs = []
    for point in points:  # and so do malformed overrides
        config = resolve_config(name, point)
        path = sweep_path(results, name, exp.case_of(config), point.get("run.seed"))
        jobs.append(Job(name, config, path))
    outcomes = run_jobs(jobs, engine, progress, f"sweep {name}")
    return sorted(outcomes.values(), key=lambda o: o.path)


def auv_grid(
    controllers: list[str] | None = None, offsets: list[float] | None = None
) -> list[dict[str, Any]]:
    """The AUV offset grid (no seeds): the spec's [sweep] table unless controllers/offsets
    are given."""
    table = _sweep_table("auv")
    controllers = controllers or list(table.get("controllers", ()))
    offsets = offsets or parse_values(str(table.get("offsets_m", "")))
    if not controllers or not offsets:
        raise EmpcError("the AUV sweep needs controllers and offsets ([sweep] table or options)")
    if min(offsets) <= 0:
        raise EmpcError(f"offsets must be positive, got {min(offsets):g}")
    return grid({"mpc.controller": controllers, "run.offset_m": offsets})


def _sweep_table(name: str) -> dict[str, Any]:
    return load_spec(spec_path(name)).get("sweep", {})


def spec_seeds(name: str) -> int:
    """Seeds of the spec's ``[sweep]`` table (1 without one)."""
    return int(_sweep_table(name).get("seeds", 1))


def default_points(name: str, seeds: int | None = None) -> list[dict[str, Any]]:
    """The study's own sweep (its ``sweep_points``: AUV controllers x offsets, the PBR
    sensitivity grid) on seeds 0..N-1, N from the spec's [sweep] table unless ``seeds``."""
    if seeds is not None and seeds < 1:
        raise EmpcError(f"--seeds must be at least 1, got {seeds}")
    points = experiment(name).sweep_points
    if points is None:
        raise EmpcError(f"no sweep defined for experiment {name!r}: give --grid KEY=VALUES")
    return points(seeds)


def figure_sweeps() -> dict[str, str]:
    """Figure id -> the study whose spec sweep's rows it draws (figS3_1: auv, figS5_1: pbr)."""
    return {e.sweep_figure: e.name for e in EXPERIMENTS.values() if e.sweep_figure}


def figure_table(results: Path, fig_id: str) -> Path:
    """The metrics-only table a sweep figure reads: ``<results>/sweeps/<fig_id>.h5``."""
    return results / "sweeps" / f"{fig_id}.h5"


def figure_rows(results: Path, fig_id: str) -> pd.DataFrame | None:
    """The rows of a figure's sweep (its spec grid, by config hash), or None until every
    point has a row; failed rows are included (column ``status``)."""
    name = figure_sweeps()[fig_id]
    path = figure_table(results, fig_id)
    if not path.exists():
        return None
    wanted = {config_sha256(resolve_config(name, p)) for p in default_points(name)}
    frame = read_table(path)
    frame = frame[frame["config_sha256"].isin(wanted)].reset_index(drop=True)
    return frame if len(frame) == len(wanted) else None


def parse_grid(name: str, items: list[str], max_runs: int | None = None) -> dict[str, list[Any]]:
    """``["controller=C1,C3", "offset=10:150:5"]`` -> dotted key -> values (typed like the spec)."""
    defaults = flat_keys(resolve_config(name, {}))
    axes: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise EmpcError(f"malformed grid {item!r} (use KEY=VALUES, e.g. offset=10:150:5)")
        dotted = dotted_key(name, key.strip(), defaults)
        if dotted in axes:
            raise EmpcError(f"--grid {dotted} given twice (give its values once: KEY=A,B)")
        kind = type(defaults[dotted])
        if kind in (int, float) and kind is not bool:
            numbers = parse_values(text, max_runs)
            if kind is int and not all(v.is_integer() for v in numbers):
                raise EmpcError(f"malformed grid {item!r}: {dotted} takes integers")
            values: list[Any] = [kind(v) for v in numbers]
        elif kind is bool:
            words = [v.strip().lower() for v in text.split(",")]
            if not set(words) <= {"true", "false"}:
                raise EmpcError(f"malformed grid {item!r}: {dotted} takes true or false")
            values = [w == "true" for w in words]
        else:
            values = [v.strip() for v in text.split(",") if v.strip()]
        if not values:
            raise EmpcError(f"malformed grid {item!r}: no values")
        for value in values:
            validate_overrides(name, {dotted: value}, f"--grid {key.strip()}")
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


def metric_row(name: str, point: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """Run ``config`` (the point's resolved config) without a trace: one table row of the
    point's grid values, config hash, metrics, status and wall time.

    A run that raises gives a row with status ``failed`` and the error, never an exception.
    """
    row: dict[str, Any] = {**point, "config_sha256": config_sha256(config)}
    start = time.perf_counter()
    try:
        with metrics_only():  # no trace kept: a run may skip what no metric reads
            metrics = experiment(name).run(config, None).metrics
        row.update(status="ok", error="")
    except Exception as exc:  # a failed run is a row, the sweep goes on
        if interrupted(exc):  # a Ctrl-C inside compiled code: the sweep stops
            raise
        metrics = {}
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:ERROR_CHARS])
    row["wall_s"] = time.perf_counter() - start
    return row | metric_columns(metrics)


def metric_columns(metrics: dict[str, Any]) -> dict[str, Any]:
    """A run's metrics as table columns: strings as they are, every other value a float."""
    return {k: v if isinstance(v, str) else float(v) for k, v in metrics.items()}


CHUNK_PREFIX = "part-"
# Rows a writer buffers at most before it appends them (memory, and what a kill can lose).
MAX_CHUNK_ROWS = 1000


def _legacy(path: Path) -> Path:
    """Where an old single-file table waits while its new table folder is renamed in (a
    kill in between leaves it here: readers read it, the next writer puts it back)."""
    return path.with_name(f".{path.name}.legacy")


def _chunk_number(path: Path) -> int:
    return int(path.stem[len(CHUNK_PREFIX) :])


def table_files(path: Path) -> list[Path]:
    """The HDF5 files of a table in the order they were written: an old single-file table
    is itself; a table folder is its chunk files ``part-NNNNNN.h5`` (each written whole and
    atomically by one append; a folder appears with its first chunk in it)."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        legacy = _legacy(path)
        return [legacy] if legacy.is_file() else []
    chunks = [
        c
        for c in path.glob(f"{CHUNK_PREFIX}*.h5")
        if c.stem[len(CHUNK_PREFIX) :].isdigit() and c.is_file()
    ]
    return sorted(chunks, key=_chunk_number)


def check_table(path: Path, what: str = "--out") -> Path:
    """``path`` can be written as a sweep table: a new file name, an old single-file table
    or a table folder (chunk files and nothing else but their temporary files; a folder
    without a chunk is not a table: a table folder appears with its first chunk)."""
    from empc_cli.core.files import check_output_file

    path = Path(path)
    if path.is_dir():
        strays = [p for p in path.iterdir() if not p.name.lstrip(".").startswith(CHUNK_PREFIX)]
        if strays or not table_files(path):
            raise EmpcError(f"{what} {path} is a directory, not a sweep table (give a file name)")
        return path
    return check_output_file(path, what)


def _read_file(path: Path, table: Path, columns: list[str] | None = None) -> pd.DataFrame:
    import pandas as pd

    try:
        return pd.read_hdf(path, TABLE_KEY, columns=columns)
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        raise EmpcError(f"sweep table {table} is not readable: {exc}") from None


def _read_rows(path: Path) -> pd.DataFrame:
    """Every row of the table, its chunks in the order written; the columns are the union
    (the first chunk's order, then each later chunk's new columns sorted, as one appended
    table had them), text left blank where a chunk had no such column."""
    import pandas as pd

    frames = [_read_file(f, path) for f in table_files(path)]
    if not frames:
        raise EmpcError(f"no sweep table {path}")
    if len(frames) == 1:
        return frames[0]
    columns = list(frames[0].columns)
    for frame in frames[1:]:
        columns += sorted(set(frame.columns) - set(columns))
    whole = pd.concat(frames, ignore_index=True).reindex(columns=columns)
    for col in whole:
        if any(col in f and _is_text(f[col]) for f in frames):
            whole[col] = whole[col].fillna("")
    return whole


def _is_text(column: pd.Series) -> bool:
    from pandas.api.types import is_string_dtype

    return column.dtype == object or is_string_dtype(column)


def _row_count(path: Path, table: Path) -> int:
    import pandas as pd

    try:
        with pd.HDFStore(path, mode="r") as store:
            return int(store.get_storer(TABLE_KEY).nrows)
    except (OSError, KeyError, ValueError, RuntimeError, AttributeError) as exc:
        raise EmpcError(f"sweep table {table} is not readable: {exc}") from None


def read_table(path: Path) -> pd.DataFrame:
    """The sweep table, the last row of each config hash (a rerun failed row replaced).
    Rows without a config hash or a status (blank or partial) are dropped, with a note."""
    if not table_files(path):
        raise EmpcError(f"no sweep table {path}")
    frame = _read_rows(path)
    whole = frame["config_sha256"].str.len().eq(64) & frame["status"].isin(["ok", "failed"])
    if not whole.all():
        note(f"sweep table {path}: {int((~whole).sum())} blank or partial rows dropped")
        frame = frame[whole]
    return frame.drop_duplicates("config_sha256", keep="last").reset_index(drop=True)


def _fsync_folder(folder: Path) -> None:
    import os

    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class _TableWriter:
    """Appends rows to one table: a folder of HDF5 chunk files (pandas ``HDFStore``, format
    ``table``), one chunk per append, read as one table (:func:`read_table`).

    An append builds its rows' chunk in memory, locks the table
    (:func:`empc_cli.core.files.locked`, so concurrent sweeps on one table take turns and
    lose no row), writes the chunk under the next free number atomically (temporary file,
    fsync, rename: a full disk or a kill leaves the table as it was) and checks its row
    count on disk. Nothing written is ever rewritten: an append costs its own rows, and
    memory holds only the rows not yet appended. A failed append is an error; its rows are
    not in the table, so the next run of the sweep reruns them. An old single-file table
    becomes the folder's first chunk on the first append.
    """

    def __init__(self, path: Path, grid_keys: list[str]) -> None:
        self.path = Path(path)
        self.grid_keys = grid_keys
        self.rows: list[dict[str, Any]] = []
        self.written = 0  # rows of this writer verified on disk
        self.on_disk = 0  # rows of the table: counted by finished(), plus this writer's

    def finished(self) -> set[str]:
        """Config hashes whose last whole row is ``ok`` (resume skips them); reads only the
        hash and status columns, chunk by chunk."""
        last: dict[str, str] = {}
        self.on_disk = 0
        for part in table_files(self.path):
            frame = _read_file(part, self.path, ["config_sha256", "status"])
            self.on_disk += len(frame)
            whole = frame["config_sha256"].str.len().eq(64) & frame["status"].isin(["ok", "failed"])
            kept = frame[whole]
            last.update(zip(kept["config_sha256"], kept["status"], strict=True))
        return {sha for sha, status in last.items() if status == "ok"}

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)

    def due(self, every: int) -> bool:
        """Time to append: ``every`` rows buffered, or a tenth of the table's rows when that
        is more, up to :data:`MAX_CHUNK_ROWS` (so a long sweep makes few chunk files)."""
        return len(self.rows) >= max(every, min(self.on_disk // 10, MAX_CHUNK_ROWS))

    def flush(self) -> None:
        """Append the buffered rows as one new chunk (grid keys and fixed columns first,
        metrics sorted)."""
        import pandas as pd

        if not self.rows:
            return
        frame = pd.DataFrame(self.rows)
        fixed = [c for c in (*self.grid_keys, *FIXED_COLUMNS) if c in frame]
        frame = frame.reindex(columns=fixed + sorted(set(frame.columns) - set(fixed)))
        image = self._image(frame)
        with locked(self.path):
            if self.path.is_dir():
                _legacy(self.path).unlink(missing_ok=True)  # left by a kill after the rename
                number = max(map(_chunk_number, table_files(self.path)), default=0)
                chunk = atomic_write(self.path / f"{CHUNK_PREFIX}{number + 1:06d}.h5", image)
            else:
                chunk = self._new_folder(image)
            on_disk = _row_count(chunk, self.path)
        if on_disk != len(frame):
            raise EmpcError(f"sweep table {self.path}: {on_disk} rows on disk, not {len(frame)}")
        self.written += len(frame)
        self.on_disk += len(frame)
        self.rows = []

    def _new_folder(self, image: bytes) -> Path:
        """The table's folder, made (under the lock) as a temporary folder with its first
        chunk, then renamed in: a table folder never exists without a chunk. An old
        single-file table is its chunk 0 (a hard link, else a copy); it waits at
        :func:`_legacy` during the two renames. Returns the new chunk."""
        import os
        import shutil

        from empc_cli.core.files import write_error

        path, legacy = self.path, _legacy(self.path)
        for stale in path.parent.glob(f".{path.name}.*.tmpdir"):  # of a dead writer
            shutil.rmtree(stale, ignore_errors=True)
        if legacy.is_file() and not path.exists():  # a kill between the renames below
            os.rename(legacy, path)
        folder = path.with_name(f".{path.name}.{os.getpid()}.tmpdir")
        try:
            folder.mkdir(parents=True)
            if path.is_file():
                first = folder / f"{CHUNK_PREFIX}{0:06d}.h5"
                try:
                    os.link(path, first)
                except OSError:
                    shutil.copyfile(path, first)
            chunk = atomic_write(folder / f"{CHUNK_PREFIX}{1:06d}.h5", image)
            if path.is_file():
                os.rename(path, legacy)
            os.rename(folder, path)
            _fsync_folder(path.parent)
            legacy.unlink(missing_ok=True)
        except OSError as exc:
            raise write_error(path, exc) from None
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        return path / chunk.name

    @staticmethod
    def _image(frame: pd.DataFrame) -> bytes:
        """The rows as the bytes of an HDF5 file built in memory. Text columns (object or
        pandas string dtype) get a fixed width: 64 characters, the error ``ERROR_CHARS``."""
        import pandas as pd
        from tables import NaturalNameWarning

        text = [c for c in frame if _is_text(frame[c])]
        for col in text:
            frame[col] = frame[col].fillna("").astype(str)
        sizes = {c: ERROR_CHARS if c == "error" else 64 for c in text}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NaturalNameWarning)  # dotted column names
            with pd.HDFStore(
                "table.h5", mode="w", driver="H5FD_CORE", driver_core_backing_store=0
            ) as store:
                store.append(TABLE_KEY, frame, format="table", min_itemsize=sizes, index=False)
                store.flush()
                return store._handle.get_file_image()


def run_metrics_sweep(
    name: str,
    points: list[dict[str, Any]],
    table: Path,
    engine: Engine,
    progress: Progress | None,
    task: Callable[[str, dict[str, Any], dict[str, Any]], dict[str, Any]] = metric_row,
    flush_every: int = 50,
    resolve_point: Callable[[str, dict[str, Any]], dict[str, Any]] = resolve_config,
    redo: frozenset[str] = frozenset(),
    cost: Callable[[str, dict[str, Any]], float] | None = None,
) -> tuple[int, int, int]:
    """One row per point appended to ``table``; points with an ``ok`` row are not rerun
    (except the config hashes in ``redo``: their new row replaces the old one).

    ``resolve_point(name, point)`` makes a point's config (default: the spec with the
    point's dotted-key overrides); ``cost(name, config)`` its expected seconds (default: one
    run, :func:`~empc_cli.core.engine.run_cost`), for the engine's batches and choice.

    A run that raises, or whose worker died, is a ``failed`` row (rerun by the next call).
    Rows are appended every ``flush_every`` rows, or every tenth of the table's rows when
    that is more, up to :data:`MAX_CHUNK_ROWS` (each append is one chunk file: a long sweep
    makes few files, holds at most that many rows, and a kill loses at most those).
    Returns (rows written and verified on disk, rows kept, failed rows written).
    """
    sweep = MetricsSweep(
        name, points, table, progress, task, flush_every, resolve_point, redo, cost
    )
    try:
        engine.run(sweep.tasks)
    finally:
        sweep.writer.flush()
    return sweep.counts()


def packed_call(
    task: Callable[[str, dict[str, Any], dict[str, Any]], dict[str, Any]],
    name: str,
    point: dict[str, Any],
    config: bytes,
) -> dict[str, Any]:
    """``task(name, point, config)`` with the config sent as its pickled bytes."""
    import pickle

    return task(name, point, pickle.loads(config))


class MetricsSweep:
    """The tasks of a metrics-only sweep (points without an ``ok`` row) and the table they
    append to, so that a command can run them in one stream with its other runs
    (:meth:`Engine.run`); call ``writer.flush()`` when the stream ends, then :meth:`counts`.
    See :func:`run_metrics_sweep` for the rules."""

    def __init__(
        self,
        name: str,
        points: list[dict[str, Any]],
        table: Path,
        progress: Progress | None,
        task: Callable[[str, dict[str, Any], dict[str, Any]], dict[str, Any]] = metric_row,
        flush_every: int = 50,
        resolve_point: Callable[[str, dict[str, Any]], dict[str, Any]] = resolve_config,
        redo: frozenset[str] = frozenset(),
        cost: Callable[[str, dict[str, Any]], float] | None = None,
    ) -> None:
        experiment(name)
        cost = cost or (lambda name, config: run_cost(Job(name, config, table)))
        self.name = name
        import pickle

        # per point its config hash, expected cost and config as pickled bytes (~1.5 kB,
        # against ~8 kB as a live dict: a 10^5-point study's configs in ~150 MB, not 800)
        resolved = []
        for p in points:
            config = resolve_point(name, p)
            blob = pickle.dumps(config, protocol=pickle.HIGHEST_PROTOCOL)
            resolved.append((p, config_sha256(config), cost(name, config), blob))
        self.writer = _TableWriter(table, sorted({k for p in points for k in p}))
        done = self.writer.finished() - redo
        todo = [item for item in resolved if item[1] not in done]
        self.kept = len(points) - len(todo)
        self.failed = 0
        self.progress, self.flush_every = progress, flush_every
        self.bar = None if progress is None else progress.add_task(f"sweep {name}", total=len(todo))
        self._todo = todo
        self.tasks = [
            Task(packed_call, (task, name, p, blob), partial(self._collect, p, sha), c, name)
            for p, sha, c, blob in todo
        ]
        self.from_traces: list[tuple[dict[str, Any], str, Path]] = []

    def reuse(self, runs: dict[str, Path]) -> None:
        """Points whose run is also a trace run of the same command (``runs``: config hash ->
        trace path, for :data:`metric_row` rows only): no task; :meth:`fill` makes their
        rows from those traces when the stream has ended (the same run gives the same
        metrics; ``empc all``: 31 of the 315 AUV rows equal a figure or claim run)."""
        keep = [i for i, item in enumerate(self._todo) if item[1] not in runs]
        self.from_traces = [(p, sha, runs[sha]) for p, sha, _, _ in self._todo if sha in runs]
        self.tasks = [self.tasks[i] for i in keep]

    def fill(self, seconds: Callable[[Path], float]) -> None:
        """The rows of :meth:`reuse`, as :func:`metric_row` makes them, from the traces'
        metrics; ``wall_s`` = ``seconds(trace)``, the run's time in its worker."""
        from empc_cli.core.trace import read_trace

        for point, sha, path in self.from_traces:
            row: dict[str, Any] = {**point, "config_sha256": sha, "status": "ok", "error": ""}
            row["wall_s"] = seconds(path)
            self.writer.add(row | metric_columns(read_trace(path).metrics))
            if self.progress is not None and self.bar is not None:
                self.progress.advance(self.bar)
        self.from_traces = []

    def _collect(self, point: dict[str, Any], sha: str, future: Future) -> None:
        try:
            row = future.result()
        except Exception as exc:  # the worker died (KilledWorker) or the task was lost
            msg = f"{type(exc).__name__}: {exc}"[:ERROR_CHARS]
            row = {**point, "config_sha256": sha, "status": "failed", "error": msg, "wall_s": 0.0}
        self.failed += row["status"] != "ok"
        self.writer.add(row)
        if self.writer.due(self.flush_every):
            self.writer.flush()
        if self.progress is not None and self.bar is not None:
            self.progress.advance(self.bar)

    def counts(self) -> tuple[int, int, int]:
        """(rows written and verified on disk, rows kept, failed rows written)."""
        return self.writer.written, self.kept, self.failed

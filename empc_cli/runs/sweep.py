"""Parameter sweeps: many independent runs over a grid, on the run engine (Dask).

Each grid point is a dict of dotted-key overrides. With traces, a point's trace goes to
``results/traces/<experiment>/sweep/<case>.h5`` and is skipped when it already exists with
the same config hash; metrics only, a point is one row of one HDF5 table, skipped when an
``ok`` row of its config hash exists. Either way an interrupted sweep resumes.
"""

from __future__ import annotations

import itertools
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from pandas.api.types import is_string_dtype
from rich.progress import Progress
from tables import NaturalNameWarning

from empc_cli.config import config_sha256, load_spec, spec_path
from empc_cli.errors import EmpcError
from empc_cli.overrides import dotted_key, flat_keys
from empc_cli.runs import Job, Outcome, experiment, resolve_config
from empc_cli.runs.engine import Engine, run_jobs
from empc_cli.runs.pbr import pbr_grid

if TYPE_CHECKING:
    from distributed import Future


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


def default_points(name: str, seeds: int | None = None) -> list[dict[str, Any]]:
    """The spec's own sweep (AUV controllers x offsets, the PBR sensitivity grid) on seeds
    0..N-1, N from the spec's [sweep] table unless ``seeds`` is given."""
    if seeds is not None and seeds < 1:
        raise EmpcError(f"--seeds must be at least 1, got {seeds}")
    if name == "auv":
        return with_seeds(auv_grid(), seeds or int(_sweep_table("auv").get("seeds", 1)))
    if name == "pbr":
        return pbr_grid(seeds)
    raise EmpcError(f"no sweep defined for experiment {name!r}: give --grid KEY=VALUES")


FIGURE_SWEEPS = {"figS3_1": "auv", "figS5_1": "pbr"}  # figure id -> experiment of its sweep


def figure_table(results: Path, fig_id: str) -> Path:
    """The metrics-only table a sweep figure reads: ``<results>/sweeps/<fig_id>.h5``."""
    return results / "sweeps" / f"{fig_id}.h5"


def figure_rows(results: Path, fig_id: str) -> pd.DataFrame | None:
    """The rows of a figure's sweep (its spec grid, by config hash), or None until every
    point has a row; failed rows are included (column ``status``)."""
    name = FIGURE_SWEEPS[fig_id]
    path = figure_table(results, fig_id)
    if not path.exists():
        return None
    wanted = {config_sha256(resolve_config(name, p)) for p in default_points(name)}
    frame = read_table(path)
    frame = frame[frame["config_sha256"].isin(wanted)].reset_index(drop=True)
    return frame if len(frame) == len(wanted) else None


def parse_grid(name: str, items: list[str]) -> dict[str, list[Any]]:
    """``["controller=C1,C3", "offset=10:150:5"]`` -> dotted key -> values (typed like the spec)."""
    defaults = flat_keys(resolve_config(name, {}))
    axes: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise EmpcError(f"malformed grid {item!r} (use KEY=VALUES, e.g. offset=10:150:5)")
        dotted = dotted_key(name, key.strip(), defaults)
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


def metric_row(name: str, point: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """Run ``config`` (the point's resolved config) without a trace: one table row of the
    point's grid values, config hash, metrics, status and wall time.

    A run that raises gives a row with status ``failed`` and the error, never an exception.
    """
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
        self.widths_fixed = True  # text columns of the file have the widths of _write
        if path.exists():
            with pd.HDFStore(path, mode="r") as store:
                if TABLE_KEY in store:
                    self.columns = list(store.select(TABLE_KEY, stop=0).columns)
                    data_columns = store.get_storer(TABLE_KEY).data_columns
                    self.widths_fixed = {"status", "error"} <= set(data_columns)

    def finished(self) -> set[str]:
        """Config hashes with an ``ok`` row (resume skips them)."""
        if self.columns is None:
            return set()
        done = pd.read_hdf(self.path, TABLE_KEY, columns=["config_sha256", "status"])
        return set(done.loc[done["status"] == "ok", "config_sha256"])

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)

    def flush(self) -> None:
        """Append the buffered rows. Rows with a column the table lacks (the first rows, or
        the first run that succeeded after failed rows without metrics), or a table whose
        text widths were set by its first rows (written before the widths were fixed),
        rewrite the table with the union of the columns, to a temporary file renamed over
        the old one."""
        if not self.rows:
            return
        frame = pd.DataFrame(self.rows)
        self.rows = []
        known = self.columns is not None and set(frame.columns) <= set(self.columns)
        if known and self.widths_fixed:
            self._write(frame.reindex(columns=self.columns), self.path, "a")
            return
        old = [] if self.columns is None else [pd.read_hdf(self.path, TABLE_KEY)]
        seen = set(frame.columns).union(*(set(o.columns) for o in old))
        fixed = [c for c in (*self.grid_keys, *FIXED_COLUMNS) if c in seen]
        self.columns = fixed + sorted(seen - set(fixed))
        whole = pd.concat([*old, frame], ignore_index=True).reindex(columns=self.columns)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        self._write(whole, tmp, "w")
        os.replace(tmp, self.path)
        self.widths_fixed = True

    @staticmethod
    def _write(frame: pd.DataFrame, path: Path, mode: str) -> None:
        """Text columns (object or pandas string dtype) get a fixed width: 64 characters, the
        error ``ERROR_CHARS``; without it the first rows written would fix each width (a
        later "failed" would not fit a status column created by "ok" rows)."""
        text = [c for c in frame if frame[c].dtype == object or is_string_dtype(frame[c])]
        for col in text:
            frame[col] = frame[col].fillna("").astype(str)
        sizes = {c: ERROR_CHARS if c == "error" else 64 for c in text}
        path.parent.mkdir(parents=True, exist_ok=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NaturalNameWarning)  # dotted column names
            with pd.HDFStore(path, mode=mode) as store:
                store.append(TABLE_KEY, frame, format="table", min_itemsize=sizes, index=False)


def run_metrics_sweep(
    name: str,
    points: list[dict[str, Any]],
    table: Path,
    engine: Engine,
    progress: Progress | None,
    task: Callable[[str, dict[str, Any], dict[str, Any]], dict[str, Any]] = metric_row,
    flush_every: int = 50,
) -> tuple[int, int, int]:
    """One row per point appended to ``table``; points with an ``ok`` row are not rerun.

    A run that raises, or whose worker died, is a ``failed`` row (rerun by the next call).
    Returns (rows written, rows kept, failed rows written).
    """
    experiment(name)
    configs = [resolve_config(name, p) for p in points]
    writer = _TableWriter(table, sorted({k for p in points for k in p}))
    done = writer.finished()
    todo = [
        (p, c, sha)
        for p, c in zip(points, configs, strict=True)
        if (sha := config_sha256(c)) not in done
    ]
    bar = None if progress is None else progress.add_task(f"sweep {name}", total=len(todo))
    failed = 0

    def collect(i: int, future: Future) -> None:
        nonlocal failed
        try:
            row = future.result()
        except Exception as exc:  # the worker died (KilledWorker) or the task was lost
            point, _, sha = todo[i]
            msg = f"{type(exc).__name__}: {exc}"[:ERROR_CHARS]
            row = {**point, "config_sha256": sha, "status": "failed", "error": msg, "wall_s": 0.0}
        failed += row["status"] != "ok"
        writer.add(row)
        if len(writer.rows) >= flush_every:
            writer.flush()
        if progress is not None and bar is not None:
            progress.advance(bar)

    try:
        engine.map(task, [(name, p, c) for p, c, _ in todo], collect)
    finally:
        writer.flush()
    return len(todo), len(points) - len(todo), failed

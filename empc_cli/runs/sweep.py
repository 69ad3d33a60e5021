"""Parameter sweeps: many independent runs over a grid, in parallel on local cores.

Each grid point is a dict of dotted-key overrides; its trace goes to
``results/traces/<experiment>/sweep/<case>.h5`` and is skipped when it already exists with
the same config hash (an interrupted sweep resumes). Runs are independent processes from
the standard library's ``ProcessPoolExecutor``.
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from rich.progress import Progress

from empc_cli.config import load_spec, spec_path
from empc_cli.errors import EmpcError
from empc_cli.runs import Outcome, execute, experiment, resolve_config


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


def sweep_path(results: Path, name: str, case: str) -> Path:
    return results / "traces" / name / "sweep" / f"{case}.h5"


def grid(axes: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Cartesian product of dotted-key value lists."""
    keys = list(axes)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*axes.values())]


def _run_point(name: str, overrides: dict[str, Any], results: Path) -> Outcome:
    exp = experiment(name)
    config = resolve_config(name, overrides)
    return execute(exp, config, sweep_path(results, name, exp.case_of(config)))


def run_sweep(
    name: str,
    points: list[dict[str, Any]],
    results: Path,
    workers: int | None,
    progress: Progress | None,
) -> list[Outcome]:
    """Run every grid point (``workers`` processes, default: all cores); one progress bar."""
    experiment(name)  # unknown names fail before any process starts
    for point in points:  # and so do malformed overrides
        resolve_config(name, point)
    task = None if progress is None else progress.add_task(f"sweep {name}", total=len(points))
    outcomes: list[Outcome] = []
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count()) as pool:
        futures = [pool.submit(_run_point, name, p, results) for p in points]
        for future in as_completed(futures):
            outcomes.append(future.result())
            if progress is not None and task is not None:
                progress.advance(task)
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

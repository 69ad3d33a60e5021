"""Where `empc all` spends its time: python benchmarks/bench_build.py [--seeds N] [--results DIR]

Runs the real ``empc all`` command (same code path as ``make all-figures``) in a scratch
results folder (default build/bench-build, emptied first unless ``--keep``) with timers
wrapped around its phases, and prints:

- the wall time of each phase (runs, sweeps, claim evaluation, figures, tables, ledger,
  report); the claim evaluation and the tables run in a thread while the workers draw the
  figures, so "figures" includes them and the phases add up to more than the wall time;
- per experiment and case family (the seed dropped from the case): runs, total and median
  seconds of one run (measured inside the worker: the run and its trace write), and the
  metrics-only sweep rows (their ``wall_s``);
- the slowest figures (drawing and saving).

A second call with ``--keep`` measures the nothing-to-run path (every trace kept).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

PHASES: dict[str, float] = defaultdict(float)
RUNS: list[tuple[Path, float]] = []
FIGURES: dict[str, float] = defaultdict(float)
STREAMS: list[dict[Path, Any]] = []  # the outcomes of each run stream (empc all)


def timed(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            PHASES[name] += time.perf_counter() - start

    return wrapper


def instrument() -> None:
    import empc_cli.cli as cli
    import empc_cli.core.engine as engine
    import empc_cli.core.sweep as sweep
    import empc_cli.report.catalogue as report
    import empc_cli.report.documents as documents
    import empc_cli.report.ledger as ledger

    original_run_jobs = engine.run_jobs

    def run_jobs(*args: Any, **kwargs: Any) -> Any:
        outcomes = original_run_jobs(*args, **kwargs)
        RUNS.extend((o.path, o.seconds) for o in outcomes.values() if not o.skipped)
        return outcomes

    engine.run_jobs = run_jobs
    original_job_tasks = engine.job_tasks

    def job_tasks(*args: Any, **kwargs: Any) -> Any:  # empc all's runs: one engine stream
        outcomes, tasks = original_job_tasks(*args, **kwargs)
        STREAMS.append(outcomes)  # filled in place as the stream's tasks finish
        return outcomes, tasks

    engine.job_tasks = job_tasks
    ledger.run_jobs = timed("claims: trace check / runs", run_jobs)
    sweep.run_jobs = run_jobs
    sweep.run_metrics_sweep = timed("sweeps (metrics-only tables)", sweep.run_metrics_sweep)
    ledger.evaluate_claims = timed("claims: evaluate (incl. check)", ledger.evaluate_claims)
    original_run_everything = cli._run_everything
    cli._run_everything = timed("runs + sweeps", original_run_everything)
    ledger.write_claims = timed("ledger claims.json", ledger.write_claims)
    cli._robustness = timed("robustness labels", cli._robustness)
    report.write_tables = timed("tables", report.write_tables)
    documents.write_documents = timed("REPORT.md + index.html", documents.write_documents)
    report.draw_figures = timed("figures", report.draw_figures)

    original_specs = report.figure_specs

    def figure_specs() -> dict[str, Any]:
        specs = original_specs()
        return {k: replace(s, draw=_timed_draw(k, s.draw)) for k, s in specs.items()}

    report.figure_specs = figure_specs
    original_save = report.style.save

    def save(figure: Any, folder: Path, fig_id: str) -> Any:
        start = time.perf_counter()
        try:
            return original_save(figure, folder, fig_id)
        finally:
            FIGURES[fig_id] += time.perf_counter() - start

    report.style.save = save


def _timed_draw(fig_id: str, draw: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return draw(*args, **kwargs)
        finally:
            FIGURES[fig_id] += time.perf_counter() - start

    return wrapper


def family(path: Path) -> str:
    """experiment/case without the seed: traces/pbr/seeds/continuous-ekf-seed3.h5 ->
    pbr/continuous-ekf (seeds)."""
    parts = path.parts
    exp = parts[parts.index("traces") + 1]
    stem = re.sub(r"-seed\d+$", "", path.stem)
    kind = path.parent.name if path.parent.name in ("seeds", "sweep") else "figure"
    return f"{exp}/{stem} ({kind})"


def sweep_rows(results: Path) -> list[tuple[str, int, float, float]]:
    from empc_cli.core.sweep import read_table

    rows = []
    for table in sorted((results / "sweeps").glob("*.h5")):  # a file or a table folder
        frame = read_table(table)
        key = next((k for k in ("mpc.controller", "estimator.filter") if k in frame), None)
        groups = frame.groupby(key)["wall_s"] if key else [("all", frame["wall_s"])]
        for value, walls in groups:
            rows.append((f"{table.stem} {value}", len(walls), walls.sum(), walls.median()))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--results", type=Path, default=Path("build/bench-build"))
    parser.add_argument("--keep", action="store_true", help="keep the folder (resume path)")
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    if not args.keep:
        shutil.rmtree(args.results, ignore_errors=True)
    args.results.mkdir(parents=True, exist_ok=True)
    instrument()
    import empc_cli.cli as cli

    argv = ["all", "--seeds", str(args.seeds), "--results", str(args.results), "--quiet"]
    if args.workers is not None:
        argv += ["--workers", str(args.workers)]
    start = time.perf_counter()
    try:
        cli.app(argv, standalone_mode=False)
    except SystemExit:
        pass
    total = time.perf_counter() - start
    print(f"\nempc all --seeds {args.seeds}: {total:.1f} s wall\n\nphase | s")
    for name, seconds in PHASES.items():
        print(f"{name} | {seconds:.1f}")
    per: dict[str, list[float]] = defaultdict(list)
    streamed = [(o.path, o.seconds) for outs in STREAMS for o in outs.values() if not o.skipped]
    for path, seconds in [*RUNS, *streamed]:
        per[family(path)].append(seconds)
    runs_total = sum(sum(v) for v in per.values())
    n_runs = len(RUNS) + len(streamed)
    print(f"\ntraces run: {n_runs}, {runs_total:.1f} s of run time (summed over workers)")
    print("\nexperiment/case | runs | total s | median s")
    for name, secs in sorted(per.items(), key=lambda kv: -sum(kv[1])):
        print(f"{name} | {len(secs)} | {sum(secs):.1f} | {statistics.median(secs):.2f}")
    print("\nsweep table rows | rows | total s | median s")
    for name, n, tot, med in sweep_rows(args.results):
        print(f"{name} | {n} | {tot:.1f} | {med:.2f}")
    print(
        f"\nfigures drawn in this process: {len(FIGURES)}, {sum(FIGURES.values()):.1f} s "
        "(figures drawn by the workers are not timed here; --workers 0 draws them here); slowest:"
    )
    for fig_id, seconds in sorted(FIGURES.items(), key=lambda kv: -kv[1])[:12]:
        print(f"{fig_id} | {seconds:.2f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()

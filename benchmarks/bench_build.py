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

``--old DIR --rounds N``: the same command in child processes, alternately with the source
tree DIR first on PYTHONPATH (e.g. a worktree of the tag before-s9) and with this tree
(old, new, old, new, ...), each in its own results folder (``<results>-old``,
``<results>-new``; emptied before every round unless ``--keep``), then the median wall time
of every phase and the total per side and their old/new ratio. With ``--keep`` a first
round per side (round 0) is not counted: it fills an empty folder, and in a kept one it
redraws the figures whose drawing code differs between the trees (their cache key).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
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
    for module, name, phase in (
        (sweep, "run_metrics_sweep", "sweeps (metrics-only tables)"),
        (ledger, "evaluate_claims", "claims: evaluate (incl. check)"),
        (cli, "_run_everything", "runs + sweeps"),
        (ledger, "write_claims", "ledger claims.json"),
        (cli, "_robustness", "robustness labels"),
        (report, "write_tables", "tables"),
        (documents, "write_documents", "REPORT.md + index.html"),
        (report, "draw_figures", "figures"),
    ):  # a name the measured tree lacks (an older or newer one) is not timed
        if hasattr(module, name):
            setattr(module, name, timed(phase, getattr(module, name)))

    original_specs = report.figure_specs

    def figure_specs() -> dict[str, Any]:
        specs = original_specs()
        return {k: replace(s, draw=_timed_draw(k, s.draw)) for k, s in specs.items()}

    report.figure_specs = figure_specs
    original_save = report.style.save

    def save(figure: Any, folder: Path, fig_id: str, *look: Any) -> Any:
        start = time.perf_counter()
        try:
            return original_save(figure, folder, fig_id, *look)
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


def compare(args: argparse.Namespace) -> None:
    """Interleaved rounds of this script in child processes, old tree and this one."""
    here = Path(__file__).resolve().parents[1]
    trees = {"old": Path(args.old).resolve(), "new": here}
    walls: dict[str, dict[str, list[float]]] = {side: defaultdict(list) for side in trees}
    warmup = 1 if args.keep else 0  # a kept folder's figures: redrawn once by changed code
    for round_ in range(-warmup, args.rounds):
        for side, tree in trees.items():
            cmd = [sys.executable, __file__, "--seeds", str(args.seeds)]
            cmd += ["--results", f"{args.results}-{side}"]
            cmd += ["--keep"] if args.keep else []
            cmd += ["--workers", str(args.workers)] if args.workers is not None else []
            env = {**os.environ, "PYTHONPATH": str(tree)}
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
            if out.returncode != 0 or "s wall" not in out.stdout:
                sys.exit(
                    f"{side} round {round_ + 1} failed:\n{out.stdout[-2000:]}{out.stderr[-2000:]}"
                )
            found = parse(out.stdout)
            print(
                f"round {round_ + 1} {side} ({tree}): {found['total (empc all)']:.1f} s", flush=True
            )
            if round_ < 0:
                continue  # the warm-up round (--keep), not counted
            for name, seconds in found.items():
                walls[side][name].append(seconds)
    print(
        f"\nmedians over {args.rounds} rounds, seeds {args.seeds}{' (--keep)' if args.keep else ''}"
    )
    print("phase | old s | new s | old/new")
    for name in walls["new"]:
        old = statistics.median(walls["old"][name]) if walls["old"][name] else float("nan")
        new = statistics.median(walls["new"][name])
        ratio = old / new if new > 0 else float("nan")
        print(f"{name} | {old:.1f} | {new:.1f} | {ratio:.2f}")


def parse(stdout: str) -> dict[str, float]:
    """The total and the phase table of one run's output."""
    found = {}
    total = re.search(r"^empc all --seeds \d+: ([\d.]+) s wall", stdout, re.M)
    if total:
        found["total (empc all)"] = float(total.group(1))
    table = stdout.split("phase | s\n", 1)[-1].split("\n\n", 1)[0]
    for line in table.splitlines():
        name, sep, seconds = line.rpartition(" | ")
        if sep:
            found[name] = float(seconds)
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--results", type=Path, default=Path("build/bench-build"))
    parser.add_argument("--keep", action="store_true", help="keep the folder (resume path)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--old", type=Path, help="compare with this source tree")
    parser.add_argument("--rounds", type=int, default=3, help="rounds per side with --old")
    args = parser.parse_args()
    if args.old is not None:
        compare(args)
        return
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

"""In-process against 1 and 2 Dask workers, whole commands in fresh processes:
python benchmarks/bench_sweep.py [--old DIR] [--rounds N] [--command sweep96|sweep32|check50]
    [--engines 0,1,2]

Each round runs the command once per engine (``--workers 0``: in this process; ``--workers
1`` and ``--workers 2``: a new LocalCluster) in a fresh process on an empty results folder,
for the current tree and, with ``--old DIR``, for that source tree first on PYTHONPATH
(e.g. the before-s9 worktree), interleaved: old, new, old, new ... per engine. Prints the
median wall time of each (tree, engine) and its CPU time (all its processes: on a shared
machine CPU / 2 bounds what 2 idle cores could do), the speed-up of 2 workers over
in-process per tree (the issue-30 target: >= 1.8x on 2 idle cores) and the old/new ratio
per engine.

Commands (the issue measured the first two with 16 offsets x 2 and x 6 seeds):

- ``sweep96``: ``empc sweep auv --controllers C7 --offsets 10:160:10 --seeds 6
  --metrics-only`` (16 offsets x 6 seeds = 96 rows);
- ``sweep32``: the same with ``--seeds 2`` (32 rows);
- ``check50``: ``empc check --seeds 50`` (every claim's runs, then the claims).

The parallel efficiency of the engine's cost model (``PARALLEL_EFFICIENCY``) is printed for
the new tree: in-process / (2 x (2-worker time - CLUSTER_START_S)).

``--pair``: no Dask at all: per round the command in this process (``--workers 0``) alone,
then two copies of it at once (each on its own results folder), for the current tree. On 2
cores the pair's wall time over one alone is what a second busy core costs each process
(shared caches, memory, clock): 2 x alone / pair bounds what any 2 workers can reach.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
COMMANDS = {
    "sweep96": "sweep auv --controllers C7 --offsets 10:160:10 --seeds 6 --metrics-only",
    "sweep32": "sweep auv --controllers C7 --offsets 10:160:10 --seeds 2 --metrics-only",
    "check50": "check --seeds 50",
}


def timed(tree: Path, command: str, workers: int) -> tuple[float, float]:
    """Wall seconds of ``empc COMMAND --workers N`` from ``tree`` on an empty results folder,
    and the CPU seconds of its processes (those it waited for: a local cluster of the current
    tree is reaped by its launcher; an old tree's workers may be missing)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as results:
        args = [sys.executable, "-m", "empc_cli", *command.split()]
        args += ["--workers", str(workers), "--results", results, "--quiet"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        out = subprocess.run(args, env=env, cwd=results, capture_output=True, text=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    if out.returncode not in (0, 1):  # check exits 1 on a FAIL: still a full measurement
        raise SystemExit(f"{tree}: {' '.join(args)}\n{out.stderr}")
    return wall, cpu


def pair(command: str, rounds: int) -> None:
    """``--pair``: the command alone and two copies at once, in this tree (docstring)."""
    env = {**os.environ, "PYTHONPATH": str(HERE)}
    alone: list[float] = []
    pairs: list[float] = []
    for r in range(rounds):
        alone.append(timed(HERE, command, 0)[0])
        with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
            start = time.perf_counter()
            procs = [
                subprocess.Popen(
                    [sys.executable, "-m", "empc_cli", *command.split(), "--workers", "0"]
                    + ["--results", folder, "--quiet"],
                    env=env,
                    cwd=folder,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                for folder in (a, b)
            ]
            codes = [p.wait() for p in procs]
            pairs.append(time.perf_counter() - start)
        if any(c not in (0, 1) for c in codes):
            raise SystemExit(f"a copy of empc {command} failed: exit codes {codes}")
        print(f"round {r + 1}: alone {alone[-1]:.1f} s, two at once {pairs[-1]:.1f} s", flush=True)
    one, two = statistics.median(alone), statistics.median(pairs)
    print(f"median: alone {one:.1f} s, two at once {two:.1f} s (each {two / one:.2f}x slower)")
    print(f"bound for 2 workers on these cores: {2 * one / two:.2f}x in-process")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, help="a source tree to compare (first on PYTHONPATH)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--command", choices=COMMANDS, default="sweep96")
    parser.add_argument("--engines", default="0,1,2", help="--workers values, e.g. 0,2")
    parser.add_argument("--pair", action="store_true", help="alone vs two copies at once")
    opts = parser.parse_args()
    if opts.pair:
        pair(COMMANDS[opts.command], opts.rounds)
        return
    engines = tuple(int(w) for w in opts.engines.split(","))
    command = COMMANDS[opts.command]
    trees = {"new": HERE, **({"old": opts.old.resolve()} if opts.old else {})}
    order = [t for t in ("old", "new") if t in trees]
    times: dict[tuple[str, int], list[float]] = {(t, w): [] for t in order for w in engines}
    cpus: dict[tuple[str, int], list[float]] = {(t, w): [] for t in order for w in engines}
    print(f"empc {command}; cores {os.cpu_count()}; {opts.rounds} rounds, order {order}")
    for r in range(opts.rounds):
        for workers in engines:
            for tree in order:
                wall, cpu = timed(trees[tree], command, workers)
                times[(tree, workers)].append(wall)
                cpus[(tree, workers)].append(cpu)
                print(
                    f"round {r + 1} {tree:>3} --workers {workers}: {wall:6.1f} s "
                    f"(CPU {cpu:6.1f} s, load {os.getloadavg()[0]:.1f})",
                    flush=True,
                )
    print(f"\n{'tree':<5}{'engine':<14}{'median s':>9}{'CPU s':>7}{'runs s':>20}")
    for (tree, workers), walls in times.items():
        label = "in-process" if workers == 0 else f"{workers} worker(s)"
        runs = " ".join(f"{w:.1f}" for w in walls)
        cpu = statistics.median(cpus[(tree, workers)])
        print(f"{tree:<5}{label:<14}{statistics.median(walls):>9.1f}{cpu:>7.1f}{runs:>20}")
    median = {k: statistics.median(v) for k, v in times.items()}
    for tree in order if {0, 2} <= set(engines) else ():
        print(f"{tree}: 2 workers {median[(tree, 0)] / median[(tree, 2)]:.2f}x in-process")
    if "old" in trees:
        for workers in engines:
            ratio = median[("old", workers)] / median[("new", workers)]
            print(f"--workers {workers}: old/new {ratio:.2f}x")
    if not {0, 2} <= set(engines):
        return
    from empc_cli.core.engine import CLUSTER_START_S

    spread = 2 * (median[("new", 2)] - CLUSTER_START_S)
    print(f"parallel efficiency (new, 2 workers): {median[('new', 0)] / spread:.2f}")


if __name__ == "__main__":
    main()

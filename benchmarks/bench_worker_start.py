"""How fast a local 2-worker cluster is up with warm workers, by start method:
python benchmarks/bench_worker_start.py [--old DIR] [--rounds N] [--study auv]

Each round, in a fresh process per (tree, method): a new Engine of 2 workers starts, its
workers import the study and run one empty task each; printed: seconds until then, and to
close. The current tree's local cluster runs in processes of its own (method ``launcher``,
empc_cli/core/local_cluster.py); a tree with the engine's WORKER_START_METHOD (a LocalCluster
on the client's event loop, as the issue-30 first round) also runs with ``spawn`` and
``forkserver``; ``--old DIR`` adds that tree (first on PYTHONPATH) with its own engine,
interleaved with the current one.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

PROBE = """
import sys, time
start = time.perf_counter()
from empc_cli.core import engine
if hasattr(engine, "WORKER_START_METHOD") and sys.argv[1] in ("spawn", "forkserver"):
    engine.WORKER_START_METHOD = sys.argv[1]
from empc_cli.core.runner import experiment
experiment(sys.argv[2])
with engine.Engine(workers=2) as e:
    e.start([sys.argv[2]]) if hasattr(e, "_start_in_background") else e.client  # no overlap
    e.run([engine.Task(int, (i,), lambda f: f.result(), 0.6, sys.argv[2]) for i in range(2)])
    up = time.perf_counter() - start
    t = time.perf_counter()
print(up, time.perf_counter() - t)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, help="a source tree to compare (first on PYTHONPATH)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--study", default="auv")
    opts = parser.parse_args()
    runs = [("new", HERE, "launcher")]
    if opts.old:
        runs.insert(0, ("old", opts.old.resolve(), "default"))
    times: dict[tuple[str, str], list[tuple[float, float]]] = {(t, m): [] for t, _, m in runs}
    for r in range(opts.rounds):
        for tree, path, method in runs:
            env = {**os.environ, "PYTHONPATH": str(path)}
            out = subprocess.run(
                [sys.executable, "-c", PROBE, method, opts.study],
                env=env, capture_output=True, text=True, check=True,
            )  # fmt: skip
            up, close = map(float, out.stdout.split()[-2:])
            times[(tree, method)].append((up, close))
            print(f"round {r + 1} {tree} {method:>10}: up+warm {up:5.2f} s, close {close:5.2f} s")
    print(f"\n{'tree':<5}{'method':<12}{'up+warm median s':>17}{'close median s':>15}")
    for (tree, method), values in times.items():
        up = statistics.median(v[0] for v in values)
        close = statistics.median(v[1] for v in values)
        print(f"{tree:<5}{method:<12}{up:>17.2f}{close:>15.2f}")


if __name__ == "__main__":
    main()

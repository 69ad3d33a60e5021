"""How much work this process does while its local cluster starts (the engine's overlap):
python benchmarks/bench_overlap.py [--rounds N] [--workers 2]

Each round, in a fresh process: an Engine of N workers runs 400 CPU-bound tasks of ~0.1 s
each (a numpy loop, timed alone first); printed: seconds until the cluster was up and warm
(the first task on a worker), tasks done in this process by then, and their share of that
time (OVERLAP_SHARE of empc_cli.core.engine: the client's speed while the cluster starts,
against its speed alone), with the whole wall time.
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
import os, statistics, sys, time
import numpy as np
from empc_cli.core.engine import Engine, Task

def burn(n, client_pid):
    start = time.perf_counter()
    x = np.ones(8)
    for _ in range(n):
        x = np.sin(x) + 1.0
    return os.getpid(), start, time.perf_counter() - start

def main():
    n = 1000
    while burn(n, 0)[2] < 0.1:
        n *= 2
    alone = statistics.median(burn(n, 0)[2] for _ in range(3))
    here, got = os.getpid(), []
    tasks = [Task(burn, (n, here), lambda f: got.append(f.result()), alone) for _ in range(400)]
    start = time.perf_counter()
    with Engine(int(sys.argv[1])) as engine:
        engine.run(tasks)
    wall = time.perf_counter() - start
    first_there = min(t for pid, t, _ in got if pid != here) - start
    done_here = sum(1 for pid, _, _ in got if pid == here)
    print(first_there, done_here, done_here * alone / first_there, wall, alone)

if __name__ == "__main__":
    main()
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    opts = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": str(HERE), "OPENBLAS_NUM_THREADS": "1"}
    shares = []
    for r in range(opts.rounds):
        out = subprocess.run(
            [sys.executable, "-c", PROBE, str(opts.workers)],
            env=env, capture_output=True, text=True, check=True, cwd=HERE,
        )  # fmt: skip
        up, here, share, wall, alone = map(float, out.stdout.split()[-5:])
        shares.append(share)
        print(
            f"round {r + 1}: task {alone:.3f} s alone; cluster up+warm after {up:.2f} s, "
            f"{here:.0f} tasks here by then (share {share:.2f}); wall {wall:.1f} s"
        )
    print(f"median share of this process while the cluster starts: {statistics.median(shares):.2f}")


if __name__ == "__main__":
    main()

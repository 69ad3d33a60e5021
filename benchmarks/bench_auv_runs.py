"""Per-step wall time of whole AUV closed loops C1-C6 (run, EKF, controller, cond(H), trace).

    python benchmarks/bench_auv_runs.py [--rounds R] [--seeds S] [--against CHECKOUT]

One worker process per checkout (started in the temporary directory with only that checkout
on ``PYTHONPATH``, one warm-up loop each) runs ``empc_cli.run("auv", case, seed=s)`` on
request: C1/C2 from 50 m, C3-C6 from 100 m (the claims' seed runs), s = 0..S-1, R rounds.
With ``--against`` (another checkout, its C kernels built in place: ``python setup.py
build_ext --inplace``) the two workers run each (case, seed) in turn, the order switching
every time, so both see the same load within a fraction of a second; printed per case: the
median of wall time / steps of each, and the median (and range) of the per-run ratios
other / this. docs/performance.md has the numbers.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CASES = ("C1-offset50", "C2-offset50", "C3-offset100", "C4-offset100", "C5-offset100")
CASES += ("C6-offset100",)

WORKER = """
import sys, time
import empc_cli
empc_cli.run("auv", "C4-offset100", seed=99)  # CasADi functions built, imports done
print("ready", flush=True)
for line in sys.stdin:
    case, seed = line.split()
    t0 = time.perf_counter()
    trace = empc_cli.run("auv", case, seed=int(seed))
    print((time.perf_counter() - t0) / trace.t.size * 1e6, flush=True)
"""


class Worker:
    """A process on one checkout that runs a case and answers its per-step time (us)."""

    def __init__(self, checkout: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-c", WORKER],
            cwd=tempfile.gettempdir(),
            env={**os.environ, "PYTHONPATH": str(checkout)},
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.process.stdout is not None and self.process.stdout.readline() == "ready\n"

    def run(self, case: str, seed: int) -> float:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(f"{case} {seed}\n")
        self.process.stdin.flush()
        return float(self.process.stdout.readline())

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        self.process.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--against", type=Path, help="another checkout, run in turn")
    args = parser.parse_args()
    this = Path(__file__).resolve().parents[1]
    workers = {"this": Worker(this)}
    if args.against:
        workers["other"] = Worker(args.against.resolve())
    times: dict[str, dict[str, list[float]]] = {name: {c: [] for c in CASES} for name in workers}
    turn = 0
    for _ in range(args.rounds):
        for case in CASES:
            for seed in range(args.seeds):
                order = list(workers) if turn % 2 == 0 else list(reversed(workers))
                turn += 1
                for name in order:
                    times[name][case].append(workers[name].run(case, seed))
    for worker in workers.values():
        worker.close()
    print(
        f"per-step wall time of whole runs, us: median over {args.rounds} rounds x seeds "
        f"0..{args.seeds - 1}" + (f"; other = {args.against}, run in turn" if args.against else "")
    )
    header = f"{'case':<14}{'this':>9}"
    if args.against:
        header += f"{'other':>9}{'other/this':>12}  range"
    print(header)
    for case in CASES:
        mine = times["this"][case]
        line = f"{case:<14}{statistics.median(mine):>9.1f}"
        if args.against:
            theirs = times["other"][case]
            ratios = [t / m for t, m in zip(theirs, mine, strict=True)]
            line += f"{statistics.median(theirs):>9.1f}{statistics.median(ratios):>12.2f}"
            line += f"  {min(ratios):.2f}-{max(ratios):.2f}"
        print(line)


if __name__ == "__main__":
    main()

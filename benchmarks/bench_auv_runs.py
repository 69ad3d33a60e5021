"""Per-step wall time of whole AUV closed loops C1-C6 (run, EKF, controller, cond(H), trace).

    python benchmarks/bench_auv_runs.py [--rounds R] [--seeds S] [--against CHECKOUT]

Each round is a fresh process that runs one warm-up loop, then ``empc_cli.run("auv", case,
seed=s)`` for s = 0..S-1 of each case (C1/C2 from 50 m, C3-C6 from 100 m: the claims' seed
runs) and reports the median over the seeds of wall time / steps. Printed: the median over
the rounds per case. With ``--against`` the rounds alternate between this checkout and
CHECKOUT (its C kernels built in place: ``python setup.py build_ext --inplace``), the order
switching every round, each process started in the temporary directory with only that
checkout on ``PYTHONPATH``; printed beside: the median of the per-round ratios
other / this and their range. docs/performance.md has the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CASES = ("C1-offset50", "C2-offset50", "C3-offset100", "C4-offset100", "C5-offset100")
CASES += ("C6-offset100",)

WORKER = """
import json, sys, time
import empc_cli
empc_cli.run("auv", "C4-offset100", seed=99)  # CasADi functions built, imports done
out = {}
for case in sys.argv[2:]:
    per_step = []
    for seed in range(int(sys.argv[1])):
        t0 = time.perf_counter()
        trace = empc_cli.run("auv", case, seed=seed)
        per_step.append((time.perf_counter() - t0) / trace.t.size)
    out[case] = sorted(per_step)[len(per_step) // 2] * 1e6
print(json.dumps(out))
"""


def one_round(checkout: Path, seeds: int) -> dict[str, float]:
    """Per-step medians (us) of one fresh process on ``checkout``."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    done = subprocess.run(
        [sys.executable, "-c", WORKER, str(seeds), *CASES],
        cwd=tempfile.gettempdir(),
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--against", type=Path, help="another checkout, run alternately")
    args = parser.parse_args()
    this = Path(__file__).resolve().parents[1]
    trees = {"this": this} | ({"other": args.against.resolve()} if args.against else {})
    rounds: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    for r in range(args.rounds):
        order = list(trees) if r % 2 == 0 else list(reversed(trees))
        for name in order:
            rounds[name].append(one_round(trees[name], args.seeds))
    print(
        f"per-step wall time of whole runs, us: median over {args.rounds} rounds of the median "
        f"over seeds 0..{args.seeds - 1}" + (f"; other = {trees['other']}" if args.against else "")
    )
    header = f"{'case':<14}{'this':>9}"
    if args.against:
        header += f"{'other':>9}{'other/this':>12}  range"
    print(header)
    for case in CASES:
        mine = [r[case] for r in rounds["this"]]
        line = f"{case:<14}{statistics.median(mine):>9.1f}"
        if args.against:
            theirs = [r[case] for r in rounds["other"]]
            ratios = [t / m for t, m in zip(theirs, mine, strict=True)]
            line += f"{statistics.median(theirs):>9.1f}{statistics.median(ratios):>12.2f}"
            line += f"  {min(ratios):.2f}-{max(ratios):.2f}"
        print(line)


if __name__ == "__main__":
    main()

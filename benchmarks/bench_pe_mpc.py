"""Run time of the chapter 4 PE-MPC runs: python benchmarks/bench_pe_mpc.py [--old DIR] [--rounds N]

Without ``--old``: after one warm-up run of every registered ``pe-mpc`` case, each case is run
three times with ``empc_cli.api.run("pe-mpc", case, seed=SEED)`` and the fastest wall and
process time is printed (one JSON line per process with ``--json``).

``--old DIR``: the same measurement in alternating processes, DIR (an older checkout, e.g.
``git worktree add --detach ../empc-before main``) then this checkout, ``--rounds`` times
(default 5), each started from a temporary folder outside both checkouts with the checkout
on ``PYTHONPATH`` (``python -m`` and a script's folder would otherwise put the current
checkout first on ``sys.path``). Prints per case the median times and the median of the
per-round ratios old / new, and the fastest process time over the rounds of each (the least
disturbed on a shared machine) with its ratio; then the median of each ratio over the cases.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPEAT = 3  # each case timed REPEAT times per process, the fastest kept (least disturbed)


def measure(seed: int) -> dict[str, object]:
    """Fastest (wall, process) seconds of one run of every registered pe-mpc case."""
    import empc_cli
    import empc_cli.api as api
    from empc_cli.core.runner import EXPERIMENTS

    cases = EXPERIMENTS["pe-mpc"].cases  # the registry's: in an old checkout too

    for case in cases:
        api.run("pe-mpc", case, seed=seed)  # warm-up: imports, caches, first calls
    out: dict[str, object] = {"src": str(Path(empc_cli.__file__).parents[1])}
    for case in cases:
        best = (float("inf"), float("inf"))
        for _ in range(REPEAT):
            w0, p0 = time.perf_counter(), time.process_time()
            api.run("pe-mpc", case, seed=seed)
            best = (min(best[0], time.perf_counter() - w0), min(best[1], time.process_time() - p0))
        out[case] = best
    return out


def compare(old: Path, rounds: int, seed: int) -> None:
    """Alternating processes old / this checkout; the table of medians and ratios."""
    new = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as outside:
        for _ in range(rounds):
            for tag, root in (("old", old.resolve()), ("new", new)):
                env = {**os.environ, "PYTHONPATH": str(root)}
                cmd = [sys.executable, str(Path(__file__).resolve()), "--json", "--seed", str(seed)]
                line = subprocess.run(
                    cmd, cwd=outside, env=env, check=True, capture_output=True, text=True
                ).stdout.strip()
                result = json.loads(line.splitlines()[-1])
                if Path(result.pop("src")) != root:
                    raise SystemExit(f"{tag}: imported empc from elsewhere than {root}")
                runs[tag].append(result)
    print(f"seed {seed}, {rounds} rounds; ms = median of the fastest of {REPEAT} per round")
    print("wall: median over the rounds; cpu: process time, median and fastest over the rounds")
    head = ("old ms", "new ms", "x", "cpu old->new", "x", "fastest", "x")
    print(f"{'case':20s} {head[0]:>7s} {head[1]:>7s} {head[2]:>5s} {head[3]:>13s} {head[4]:>5s}"
          f" {head[5]:>13s} {head[6]:>5s}")  # fmt: skip
    ratios: list[tuple[float, float, float]] = []
    for case in runs["old"][0]:
        o = [r[case] for r in runs["old"]]
        n = [r[case] for r in runs["new"]]
        rw = statistics.median(a[0] / b[0] for a, b in zip(o, n, strict=True))
        rc = statistics.median(a[1] / b[1] for a, b in zip(o, n, strict=True))
        fast = [1e3 * min(x[1] for x in v) for v in (o, n)]  # least disturbed round
        ratios.append((rw, rc, fast[0] / fast[1]))
        med = [1e3 * statistics.median(x[i] for x in v) for v in (o, n) for i in (0, 1)]
        cpu, best = f"{med[1]:.1f}->{med[3]:.1f}", f"{fast[0]:.1f}->{fast[1]:.1f}"
        print(f"{case:20s} {med[0]:7.1f} {med[2]:7.1f} {rw:5.2f} {cpu:>13s} {rc:5.2f}"
              f" {best:>13s} {fast[0] / fast[1]:5.2f}")  # fmt: skip
    wall, cpu, best = (statistics.median(r[i] for r in ratios) for i in range(3))
    print(f"median over the cases: wall {wall:.2f}x, process time {cpu:.2f}x, fastest {best:.2f}x")


def main() -> None:
    args = sys.argv[1:]

    def option(name: str, default: str | None) -> str | None:
        return args[args.index(name) + 1] if name in args else default

    seed = int(option("--seed", "2"))
    old = option("--old", None)
    if old is not None:
        compare(Path(old), int(option("--rounds", "5")), seed)
        return
    result = measure(seed)
    if "--json" in args:
        print(json.dumps(result))
        return
    print(f"empc from {result.pop('src')}, seed {seed}; fastest of {REPEAT}")
    for case, (wall, cpu) in result.items():
        print(f"{case:20s} wall {1e3 * wall:7.1f} ms   process {1e3 * cpu:7.1f} ms")


if __name__ == "__main__":
    main()

"""Per-step process time of whole closed-loop runs: python benchmarks/bench_loop_overhead.py
[--old DIR] [--rounds N] [--seeds S]

Measures what the loop (``core/loop.py``), the QP wrapper (``control/qp.py``) and the
filter wrappers add to every step (issue 13, target 6): for each run of ``RUNS``, after one
warm-up run, ``empc_cli.api.run(experiment, case, seed=s)`` for seeds 0..S-1 (default 3),
timed with ``time.process_time``; prints the median per step in us (one JSON line with
``--json``).

``--old DIR``: the same in alternating processes, DIR (an older checkout with its C kernels
built in place, e.g. ``git worktree add --detach ../empc-before main`` and ``python setup.py
build_ext --inplace`` there) then this checkout, ``--rounds`` times (default 5), each
started from a temporary folder outside both checkouts with the checkout on ``PYTHONPATH``
(``python -m`` would put the current folder first on ``sys.path``). Prints per run the
median over the rounds of each version, the median of the per-round ratios old / new, and
the fastest round of each (the least disturbed on a shared machine) with its ratio.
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

RUNS = (
    ("pbr", "continuous-ekf"),
    ("pbr", "continuous-ukf"),
    ("pe-mpc", "ss-kalman"),
    ("pe-mpc", "fir-base"),
    ("auv", "C4-offset100"),
    ("unobservable", "ekf"),
)


def measure(seeds: int) -> dict[str, object]:
    """Median process time per step (us) over seeds 0..seeds-1 of every run of RUNS."""
    import empc_cli
    import empc_cli.api as api

    out: dict[str, object] = {"src": str(Path(empc_cli.__file__).parents[1])}
    for experiment, case in RUNS:
        api.run(experiment, case, seed=99)  # warm-up: imports, compiled functions, caches
        per_step = []
        for seed in range(seeds):
            t0 = time.process_time()
            trace = api.run(experiment, case, seed=seed)
            per_step.append((time.process_time() - t0) / trace.steps * 1e6)
        out[f"{experiment} {case}"] = statistics.median(per_step)
    return out


def compare(old: Path, rounds: int, seeds: int) -> None:
    """Alternating processes old / this checkout; per run the medians and the ratio."""
    new = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as outside:
        for _ in range(rounds):
            for tag, root in (("old", old.resolve()), ("new", new)):
                env = {**os.environ, "PYTHONPATH": str(root)}
                cmd = [sys.executable, str(Path(__file__).resolve()), "--json"]
                line = subprocess.run(
                    [*cmd, "--seeds", str(seeds)],
                    cwd=outside, env=env, check=True, capture_output=True, text=True,
                ).stdout.strip()  # fmt: skip
                result = json.loads(line.splitlines()[-1])
                if Path(result.pop("src")) != root:
                    raise SystemExit(f"{tag}: imported empc from elsewhere than {root}")
                runs[tag].append(result)
    print(f"{rounds} rounds, seeds 0-{seeds - 1}; us = process time per step, median")
    print(f"{'run':24s} {'old us':>8s} {'new us':>8s} {'x':>5s} {'fastest':>13s} {'x':>5s}")
    for name in runs["old"][0]:
        o, n = ([r[name] for r in runs[tag]] for tag in ("old", "new"))
        ratio = statistics.median(a / b for a, b in zip(o, n, strict=True))
        fast = f"{min(o):.1f}->{min(n):.1f}"
        print(
            f"{name:24s} {statistics.median(o):8.1f} {statistics.median(n):8.1f} {ratio:5.2f}"
            f" {fast:>13s} {min(o) / min(n):5.2f}"
        )


def main() -> None:
    args = sys.argv[1:]

    def option(name: str, default: str | None) -> str | None:
        return args[args.index(name) + 1] if name in args else default

    seeds = int(option("--seeds", "3"))
    old = option("--old", None)
    if old is not None:
        compare(Path(old), int(option("--rounds", "5")), seeds)
        return
    result = measure(seeds)
    if "--json" in args:
        print(json.dumps(result))
        return
    print(f"empc from {result.pop('src')}, seeds 0-{seeds - 1}; process time per step")
    for name, us in result.items():
        print(f"{name:24s} {us:8.1f} us")


if __name__ == "__main__":
    main()

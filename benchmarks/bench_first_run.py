"""First and second AUV run of one process: python benchmarks/bench_first_run.py [--old DIR]
[--rounds N]

In a fresh process (the checkout first on ``PYTHONPATH``, its bytecode cached outside the
checkouts as in bench_startup.py), ``studies.auv.run.run`` of ``C4-offset100`` (the spec's
1,000 steps, no trace written) twice, each timed (wall): the first pays the once-per-process
work (the lazy imports of the run's modules, the compiled CasADi functions found and loaded,
``model_casadi.native_of``), the second only the run. Without ``--old``: this checkout,
``--rounds`` processes (default 10), the medians. With ``--old DIR``: DIR, then this
checkout, in every round (interleaved); the medians of each and of the per-round old/new
ratios. Both checkouts need their ``empc warm`` (the compiled functions in their cache).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_startup import NEW, check_source, environment

CODE = """
import json, time
from empc_cli.core.runner import resolve_config
from empc_cli.studies.auv import run
config = resolve_config("auv", {"mpc.controller": "C4", "run.offset_m": 100.0})
seconds = []
for _ in range(2):
    start = time.perf_counter()
    run.run(config, None)
    seconds.append(time.perf_counter() - start)
print(json.dumps(seconds))
"""


def first_and_second(root: Path, outside: Path) -> list[float]:
    """[first, second] run's wall seconds in one fresh process of checkout ``root``."""
    done = subprocess.run(
        [sys.executable, "-c", CODE],
        cwd=outside,
        env=environment(root, outside),
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise SystemExit(f"{root}: {done.stderr.strip()}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    args = sys.argv[1:]
    rounds = int(args[args.index("--rounds") + 1]) if "--rounds" in args else 10
    old = args[args.index("--old") + 1] if "--old" in args else None
    trees = {"new": NEW} if old is None else {"old": Path(old).resolve(), "new": NEW}
    times: dict[str, list[list[float]]] = {tag: [] for tag in trees}
    with tempfile.TemporaryDirectory() as folder:
        outside = Path(folder)
        for root in trees.values():
            check_source(root, outside)
            first_and_second(root, outside)  # warm-up, not timed: the bytecode cache filled
        for _ in range(rounds):
            for tag, root in trees.items():
                times[tag].append(first_and_second(root, outside))
    print(f"{rounds} rounds, fresh processes; " + ", ".join(f"{t}: {r}" for t, r in trees.items()))
    print("median wall seconds of the first and second C4 run from 100 m in one process")
    for tag in trees:
        first, second = (statistics.median(t[i] for t in times[tag]) for i in (0, 1))
        print(f"{tag:4s} first {first:.3f}  second {second:.3f}")
    if old is not None:
        for i, which in enumerate(("first", "second")):
            pairs = zip(times["old"], times["new"], strict=True)
            ratio = statistics.median(a[i] / b[i] for a, b in pairs)
            print(f"old/new {which}: {ratio:.2f} (median of the per-round ratios)")


if __name__ == "__main__":
    main()

"""Cost of resolving the claims' runs: python benchmarks/bench_resolve.py [SEEDS] [ROUNDS]

``claim_jobs(results, SEEDS)`` (every claim's runs, resolved configs) as ``empc all`` and
``empc check`` call it, interleaved in one process: without the per-process cache of
resolved configs (``runs._RESOLVED``, ``runs._SPECS``), with it from cold (cleared), and
again warm (the second call of a command). Prints the median seconds of each.
"""

import statistics
import sys
import time
from pathlib import Path
from unittest import mock

import empc_cli.runs as runs
from empc_cli.claims.ledger import claim_jobs, flat_jobs


def timed(seeds: int) -> float:
    start = time.perf_counter()
    flat_jobs(claim_jobs(Path("build/bench-resolve"), seeds))
    return time.perf_counter() - start


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    times: dict[str, list[float]] = {"no cache": [], "cold cache": [], "warm cache": []}
    timed(1)  # imports
    for _ in range(rounds):
        with mock.patch.object(Path, "read_bytes", side_effect=OSError):  # key None: no cache
            times["no cache"].append(timed(seeds))
        runs._RESOLVED.clear()
        runs._SPECS.clear()
        times["cold cache"].append(timed(seeds))
        times["warm cache"].append(timed(seeds))
    jobs = len(flat_jobs(claim_jobs(Path("build/bench-resolve"), seeds)))
    print(f"claim_jobs(seeds={seeds}): {jobs} jobs, medians of {rounds} interleaved rounds")
    for name, values in times.items():
        each = ", ".join(f"{v:.2f}" for v in values)
        print(f"{name}: {statistics.median(values):.2f} s ({each})")


if __name__ == "__main__":
    main()

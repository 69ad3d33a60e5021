"""Where `make test` spends its time: python benchmarks/bench_tests.py [--parts] [--durations N]

Runs, from the checkout, the four parts of ``make test`` one after another (``make lint``,
``make unit-tests``, ``make check-ci``, ``make wheel-check``), then ``make test`` itself
(lint, then the other three side by side), and prints for each the wall time and the CPU
time (user + sys of the command and all its children, Dask workers included), which is less
sensitive than wall time to other jobs on the machine. ``--parts`` runs only the parts;
``--durations N`` passes ``--durations=N`` to pytest (the slowest tests, printed).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(argv: list[str]) -> tuple[float, float, int, str]:
    """(wall s, CPU s of the children, exit code, output) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    res = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, res.returncode, res.stdout + res.stderr


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", action="store_true", help="the four parts only")
    parser.add_argument("--durations", type=int, default=0, help="pytest --durations=N")
    args = parser.parse_args()
    pytest_args = f"--durations={args.durations}" if args.durations else ""
    commands = {
        "lint": ["make", "--no-print-directory", "lint"],
        "unit-tests": [".venv/bin/python", "-m", "pytest", "-q", *pytest_args.split()],
        "check-ci": ["make", "--no-print-directory", "check-ci"],
        "wheel-check": ["make", "--no-print-directory", "wheel-check"],
    }
    if not args.parts:
        commands["make test"] = ["make", "--no-print-directory", "test"]
    rows = []
    for name, argv in commands.items():
        wall, cpu, code, output = timed(argv)
        rows.append((name, wall, cpu, code))
        tail = output.strip().splitlines()[-1:] or [""]
        print(f"{name}: {wall:.1f} s wall, {cpu:.1f} s CPU, exit {code}: {tail[0]}", flush=True)
        if name == "unit-tests" and args.durations:
            block = output.split("slowest")[-1].split("\n=")[0]
            print("\n".join(block.splitlines()[1:]), flush=True)
    parts = [r for r in rows if r[0] != "make test"]
    print(
        f"parts in sequence: {sum(r[1] for r in parts):.1f} s wall, "
        f"{sum(r[2] for r in parts):.1f} s CPU"
    )


if __name__ == "__main__":
    main()

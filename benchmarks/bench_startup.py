"""Start-up of the command: python benchmarks/bench_startup.py [--old DIR] [--rounds N] [--only X]

Each command is timed as a user starts it: a fresh ``python -m empc_cli ...`` process, from a
temporary folder outside the checkouts with the checkout on ``PYTHONPATH`` and its bytecode
cached there (after one untimed warm-up process per command, as an installed package has its
.pyc files; nothing is written into a checkout); wall time, and the process time (user +
system) of the child. The commands (``X``: what ``--only`` picks,
repeatable):

- ``run-auv``: ``empc run auv --controller C4 --offset 100`` into a fresh results folder
  (the trace not there yet: the run is made and written)
- ``list``: ``empc list``
- ``version``: ``empc --version``
- ``run-pbr``: ``empc run pbr --mode batch --filter ukf`` (a fresh results folder; numba
  kernels compiled ahead, ``empc warm`` in each checkout)
- ``run-pe-mpc``: ``empc run pe-mpc --model fir --scenario regulation`` (a fresh folder)
- ``floor-run-auv``: ``python -c "import ..."`` of the libraries a C4 run imports (numpy with
  ``numpy.random``, h5py, CasADi, DAQP, Clarabel, typer with the pydantic it imports for the
  options and the ``importlib.metadata`` that pydantic's plug-in loader imports, rich's
  progress bar): what a run costs before empc's own modules and the run itself (the same in
  both checkouts; before issue 30's second round a run imported ``numpy.ma`` too)

Without ``--old``: this checkout, ``--rounds`` rounds (default 10), the medians. ``--old DIR``
(an older checkout, e.g. ``git worktree add --detach ../empc-before <tag>``): in every round
each command runs in DIR, then in this checkout (interleaved, so a change of the machine's
load hits both alike); per command the median wall and process times of each and the median
of the per-round ratios old / new. The import-time breakdown of one command:
``python -X importtime -m empc_cli list 2> imports.txt``.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NEW = Path(__file__).resolve().parents[1]
COMMANDS: dict[str, tuple[str, ...]] = {
    "run-auv": ("run", "auv", "--controller", "C4", "--offset", "100"),
    "list": ("list",),
    "version": ("--version",),
    "run-pbr": ("run", "pbr", "--mode", "batch", "--filter", "ukf"),
    "run-pe-mpc": ("run", "pe-mpc", "--model", "fir", "--scenario", "regulation"),
}
FLOORS = {  # python -c CODE
    "floor-run-auv": "import numpy, numpy.random, h5py, daqp, clarabel, "
    "importlib.metadata, typer, typer._adapters, pydantic.plugin._loader, rich.progress",
}


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def environment(root: Path, outside: Path) -> dict[str, str]:
    """The process environment for checkout ``root``: it first on ``PYTHONPATH``, and its
    bytecode cached under ``outside`` (``PYTHONPYCACHEPREFIX``, one folder per checkout;
    ``PYTHONDONTWRITEBYTECODE`` dropped): as an installed package, with its .pyc files, and
    nothing written into either checkout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    prefix = outside / "pycache" / root.as_posix().strip("/").replace("/", "_")
    return {**env, "PYTHONPATH": str(root), "PYTHONPYCACHEPREFIX": str(prefix)}


def time_command(root: Path, name: str, outside: Path) -> tuple[float, float]:
    """(wall, process) seconds of one fresh process of command ``name`` (or floor) from
    checkout ``root``; a run writes into a new results folder under ``outside``."""
    if name in FLOORS:
        argv = ["-c", FLOORS[name]]
    else:
        argv = ["-m", "empc_cli", *COMMANDS[name]]
        if COMMANDS[name][0] == "run":
            argv += ["--results", tempfile.mkdtemp(prefix="results-", dir=outside)]
    env = environment(root, outside)
    cpu, start = _children_cpu(), time.perf_counter()
    done = subprocess.run(
        [sys.executable, *argv],
        cwd=outside,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{root}: python {' '.join(argv)} failed: {done.stderr.strip()}")
    return wall, _children_cpu() - cpu


def check_source(root: Path, outside: Path) -> None:
    """The checkout ``root`` is the empc that a process started like the timed ones imports."""
    code = "import empc_cli; print(empc_cli.__file__)"
    env = environment(root, outside)
    where = subprocess.run(
        [sys.executable, "-c", code], cwd=outside, env=env, capture_output=True, text=True
    ).stdout.strip()
    if not where or Path(where).resolve().parents[1] != root.resolve():
        raise SystemExit(f"{root}: a process imports empc from {where or 'nowhere'}")


def main() -> None:
    args = sys.argv[1:]

    def option(name: str, default: str | None) -> str | None:
        return args[args.index(name) + 1] if name in args else default

    rounds = int(option("--rounds", "10"))
    names = [*COMMANDS, *FLOORS]
    only = [args[i + 1] for i, a in enumerate(args) if a == "--only"] or names
    unknown = [n for n in only if n not in names]
    if unknown:
        raise SystemExit(f"unknown command {unknown[0]!r} (choose from {', '.join(names)})")
    old = option("--old", None)
    trees = {"new": NEW} if old is None else {"old": Path(old).resolve(), "new": NEW}
    times: dict[tuple[str, str], list[tuple[float, float]]] = {
        (tag, name): [] for tag in trees for name in only
    }
    with tempfile.TemporaryDirectory() as folder:
        outside = Path(folder)
        for root in trees.values():
            check_source(root, outside)
            for name in only:  # warm-up, not timed: the bytecode cache filled
                time_command(root, name, outside)
        for _ in range(rounds):
            for name in only:
                for tag, root in trees.items():
                    times[tag, name].append(time_command(root, name, outside))
    print(f"{rounds} rounds, fresh processes; " + ", ".join(f"{t}: {r}" for t, r in trees.items()))
    print("median wall and process (user + system) seconds; x = median of the per-round old/new")
    if old is None:
        print(f"{'command':14s} {'wall s':>7s} {'cpu s':>7s}")
        for name in only:
            wall, cpu = (statistics.median(t[i] for t in times["new", name]) for i in (0, 1))
            print(f"{name:14s} {wall:7.3f} {cpu:7.3f}")
        return
    print(f"{'command':14s} {'old wall':>8s} {'new wall':>8s} {'x':>6s} {'old cpu':>8s} "
          f"{'new cpu':>8s} {'x':>6s}")  # fmt: skip
    for name in only:
        o, n = times["old", name], times["new", name]
        med = [statistics.median(t[i] for t in v) for v in (o, n) for i in (0, 1)]
        ratio = [statistics.median(a[i] / b[i] for a, b in zip(o, n, strict=True)) for i in (0, 1)]
        print(f"{name:14s} {med[0]:8.3f} {med[2]:8.3f} {ratio[0]:6.2f} {med[1]:8.3f} "
              f"{med[3]:8.3f} {ratio[1]:6.2f}")  # fmt: skip


if __name__ == "__main__":
    main()

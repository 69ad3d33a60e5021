"""Drawing the figures: python benchmarks/bench_draw.py RESULTS [WORKERS] [--old DIR ...]

RESULTS is a finished ``empc all`` folder (traces and sweeps). Two modes:

- without ``--old``: every figure drawn twice into scratch folders (build/bench-draw-
  {here,pool}, emptied first): once in this process (``draw_figures(..., engine=None)``)
  and once as tasks on a cold LocalCluster of WORKERS (default 2) processes, cluster
  start-up included. Prints both wall times (and the CPU time of the in-process pass),
  their ratio and the slowest figures of the in-process pass.
- ``--old DIR``: the figures drawn in one fresh process per round, alternately by the
  source tree DIR (put first on PYTHONPATH, e.g. a worktree of an earlier tag) and by
  this tree, ``--rounds`` rounds each (default 3), into build/bench-draw-{old,new}.
  Prints the medians of wall and CPU time, the old/new ratios, and whether the files are
  the same: every PNG and PDF compared byte for byte (the children run with
  ``SOURCE_DATE_EPOCH=0``, so a PDF's creation date is the same too). ``--only ID,ID``
  draws only those figures.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys, time
from pathlib import Path
from empc_cli.report import catalogue as report
only = sys.argv[3].split(",") if sys.argv[3] else None
start, cpu = time.perf_counter(), time.process_time()
drawn = report.draw_figures(Path(sys.argv[1]), Path(sys.argv[2]), only=only)
wall, cpu = time.perf_counter() - start, time.process_time() - cpu
print(json.dumps({"wall": wall, "cpu": cpu, "files": len(drawn.written),
                  "failed": drawn.failed}))
"""


def draw_in_child(tree: Path, results: Path, out: Path, only: str) -> dict:
    """One round: the figures drawn by the source tree ``tree`` in a fresh process."""
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "PYTHONPATH": str(tree), "SOURCE_DATE_EPOCH": "0"}
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(results), str(out), only],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def differing_files(old: Path, new: Path) -> list[str]:
    """Names of the figure files that are not byte-identical (or exist on one side only)."""
    names = {
        p.name
        for d in (old, new)
        for p in (d / "figures").glob("*.*")
        if not p.name.startswith(".")
    }
    return sorted(
        n
        for n in names
        if not (old / "figures" / n).is_file()
        or not (new / "figures" / n).is_file()
        or (old / "figures" / n).read_bytes() != (new / "figures" / n).read_bytes()
    )


def compare(results: Path, old_tree: Path, rounds: int, only: str) -> None:
    """Interleaved rounds old, new, old, new ...: medians, ratios, identical files."""
    times: dict[str, list[dict]] = {"old": [], "new": []}
    for r in range(rounds):
        for name, tree in (("old", old_tree), ("new", HERE)):
            out = Path(f"build/bench-draw-{name}").absolute()
            row = draw_in_child(tree, results, out, only)
            times[name].append(row)
            print(
                f"round {r + 1} {name}: {row['wall']:.1f} s wall, {row['cpu']:.1f} s CPU, "
                f"{row['files']} files",
                flush=True,
            )
    for what in ("wall", "cpu"):
        old = statistics.median(t[what] for t in times["old"])
        new = statistics.median(t[what] for t in times["new"])
        print(f"median {what}: old {old:.1f} s, new {new:.1f} s, old/new {old / new:.2f}")
    diff = differing_files(Path("build/bench-draw-old"), Path("build/bench-draw-new"))
    print("files identical (PNG and PDF bytes)" if not diff else f"files differ: {diff}")


def here_vs_pool(results: Path, workers: int) -> None:
    """In this process vs on a cold LocalCluster of ``workers`` processes."""
    from empc_cli.core.engine import Engine
    from empc_cli.report import catalogue as report

    per_figure: dict[str, float] = {}
    original = report.style.save

    def save(figure, folder, fig_id, *look):  # the in-process pass: time each figure's save
        start = time.perf_counter()
        try:
            return original(figure, folder, fig_id, *look)
        finally:
            per_figure[fig_id] = time.perf_counter() - start

    times = {}
    for name in ("here", "pool"):
        out = Path(f"build/bench-draw-{name}")
        shutil.rmtree(out, ignore_errors=True)
        start, cpu = time.perf_counter(), time.process_time()
        if name == "here":
            report.style.save = save
            drawn = report.draw_figures(results, out)
            report.style.save = original
        else:
            with Engine(workers=workers) as engine:
                drawn = report.draw_figures(results, out, engine=engine)
        times[name] = time.perf_counter() - start
        cpu_s = f", {time.process_time() - cpu:.1f} s CPU" if name == "here" else ""
        print(f"{name}: {len(drawn.written) // 2} figures, {times[name]:.1f} s{cpu_s}", flush=True)
    print(f"in-process / {workers} workers: {times['here'] / times['pool']:.2f}")
    print("slowest saves in-process (finish + PNG + PDF):")
    for fig_id, seconds in sorted(per_figure.items(), key=lambda kv: -kv[1])[:10]:
        print(f"  {fig_id} {seconds:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("workers", type=int, nargs="?", default=2)
    parser.add_argument("--old", type=Path, help="source tree to compare against")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--only", default="", help="comma-separated figure ids")
    args = parser.parse_args()
    if args.old is not None:
        compare(args.results.absolute(), args.old.absolute(), args.rounds, args.only)
    else:
        here_vs_pool(args.results, args.workers)


if __name__ == "__main__":
    main()

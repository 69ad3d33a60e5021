"""Drawing the figures: python benchmarks/bench_draw.py RESULTS [WORKERS] [--old DIR [--claims]]

RESULTS is a finished ``empc all`` folder (traces and sweeps). Modes:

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
- ``--old DIR --claims``: the other work of the build's figures phase instead, the claims
  and the tables (``evaluate_claims`` over ``--seeds`` seeds, default 50, then
  ``write_tables``, inside ``trace.shared_reads()`` as ``empc all`` runs them, after the
  robustness summaries the figure discovery computes first), in one fresh process per
  round, old and new alternating, into build/bench-claims-{old,new}. Prints the medians of
  the claims' and the tables' CPU time and the wall time, the old/new ratios, and whether
  claims.json (every record) and every table file are the same.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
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


CLAIMS_CHILD = """
import json, sys, time
from pathlib import Path
from empc_cli.core import robustness
from empc_cli.core.engine import Engine
from empc_cli.core.trace import shared_reads
from empc_cli.report.catalogue import write_tables
from empc_cli.report.ledger import evaluate_claims, write_claims
results, out, seeds = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
start = time.perf_counter()
for name in robustness.ROBUST_CASES:  # as draw_figures finds the robustness figures' rows
    robustness.summarise(results, name)
with Engine(workers=0) as engine, shared_reads():
    cpu = time.process_time()
    rows = evaluate_claims(results, seeds, engine, None)
    claims = time.process_time() - cpu
    write_tables(results, out)
    tables = time.process_time() - cpu - claims
write_claims(rows, out / "claims.json")
print(json.dumps({"claims": claims, "tables": tables, "wall": time.perf_counter() - start}))
"""


def in_child(tree: Path, code: str, *args: str, **env: str) -> dict:
    """One round: ``code`` run by the source tree ``tree`` in a fresh process, its last
    line read as JSON."""
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        env={**os.environ, "PYTHONPATH": str(tree), **env},
        cwd=tree,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def claims_in_child(tree: Path, results: Path, out: Path, seeds: int) -> dict:
    """One round: the claims and the tables by the source tree ``tree``, a fresh process."""
    shutil.rmtree(out, ignore_errors=True)
    return in_child(tree, CLAIMS_CHILD, str(results), str(out), str(seeds))


def differing_outputs(old: Path, new: Path) -> list[str]:
    """Table files that are not byte-identical, and the claims.json records that differ
    (the same traces give the same records, the timing claims too: their step times are
    the traces' own)."""
    names = {p.name for d in (old, new) for p in (d / "tables").glob("*")}
    diff = sorted(
        n
        for n in names
        if not (old / "tables" / n).is_file()
        or not (new / "tables" / n).is_file()
        or (old / "tables" / n).read_bytes() != (new / "tables" / n).read_bytes()
    )
    records = [json.loads((d / "claims.json").read_text()) for d in (old, new)]
    if len(records[0]) != len(records[1]):
        return [*diff, "claims.json (number of claims)"]
    for a, b in zip(*records, strict=True):
        if json.dumps(a, sort_keys=True) != json.dumps(b, sort_keys=True):
            diff.append(f"claims.json {a['id']}")
    return diff


def interleaved(
    rounds: int, old_tree: Path, child: Callable[[Path, str], dict], line: Callable[[dict], str]
) -> dict[str, list[dict]]:
    """Rounds old, new, old, new ...: ``child(tree, name)`` measures one, ``line`` says it."""
    times: dict[str, list[dict]] = {"old": [], "new": []}
    for r in range(rounds):
        for name, tree in (("old", old_tree), ("new", HERE)):
            times[name].append(child(tree, name))
            print(f"round {r + 1} {name}: {line(times[name][-1])}", flush=True)
    return times


def print_medians(times: dict[str, list[dict]], whats: tuple[str, ...], digits: int) -> None:
    for what in whats:
        old = statistics.median(t[what] for t in times["old"])
        new = statistics.median(t[what] for t in times["new"])
        print(
            f"median {what}: old {old:.{digits}f} s, new {new:.{digits}f} s, "
            f"old/new {old / new:.2f}"
        )


def compare_claims(results: Path, old_tree: Path, rounds: int, seeds: int) -> None:
    """Interleaved rounds old, new, old, new ... of the claims and tables: medians, ratios."""
    times = interleaved(
        rounds,
        old_tree,
        lambda tree, name: claims_in_child(
            tree, results, Path(f"build/bench-claims-{name}").absolute(), seeds
        ),
        lambda row: (
            f"claims {row['claims']:.1f} s CPU, tables {row['tables']:.1f} s CPU, "
            f"{row['wall']:.1f} s wall"
        ),
    )
    print_medians(times, ("claims", "tables", "wall"), 2)
    diff = differing_outputs(Path("build/bench-claims-old"), Path("build/bench-claims-new"))
    print("claims.json and tables identical" if not diff else f"differ: {diff}")


def draw_in_child(tree: Path, results: Path, out: Path, only: str) -> dict:
    """One round: the figures drawn by the source tree ``tree`` in a fresh process."""
    shutil.rmtree(out, ignore_errors=True)
    return in_child(tree, CHILD, str(results), str(out), only, SOURCE_DATE_EPOCH="0")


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
    times = interleaved(
        rounds,
        old_tree,
        lambda tree, name: draw_in_child(
            tree, results, Path(f"build/bench-draw-{name}").absolute(), only
        ),
        lambda row: f"{row['wall']:.1f} s wall, {row['cpu']:.1f} s CPU, {row['files']} files",
    )
    print_medians(times, ("wall", "cpu"), 1)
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
    parser.add_argument("--claims", action="store_true", help="the claims and tables (--old)")
    parser.add_argument("--seeds", type=int, default=50, help="seeds of the claims (--claims)")
    args = parser.parse_args()
    if args.claims:
        if args.old is None:
            parser.error("--claims needs --old DIR")
        compare_claims(args.results.absolute(), args.old.absolute(), args.rounds, args.seeds)
    elif args.old is not None:
        compare(args.results.absolute(), args.old.absolute(), args.rounds, args.only)
    else:
        here_vs_pool(args.results, args.workers)


if __name__ == "__main__":
    main()

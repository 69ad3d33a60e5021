"""Figures in this process vs on the engine: python benchmarks/bench_draw.py RESULTS [WORKERS]

Draws every figure whose traces exist under RESULTS (a finished ``empc all`` folder) twice
into scratch folders (build/bench-draw-{here,pool}, emptied first): once in this process
(``draw_figures(..., engine=None)``, what ``empc all`` did before) and once as tasks on a
cold LocalCluster of WORKERS (default 2) processes, cluster start-up included. Prints both
wall times (and the CPU time of the in-process pass), their ratio and the slowest figures
of the in-process pass.
"""

import shutil
import sys
import time
from pathlib import Path

from empc_cli.core.engine import Engine
from empc_cli.report import catalogue as report


def main() -> None:
    results = Path(sys.argv[1])
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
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


if __name__ == "__main__":
    main()

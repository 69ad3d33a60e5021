"""CPU per short run, the claims' and sweeps' kind: python benchmarks/bench_short_runs.py
[--old DIR] [--rounds N] [--runs R] [--only TEXT]

A build makes ~1,300 seed runs and ~1,000 sweep rows of 40-300 ms each; what a run costs
around its loop (resolving and validating its config, writing its trace) is paid as often.
Each family below is timed as the build runs it: ``resolve_config`` of its case with a new
``run.seed`` (the config without the seed is already in the process's cache, as after the
first seed of a build), then ``execute`` writing its trace (no fsync, as the engine runs
it) into a temporary folder; the sweep row is ``core.sweep.metric_row`` of a point of the
pbr sensitivity grid (figS5_1) or of the AUV offset sweep (figS3_1, one controller's rows).
The big families of a build are here (the particle filters, the section 5.4 NMPC loops, the
PE-MPC, the AUV seeds and sweep rows). Runs are on one BLAS thread, as the ``empc`` command
and its workers run them. After one warm-up run of every family, R runs per family (default
8, new seeds each; sweep rows spread over the family's points), the median process time per
run is kept.

Without ``--old``: one process, prints the table. ``--old DIR``: alternating processes, DIR
(a source tree put first on ``PYTHONPATH``, e.g. a worktree at tag before-s9) then this
checkout, ``--rounds`` times (default 5), each started from a temporary folder outside both;
prints per family the median over the rounds of each side's median and the median of the
per-round ratios old / new. ``--only TEXT``: the families whose name contains TEXT.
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

# family -> (experiment, case); "sweep" = a pbr sensitivity row (metrics only, no trace)
# (experiment, "sweep:<text>"): a row of that study's own sweep whose point contains <text>
FAMILIES: dict[str, tuple[str, str]] = {
    "pbr ekf seed": ("pbr", "continuous-ekf"),
    "pbr ukf seed": ("pbr", "continuous-ukf"),
    "pbr batch-ukf seed": ("pbr", "batch-ukf"),
    "pbr pf seed": ("pbr", "continuous-pf"),
    "pbr pf-param seed": ("pbr", "continuous-pf-param"),
    "pe-mpc fir-base seed": ("pe-mpc", "fir-base"),
    "pe-mpc fir-regulation seed": ("pe-mpc", "fir-regulation"),
    "pe-mpc ss-kalman seed": ("pe-mpc", "ss-kalman"),
    "pe-mpc ss-full-state seed": ("pe-mpc", "ss-full-state"),
    "unobservable ekf seed": ("unobservable", "ekf"),
    "unobservable ukf seed": ("unobservable", "ukf"),
    "unobservable pf seed": ("unobservable", "pf"),
    "pbr sweep row (figS5_1)": ("pbr", "sweep:"),
    "auv C4-offset20 seed": ("auv", "C4-offset20"),
    "auv C4-offset100 seed": ("auv", "C4-offset100"),
    "auv C3 sweep row (figS3_1)": ("auv", "sweep:'C3'"),
    "auv C7 sweep row (figS3_1)": ("auv", "sweep:'C7'"),
}


def measure(runs: int, families: list[str]) -> dict[str, object]:
    """Median process seconds per run of every family, in this process."""
    from threadpoolctl import threadpool_limits  # one_blas_thread's limit (older trees too)

    import empc_cli
    from empc_cli.core.runner import EXPERIMENTS, execute, resolve_config, trace_path
    from empc_cli.core.sweep import default_points, metric_row

    out: dict[str, object] = {"src": str(Path(empc_cli.__file__).parents[1])}
    points: dict[str, list[dict]] = {}
    for family in families:
        name, case = FAMILIES[family]
        if case.startswith("sweep:"):
            text = case.removeprefix("sweep:")
            points[family] = [p for p in default_points(name) if text in repr(p)]
    import scipy.linalg  # noqa: F401  (both BLAS libraries loaded before the limit)

    with tempfile.TemporaryDirectory() as folder, threadpool_limits(limits=1):
        results = Path(folder)

        def one(family: str, seed: int) -> float:
            name, case = FAMILIES[family]
            t0 = time.process_time()
            if family in points:  # spread over the sweep: its rows differ in cost
                rows = points[family]
                point = rows[(seed * 7) % len(rows)]
                metric_row(name, point, resolve_config(name, point))
            else:
                exp = EXPERIMENTS[name]
                config = resolve_config(name, {**exp.cases[case], "run.seed": seed})
                execute(exp, config, trace_path(results, name, case, seed), sync=False)
            return time.process_time() - t0

        for family in families:
            one(family, 0)  # warm-up: imports, kernels, the config cache without the seed
        for family in families:
            out[family] = statistics.median(one(family, 1 + i) for i in range(runs))
    return out


def compare(old: Path, rounds: int, runs: int, only: str) -> None:
    """Alternating processes old / this checkout; medians and ratios per family."""
    new = Path(__file__).resolve().parents[1]
    seen: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as outside:
        for _ in range(rounds):
            for tag, root in (("old", old.resolve()), ("new", new)):
                env = {**os.environ, "PYTHONPATH": str(root)}
                cmd = [sys.executable, str(Path(__file__).resolve()), "--json", "--runs", str(runs)]
                cmd += ["--only", only]
                text = subprocess.run(
                    cmd, cwd=outside, env=env, check=True, capture_output=True, text=True
                ).stdout.strip()
                result = json.loads(text.splitlines()[-1])
                if Path(result.pop("src")) != root:
                    raise SystemExit(f"{tag}: imported empc from elsewhere than {root}")
                seen[tag].append(result)
    print(f"{rounds} rounds, {runs} runs per family and process; ms = process time per run")
    print(f"{'family':38s} {'old ms':>8s} {'new ms':>8s} {'old/new':>8s}")
    for family in seen["new"][0]:
        o = [r[family] for r in seen["old"]]
        n = [r[family] for r in seen["new"]]
        ratio = statistics.median(a / b for a, b in zip(o, n, strict=True))
        print(
            f"{family:38s} {1e3 * statistics.median(o):8.1f} {1e3 * statistics.median(n):8.1f}"
            f" {ratio:8.2f}"
        )


def main() -> None:
    args = sys.argv[1:]

    def option(name: str, default: str | None) -> str | None:
        return args[args.index(name) + 1] if name in args else default

    runs = int(option("--runs", "8"))
    only = option("--only", "") or ""
    old = option("--old", None)
    if old is not None:
        compare(Path(old), int(option("--rounds", "5")), runs, only)
        return
    result = measure(runs, [f for f in FAMILIES if only in f])
    if "--json" in args:
        print(json.dumps(result))
        return
    print(f"empc from {result.pop('src')}; median process time of {runs} runs")
    for family, seconds in result.items():
        print(f"{family:38s} {1e3 * seconds:8.1f} ms")


if __name__ == "__main__":
    main()

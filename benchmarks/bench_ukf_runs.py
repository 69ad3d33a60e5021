"""Process CPU time of the build's UKF runs: python benchmarks/bench_ukf_runs.py [ROWS] [SEEDS]

The UKF work of ``make all-figures``: the figS5_1 sweep rows of the two PBR UKFs (``ukf``,
``ukf-param``; ROWS of them, evenly spaced over the grid, default 24), the claims' seed runs of
the PBR UKF cases (``batch-ukf``, ``continuous-ukf``, ``continuous-ukf-param`` and the
``-samples`` ones) and of the section 5.4 UKF loop (seeds 0..SEEDS-1, default 3). Each group is
run once in this process to load the compiled kernels, then timed (``time.process_time``, this
process's CPU: one BLAS thread, so about an idle core's wall time). Prints CPU seconds per run
and the total extrapolated to the build's count of runs of the group. Works on older checkouts
(``PYTHONPATH=<checkout>``) for before/after comparisons.
"""

import sys
import time

from empc_cli.core.runner import EXPERIMENTS, resolve_config

SEED_CASES = ("batch-ukf", "continuous-ukf", "continuous-ukf-param")
SAMPLES_CASES = ("continuous-ukf-samples", "continuous-ukf-param-samples")


def _cpu_per_run(name: str, configs: list[dict]) -> float:
    exp = EXPERIMENTS[name]
    exp.run(configs[0], None)  # load the kernels
    start = time.process_time()
    for config in configs:
        exp.run(config, None)
    return (time.process_time() - start) / len(configs)


def main(rows: int, seeds: int) -> None:
    from empc_cli.studies.pbr.run import pbr_grid

    grid = [p for p in pbr_grid() if p["estimator.filter"] in ("ukf", "ukf-param")]
    points = grid[:: max(1, len(grid) // rows)][:rows]
    pbr_cases = EXPERIMENTS["pbr"].cases
    seed_configs = [
        resolve_config("pbr", {**pbr_cases[case], "run.seed": s})
        for case in (*SEED_CASES, *SAMPLES_CASES)
        if case in pbr_cases
        for s in range(seeds)
    ]
    groups = {
        "figS5_1 sweep rows (ukf, ukf-param)": (
            "pbr",
            [resolve_config("pbr", p) for p in points],
            len(grid),
        ),
        "PBR UKF seed runs": ("pbr", seed_configs, None),
        "section 5.4 UKF seed runs": (
            "unobservable",
            [
                resolve_config("unobservable", {"estimator.filter": "ukf", "run.seed": s})
                for s in range(seeds)
            ],
            None,
        ),
    }
    print(f"{'group':<40}{'runs':>6}{'CPU s/run':>11}{'build runs':>12}{'build CPU s':>13}")
    for label, (name, configs, build_runs) in groups.items():
        per_run = _cpu_per_run(name, configs)
        total = f"{per_run * build_runs:>13.1f}" if build_runs else f"{'-':>13}"
        print(f"{label:<40}{len(configs):>6}{per_run:>11.3f}{build_runs or '-':>12}{total}")


if __name__ == "__main__":
    main(
        int(sys.argv[1]) if len(sys.argv) > 1 else 24,
        int(sys.argv[2]) if len(sys.argv) > 2 else 3,
    )

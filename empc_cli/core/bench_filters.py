"""Step-time benchmark of the chapter 5 filters (``empc bench pbr``, ``empc bench unobservable``).

Each filter runs its own case of the spec (PBR: the continuous surrogate of seed 0; section
5.4: the closed loop with the NMPC) and the table gives the median, 90th percentile and
maximum of the filter's update + predict wall time per step (``estimator/step_time_s``, the
value the traces record), in microseconds, beside the target of issue 13 (medians on 2 idle
cores). The section 5.4 table adds the NMPC step of each loop (``controller/solve_time_s``,
the L-BFGS-B solve) and its median iteration count.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from empc_cli.core.runner import experiment, resolve_config

# target median us per filter step (issue 13, target 3: EKF 30, UKF 60, UKF + mu 80, PF 300)
TARGET_US = {"ekf": 30.0, "ukf": 60.0, "ukf-param": 80.0, "pf": 300.0, "pf-param": 300.0}
HEADER = f"{'':<10}{'steps':>7}{'median us':>11}{'p90 us':>10}{'max us':>10}{'target us':>11}"


def _row(label: str, times_s: np.ndarray, target: str) -> str:
    us = np.asarray(times_s, dtype=float) * 1e6
    return (
        f"{label:<10}{us.size:>7}{np.median(us):>11.1f}"
        f"{np.percentile(us, 90):>10.1f}{us.max():>10.1f}{target:>11}"
    )


def filter_table(
    name: str,
    filters: tuple[str, ...],
    overrides: dict[str, Any],
    spec: Path | None = None,
) -> str:
    """Per-filter step-time statistics of runs of experiment ``name`` (one run per filter);
    for a closed loop with a controller (section 5.4) also its per-step solve time."""
    lines = ["filter step (update + predict)", HEADER]
    solves = []
    for kind in filters:
        config = resolve_config(name, {**overrides, "estimator.filter": kind}, spec)
        trace = experiment(name).run(config, None)
        lines.append(_row(kind, trace.groups["estimator"]["step_time_s"], f"{TARGET_US[kind]:g}"))
        ctl = trace.groups.get("controller", {})
        if "solve_time_s" in ctl:
            iters = np.median(ctl["iterations"]) if "iterations" in ctl else float("nan")
            solves.append(_row(kind, ctl["solve_time_s"], "-") + f"  iterations {iters:g}")
    if solves:
        lines += ["NMPC step (L-BFGS-B solve) in the loop of each filter", HEADER, *solves]
    return "\n".join(lines)

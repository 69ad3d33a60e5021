"""Step-time benchmark of the chapter 5 filters (``empc bench pbr``, ``empc bench unobservable``).

Each filter runs its own case of the spec (PBR: the continuous surrogate of seed 0; section
5.4: the closed loop with the NMPC) and the table gives the median, 90th percentile and
maximum of the filter's update + predict wall time per step (``estimator/step_time_s``, the
value the traces record), in microseconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from empc_cli.core.runner import experiment, resolve_config


def filter_table(
    name: str,
    filters: tuple[str, ...],
    overrides: dict[str, Any],
    spec: Path | None = None,
) -> str:
    """Per-filter step-time statistics of runs of experiment ``name`` (one run per filter)."""
    lines = [f"{'filter':<10}{'steps':>7}{'median us':>11}{'p90 us':>10}{'max us':>10}"]
    for kind in filters:
        config = resolve_config(name, {**overrides, "estimator.filter": kind}, spec)
        trace = experiment(name).run(config, None)
        times = np.asarray(trace.groups["estimator"]["step_time_s"]) * 1e6
        lines.append(
            f"{kind:<10}{times.size:>7}{np.median(times):>11.1f}"
            f"{np.percentile(times, 90):>10.1f}{times.max():>10.1f}"
        )
    return "\n".join(lines)

"""Metrics of the weakly unobservable NMPC loop (section 5.4, Figs 5.6-5.7)."""

from __future__ import annotations

import numpy as np

from empc_cli.core.trace import Trace

ZERO_BAND = 0.05  # |x_hat| below this counts as "the estimate has reached 0"


def unobservable_metrics(trace: Trace) -> dict[str, float | int]:
    """Statistics over the second half of the run (the first half holds the transient)."""
    x = trace.x.col("x")
    x_hat = trace.x_hat.col("x")
    u = trace.u.values[:, 0]
    gain = trace.groups["estimator"]["gain"][:, 0, 0]
    half = slice(trace.steps // 2, None)
    near_zero = np.flatnonzero(np.abs(x_hat) < ZERO_BAND)
    return {
        "k_estimate_reaches_zero": int(near_zero[0]) if near_zero.size else -1,
        "median_abs_gain_last_half": float(np.median(np.abs(gain[half]))),
        "rms_x_last_half": float(np.sqrt(np.mean(x[half] ** 2))),
        "rms_estimate_error_last_half": float(np.sqrt(np.mean((x[half] - x_hat[half]) ** 2))),
        "mean_abs_u_last_half": float(np.mean(np.abs(u[half]))),
        "max_abs_x": float(np.max(np.abs(x))),
    }

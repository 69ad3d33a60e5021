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
        "restoring_z_last_half": restoring_force_z(x[half]),
        # wall clock of one update + predict (not in the baseline: *step_time_s)
        "median_filter_step_time_s": float(np.median(trace.groups["estimator"]["step_time_s"])),
    }


def restoring_force_z(x: np.ndarray) -> float:
    """z-score of the mean-reversion coefficient c in x_{k+1} - x_k = -c x_k + e_k.

    Least squares over the window: a regulating loop has c > 0 (z well above 2); a
    drifting one (random walk, no control acting) has c = 0, so |z| < 2 in ~95 % of runs.
    """
    xs, dx = x[:-1], np.diff(x)
    energy = float(np.sum(xs**2))
    if xs.size < 3 or energy == 0.0:
        return float("nan")  # undefined on a window this short
    c = -float(np.sum(xs * dx)) / energy
    resid = dx + c * xs
    se = np.sqrt(np.sum(resid**2) / (resid.size - 1) / energy)
    return c / se

"""Metrics of the photobioreactor runs (section 5.3, Figs 5.2-5.5, Table 5.3).

MSE of biomass (Table 5.3, "averaged along the entire simulation period") is given against
two references: the true X of the surrogate (every step) and the offline counts (at the
count instants, the thesis's reference). Convergence: the first time the estimate enters
the +-15 % band of the true X (``t_enter15_h``), and the first time from which it stays
inside to the end (``t_band15_h``); inf if never. ``median_filter_step_time_s``: median wall
time of one filter update + predict (traces that record it).
"""

from __future__ import annotations

import numpy as np

from empc_cli.core.trace import Trace

BAND = 0.15  # relative band of the convergence time
LATE_H = 300.0  # "the final part (after 300 hours)" (section 5.3.2)


def time_in_band(t: np.ndarray, x_hat: np.ndarray, x: np.ndarray, band: float = BAND) -> float:
    """First time from which |x_hat / x - 1| <= band holds to the end; inf if never."""
    outside = np.flatnonzero(np.abs(x_hat / x - 1.0) > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


def time_to_enter(t: np.ndarray, x_hat: np.ndarray, x: np.ndarray, band: float = BAND) -> float:
    """First time with |x_hat / x - 1| <= band; inf if never."""
    inside = np.flatnonzero(np.abs(x_hat / x - 1.0) <= band)
    return float(t[inside[0]]) if inside.size else float("inf")


def _count_indices(trace: Trace) -> np.ndarray:
    dt = float(trace.t[1] - trace.t[0])
    k = np.round((trace.groups["data"]["t_offline"] - trace.t[0]) / dt).astype(int)
    return np.clip(k, 0, trace.steps - 1)


def pbr_metrics(trace: Trace) -> dict[str, float]:
    """MSE (vs truth and vs counts, whole run and after 300 h), convergence, mu_max."""
    t, X_hat = trace.t, trace.x_hat.col("X")
    k_cnt = _count_indices(trace)
    counts = trace.groups["data"]["X_offline"]
    late_cnt = t[k_cnt] >= LATE_H
    err_cnt = X_hat[k_cnt] - counts
    out: dict[str, float] = {
        "mse_counts": float(np.mean(err_cnt**2)) if counts.size else float("nan"),
        "mse_counts_after_300h": float(np.mean(err_cnt[late_cnt] ** 2))
        if np.any(late_cnt)
        else float("nan"),
    }
    if trace.x is not None:
        X = trace.x.col("X")
        late = t >= LATE_H
        out["mse_true"] = float(np.mean((X_hat - X) ** 2))
        out["mse_true_after_300h"] = (
            float(np.mean((X_hat[late] - X[late]) ** 2)) if np.any(late) else float("nan")
        )
        out["t_enter15_h"] = time_to_enter(t, X_hat, X)
        out["t_band15_h"] = time_in_band(t, X_hat, X)
    step_time = trace.groups["estimator"].get("step_time_s")
    if step_time is not None and step_time.size:
        # wall clock of one update + predict (not in the baseline: *step_time_s)
        out["median_filter_step_time_s"] = float(np.median(step_time))
    if "mu_max" in trace.x_hat.names:
        mu = trace.x_hat.col("mu_max")
        sd = np.sqrt(trace.groups["estimator"]["P"][:, 2, 2])
        out |= {
            "mu_max_end": float(mu[-1]),
            "mu_sd_start": float(sd[0]),
            "mu_sd_end": float(sd[-1]),
        }
    return out

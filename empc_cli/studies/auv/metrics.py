"""Metrics of the chapter 3 AUV runs (table3_1, the chapter 3 claims), from datasets only.

Definitions (AUV-PARAMETERS.md, "MPC settings that worked"):

- ``looped``: |theta| > pi at some sample (theta is not wrapped: the LTI failure is a loop).
- ``converged``: |kappa| < 1.5 m over the last 20 s and not looped.
- ``settling_time_s``: time of the last sample with |kappa| >= 1 m (0 if there is none; NaN
  if it is the final sample, i.e. the run never settles).
- ``input_total_variation`` (rad): sum |beta_k - beta_{k-1}|; ``max_abs_delta_beta`` (rad).
- ``reversals``: sign changes between consecutive moves |beta_k - beta_{k-1}| > 0.05 rad.
- ``median_cond_hessian_transient``, ``max_cond_hessian_transient``: cond(H) (3.43) over the
  transient, the samples up to the settling time (the whole run if it never settles).
- ``median_step_time_s``, ``max_step_time_s`` (whole controller step),
  ``median_solve_time_s``, ``mean_solve_time_s`` (solver call).
- ``closed_loop_cost``: :func:`closed_loop_cost`, the yardstick of C3 vs C4 vs C7.
- ``non_optimal_steps``: steps whose controller status is not 0 (fallback, or an SQP that
  stopped at its iteration limit).
- ``ekf_kappa_rms_error_m``: rms of kappa_hat - kappa after the first 10 s (NaN without an
  estimator, i.e. full state feedback).
- ``fallback_steps``: steps whose controller status is 5 (shifted previous plan applied).
- ``backward_drift_m``: the largest backward run of the earth-fixed x_c, max over t of
  (max_{s <= t} x_c(s) - x_c(t)): how far the vehicle travelled back against its heading
  (section 3.2.2: Q_c is there "to avoid the vehicle heading backward").
- ``time_theta_below_vertical_s``: time with the nose past the vertical dive theta_v = -pi/2
  of section 3.3: the pitch (the state theta, relative to the floor, as in the thesis's
  figures) wrapped to [-pi, pi) below -pi/2. theta itself is not wrapped (a loop takes it
  to ~-2 pi, level flight again, which is not past the vertical).
- Every metric that reads the pitch as an attitude (that time, ``closed_loop_cost``) reads
  it wrapped, :func:`wrapped_pitch`; ``looped`` reads the unwrapped state.
- ``ekf_<state>_error_over_spread`` for theta, w, q, x_f (the states the altimeter does not
  measure): rms(x_hat - x) / sd(x) after the first 10 s (NaN without an estimator). The
  estimate x_hat = 0 gives at least 1 (rms(x) >= sd(x)).
"""

from __future__ import annotations

import numpy as np

from empc_cli.control.status import Status
from empc_cli.core.trace import Trace

CONVERGED_BAND_M = 1.5
CONVERGED_WINDOW_S = 20.0
SETTLED_BAND_M = 1.0
REVERSAL_MIN_MOVE_RAD = 0.05
EKF_SKIP_S = 10.0
UNMEASURED_STATES = ("theta", "w", "q", "x_f")


def median(values: np.ndarray, skip_nan: bool = False) -> float:
    """``np.median`` of 1-D ``values`` (``np.nanmedian`` with ``skip_nan``) by the same
    operations, the middle value or the two middle ones' sum halved, without the numpy.ma
    that both import (~35 ms of a run's start-up): NaN when a value is NaN (unless skipped)
    or none is left."""
    values = np.asarray(values, dtype=float)
    missing = np.isnan(values)
    if missing.any():
        if not skip_nan:
            return float("nan")
        values = values[~missing]
    if values.size == 0:
        return float("nan")
    ordered = np.sort(values)
    half = ordered.size // 2
    if ordered.size % 2:
        return float(ordered[half])
    return float((ordered[half - 1] + ordered[half]) / 2)


def wrapped_pitch(theta: np.ndarray) -> np.ndarray:
    """The pitch angle as an attitude, wrapped to [-pi, pi): theta ~ -2 pi (after a loop) is
    level flight, 0."""
    return (np.asarray(theta) + np.pi) % (2.0 * np.pi) - np.pi


def settling_time(t: np.ndarray, kappa: np.ndarray) -> float:
    """Time of the last sample with |kappa| >= 1 m; 0 if none, NaN if it is the last sample."""
    outside = np.flatnonzero(np.abs(kappa) >= SETTLED_BAND_M)
    if outside.size == 0:
        return 0.0
    if outside[-1] == kappa.size - 1:
        return float("nan")
    return float(t[outside[-1]])


def reversals(beta: np.ndarray) -> int:
    """Sign changes between consecutive input moves larger than 0.05 rad."""
    moves = np.diff(beta)
    signs = np.sign(moves[np.abs(moves) > REVERSAL_MIN_MOVE_RAD])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))


def backward_drift(x_c: np.ndarray) -> float:
    """Largest drop of x_c below its running maximum (m); 0 if x_c never decreases."""
    return float(np.max(np.maximum.accumulate(x_c) - x_c)) if x_c.size else 0.0


def error_over_spread(estimate: np.ndarray, truth: np.ndarray) -> float:
    """rms(estimate - truth) / sd(truth); NaN if the truth does not vary."""
    if truth.size == 0:
        return float("nan")
    spread = float(np.std(truth))
    if spread == 0.0:
        return float("nan")
    return float(np.sqrt(np.mean((estimate - truth) ** 2))) / spread


def transient_steps(t: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """The samples of the transient: up to the settling time (every sample if the run never
    settles), where the cond(H) metrics are taken."""
    settling = settling_time(t, kappa)
    return np.ones(t.size, dtype=bool) if np.isnan(settling) else t <= settling


def auv_metrics(trace: Trace) -> dict[str, float | int | bool]:
    """The metrics above for one AUV trace."""
    t = trace.t
    kappa = trace.x.col("kappa")
    beta = trace.u.values[:, 0]
    ctl = trace.groups["controller"]
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    looped = bool(np.max(np.abs(trace.x.col("theta"))) > np.pi)
    window = t >= t[-1] + dt - CONVERGED_WINDOW_S
    converged = bool(np.all(np.abs(kappa[window]) < CONVERGED_BAND_M)) and not looped
    settling = settling_time(t, kappa)
    transient = transient_steps(t, kappa)
    moves = np.abs(np.diff(beta))
    cond = ctl["cond_hessian"][transient]
    late = t >= EKF_SKIP_S
    ekf_ratio = dict.fromkeys(UNMEASURED_STATES, float("nan"))
    if "estimator" in trace.groups:
        error = trace.x_hat.col("kappa")[late] - kappa[late]
        ekf_rms = float(np.sqrt(np.mean(error**2))) if error.size else float("nan")
        for name in UNMEASURED_STATES:
            ekf_ratio[name] = error_over_spread(
                trace.x_hat.col(name)[late], trace.x.col(name)[late]
            )
    else:
        ekf_rms = float("nan")
    theta = trace.x.col("theta")
    return {
        "converged": converged,
        "looped": looped,
        "settling_time_s": settling,
        "input_total_variation": float(np.sum(moves)),
        "max_abs_delta_beta": float(np.max(moves)) if moves.size else 0.0,
        "reversals": reversals(beta),
        "median_cond_hessian_transient": median(cond, skip_nan=True),
        "max_cond_hessian_transient": float(np.nanmax(cond)),
        "median_step_time_s": median(ctl["step_time_s"]),
        "max_step_time_s": float(np.max(ctl["step_time_s"])),
        "median_solve_time_s": median(ctl["solve_time_s"]),
        "mean_solve_time_s": float(np.mean(ctl["solve_time_s"])),
        "ekf_kappa_rms_error_m": ekf_rms,
        **{f"ekf_{name}_error_over_spread": ekf_ratio[name] for name in UNMEASURED_STATES},
        "backward_drift_m": (
            backward_drift(trace.extra["position"].col("x_c"))
            if "position" in trace.extra
            else float("nan")
        ),
        "time_theta_below_vertical_s": dt
        * int(np.count_nonzero(wrapped_pitch(theta) < -np.pi / 2)),
        "fallback_steps": int(np.count_nonzero(ctl["status"] == Status.FALLBACK)),
        "non_optimal_steps": int(np.count_nonzero(ctl["status"] != Status.OPTIMAL)),
        "closed_loop_cost": closed_loop_cost(trace),
    }


def closed_loop_cost(trace: Trace) -> float:
    """Sum over the run of the stage cost of (3.30) on the true state, R = R_c:
    Q_c theta^2 + kappa^2 + R_c beta^2 (3.29), the same yardstick for C3, C4 and C7; theta
    wrapped (:func:`wrapped_pitch`: after a loop the vehicle is level, not 2 pi off)."""
    mpc = trace.config["mpc"]
    theta, kappa = wrapped_pitch(trace.x.col("theta")), trace.x.col("kappa")
    beta = trace.u.values[:, 0]
    stage = mpc["theta_weight"] * theta**2 + mpc["kappa_weight"] * kappa**2
    return float(np.sum(stage + mpc["input_weight"] * beta**2))

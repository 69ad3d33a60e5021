"""Run wiring of Figure 2.1: the receding-horizon principle on a real closed loop.

Plant: two first-order lags in series, ``y = K / ((tau1 s + 1)(tau2 s + 1)) u``, discretised
exactly (zero-order hold). The MPC has an internal model of the same structure (another
gain) run in parallel with the plant, corrects its prediction by the output disturbance
``d_k = y_k - y_model_k`` (constant over the horizon) and solves the condensed QP (3.43) of
``sum_i q (y_{k+i} - r_{k+i})^2 + r (u_{k+i} - u_ss)^2`` for the reference trajectory
``r_{k+i} = w - alpha^i (w - y_k)``. Only the first move of the plan is applied.

Trace (case ``horizon``, t in s): ``x`` (both lag outputs), ``u``, ``y``, ``setpoint``;
``controller/`` y_pred (T, Np) predicted ``y_{k+1..k+Np}``, u_plan (T, Np) the optimal
sequence (``u_plan[k, 0] = u_k``), r_traj (T, Np + 1) the reference trajectory
``r_{k..k+Np}``, disturbance d_k, cost, status (QP status, 0 optimal), solve_time_s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from empc_cli.control.condensed import condense, lti_sequence
from empc_cli.control.qp import solve_box_qp
from empc_cli.control.status import StepResult
from empc_cli.core.loop import StepHook, simulate
from empc_cli.core.trace import Signal, Trace
from empc_cli.errors import EmpcError

FloatArray = NDArray[np.float64]
C_OUT = np.array([0.0, 1.0])  # y = output of the second lag


def two_lags(gain: float, tau1: float, tau2: float, ts: float) -> tuple[FloatArray, FloatArray]:
    """ZOH discretisation (A, B) of x1' = (K u - x1)/tau1, x2' = (x1 - x2)/tau2."""
    if min(tau1, tau2, ts) <= 0:
        raise EmpcError("receding: time constants and sample time must be positive")
    Ac = np.array([[-1.0 / tau1, 0.0], [1.0 / tau2, -1.0 / tau2]])
    Bc = np.array([[gain / tau1], [0.0]])
    M = expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * ts)
    return M[:2, :2], M[:2, 2:]


class LagPlant:
    """The true plant: exact discretisation, no noise; measures y = x2."""

    def __init__(self, A: FloatArray, B: FloatArray) -> None:
        self.A, self.B = A, B

    def measure(self, x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        return np.array([C_OUT @ x])

    def step(self, x: FloatArray, u: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        return self.A @ x + self.B @ u


class RecedingMPC:
    """Condensed-QP MPC with a parallel internal model and output-disturbance correction.

    It reads only the output ``y = C x`` of the state the loop hands it.
    """

    def __init__(
        self, A: FloatArray, B: FloatArray, model_gain: float, ctl: dict[str, Any], w: FloatArray
    ) -> None:
        self.A, self.B, self.dc = A, B, model_gain  # the model's steady-state gain
        self.Np = int(ctl["horizon"])
        self.q, self.r, self.S = ctl["q"], ctl["r"], ctl["terminal_weight"]
        self.u_min, self.u_max = ctl["u_min"], ctl["u_max"]
        self.alpha, self.method = ctl["reference_alpha"], ctl["qp_method"]
        self.w = w  # set-point per step
        self.x_model = np.zeros(2)

    def control(self, x_hat: FloatArray, k: int) -> tuple[FloatArray, dict[str, object]]:
        y = float(C_OUT @ x_hat)
        d = y - float(C_OUT @ self.x_model)
        w = float(self.w[k])
        r_traj = w - self.alpha ** np.arange(self.Np + 1) * (w - y)
        x_ref = np.zeros((self.Np + 1, 2))
        x_ref[:, 1] = r_traj - d  # only the model output is weighted
        A, B = lti_sequence(self.A, self.B, self.Np)
        W = np.diag([0.0, 1.0])
        qp = condense(
            A,
            B,
            self.x_model,
            self.q * W,
            self.r,
            self.S * W,
            x_ref=x_ref,
            u_ref=np.array([(w - d) / self.dc]),
            u_min=self.u_min,
            u_max=self.u_max,
        )
        res = solve_box_qp(qp.H, qp.g, qp.lb, qp.ub, self.method)
        if not res.ok:
            raise EmpcError(f"receding: QP at step {k} not solved ({res.status.name})")
        u = res.u[:1]
        self.x_model = self.A @ self.x_model + self.B @ u
        step = StepResult(u, res.status, qp.cost(res.u), res.solve_time_s)
        return u, step.record(
            y_pred=qp.states(res.u)[:, 1] + d, u_plan=res.u, r_traj=r_traj, disturbance=d
        )


def setpoint(run_cfg: dict[str, Any]) -> FloatArray:
    """Set-point per step: 0, then ``setpoint`` from step ``setpoint_step_k`` on."""
    steps = int(run_cfg["steps"])
    w = np.zeros(steps)
    w[int(run_cfg["setpoint_step_k"]) :] = run_cfg["setpoint"]
    return w


def run(config: dict[str, Any], hooks: list[StepHook] | None = None) -> Trace:
    """The Figure 2.1 closed loop; returns the trace (not yet written)."""
    plant_cfg, model_cfg, ctl, run_cfg = (
        config[k] for k in ("plant", "model", "controller", "run")
    )
    steps, seed, ts = int(run_cfg["steps"]), int(run_cfg["seed"]), ctl["sample_time_s"]
    if steps <= 0 or int(ctl["horizon"]) <= 0:
        raise EmpcError("receding: run.steps and controller.horizon must be positive")
    if not 0 <= int(config["figure"]["step_k"]) < steps - 1:
        raise EmpcError(f"receding: figure.step_k must lie in [0, {steps - 2}]")
    plant = LagPlant(*two_lags(plant_cfg["gain"], plant_cfg["tau1_s"], plant_cfg["tau2_s"], ts))
    A_m, B_m = two_lags(model_cfg["gain"], model_cfg["tau1_s"], model_cfg["tau2_s"], ts)
    w = setpoint(run_cfg)
    mpc = RecedingMPC(A_m, B_m, model_cfg["gain"], ctl, w)
    rng = np.random.default_rng(seed)
    res = simulate(plant, mpc, np.array(plant_cfg["x0"], dtype=float), steps, rng, None, hooks)
    trace = Trace(
        experiment="receding",
        case="horizon",
        config=config,
        seed=seed,
        t=np.arange(steps) * ts,
        t_units="s",
        x=Signal(res.x, ["x1", "x2"], ["1", "1"]),
        u=Signal(res.u, ["u"], ["1"]),
        y=Signal(res.y, ["y"], ["1"]),
        extra={"setpoint": Signal(w, ["w"], ["1"])},
        groups={"controller": res.rec.group("controller")},
    )
    trace.metrics = receding_metrics(trace)
    return trace


def receding_metrics(trace: Trace) -> dict[str, float | int]:
    """Tracking and prediction statistics of the Figure 2.1 run."""
    y, w = trace.y.values[:, 0], trace.extra["setpoint"].values[:, 0]
    ctl = trace.groups["controller"]
    err = np.abs(y - w)
    outside = np.flatnonzero(err > 0.02 * max(float(np.max(np.abs(w))), 1e-12))
    one_step = ctl["y_pred"][:-1, 0] - y[1:]  # y_{k+1} predicted at k minus the measured one
    return {
        "settling_step_2pct": int(outside[-1] + 1) if outside.size else 0,
        "overshoot": float(np.max(y - w[-1])),
        "final_error": float(y[-1] - w[-1]),
        "max_abs_u": float(np.max(np.abs(trace.u.values))),
        "rms_one_step_prediction_error": float(np.sqrt(np.mean(one_step**2))),
        "median_solve_time_s": float(np.median(ctl["solve_time_s"])),
    }

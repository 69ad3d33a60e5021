"""Run wiring of chapter 4: PE-MPC with RLS on the FIR plant (4.3) and the scalar plant (4.4).

The controller needs ``y_k`` for its RLS; the loop stays generic: :class:`MeasurementTap`
wraps the plant and hands each measurement to the controller before ``control`` is called.

Trace (case ``<model>-<scenario>``, t in steps): ``u``, ``y``, ``x`` / ``x_hat`` (FIR: the
past inputs; state space: ``x``), ``setpoint``; ``controller/`` status (QP status of the
applied solution, 0 optimal), cost (J of (4.31a)/(4.32)/(4.33a) incl. constant),
solve_time_s (wall time of the whole PE-MPC step: RLS, coefficients, all QPs);
``adaptation/`` theta_hat, theta_true, theta_model, model_update (1 at update steps);
``estimator/`` gain and P of the steady-state Kalman filter (Kalman cases only);
``pe/`` per step:

- alpha, beta, gamma (NaN during warm-up), roots (low, high; NaN where none)
- case_code: :class:`~empc_cli.control.pe.SignCase` (0 warm-up, 1 everything feasible,
  2 outside the roots, 3 between the roots, 4 empty, 5 half line), decided to the margin
  of :data:`~empc_cli.control.pe.DECISION_RTOL`
- active: 0 one QP over the whole box, 1 upper-root QP chosen, 2 lower-root QP chosen (in
  case 3, the half of the interval u_k lies in)
- binding: 1 if u_k lies on a PE root; n_qp: QPs solved; lags: regressor entries the exact
  test used (lag-growth rule while D is not PD)
- status_upper / status_lower: QP status of each branch, -1 when not solved
- fallback: 1 when the PE set within the bounds was empty and u_k = u_{k-P} was applied
  (Theorem 4.2.2)
- u_upper / u_lower: first move of the upper / lower branch QP (NaN when that branch was
  not solved or failed; the chosen u_k is the one with the lower cost)
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np
from numpy.typing import NDArray

from empc_cli.control.pe import einsum_no_blas
from empc_cli.core.loop import StepHook, simulate
from empc_cli.core.trace import Signal, Trace
from empc_cli.errors import EmpcError
from empc_cli.estimation.kalman import KalmanFilter
from empc_cli.estimation.rls import RLS

from .adaptive_mpc import (
    AdaptivePEMPC,
    OutputMPC,
    PESettings,
    arma_model,
    fir_model,
)
from .plants import FIRPlant, ScalarPlant
from .scenarios import case_name, scenario_params

FloatArray = NDArray[np.float64]


def setpoint_schedule(p: dict[str, Any]):
    """Piecewise-constant set-point plus an optional sinusoid from ``sine_start``."""
    times = [int(t) for t in p["setpoint_times"]]  # sorted (bisect: np.searchsorted, right)
    values = np.asarray(p["setpoint_values"], dtype=float)
    start = int(p.get("sine_start", -1))
    amp, period = float(p.get("sine_amplitude", 0.0)), float(p.get("sine_period", 1.0))

    def y_s(k: int) -> float:
        base = values[bisect.bisect_right(times, k) - 1]
        if 0 <= start <= k:
            return float(base + amp * np.sin(2 * np.pi * (k - start) / period))
        return float(base)

    return y_s


class MeasurementTap:
    """Plant wrapper that passes each measurement to the controller's RLS."""

    def __init__(self, plant: Any, controller: AdaptivePEMPC) -> None:
        self.plant, self.controller = plant, controller

    def measure(self, x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        y = self.plant.measure(x, k, rng)
        self.controller.observe(y)
        return y

    def step(self, x: FloatArray, u: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
        return self.plant.step(x, u, k, rng)


class SteadyStateKF:
    """Linear Kalman filter (5.13)-(5.16) on the steady-state gain of the current model.

    ``P`` is the stationary a-posteriori covariance ``(I - K C) P_DARE`` of that model.
    """

    def __init__(self, kf: KalmanFilter) -> None:
        self.kf = kf
        self._refresh()

    def _refresh(self) -> None:
        kf = self.kf
        self.gain, prior = kf.steady_state()  # one DARE for the gain and P
        # einsum, not matmul: no BLAS (same numbers on every CPU, control/pe.py)
        self.P = einsum_no_blas(
            "ij,jk->ik",
            np.eye(prior.shape[0]) - einsum_no_blas("ij,jk->ik", self.gain, kf.C),
            prior,
        )

    @property
    def x_hat(self) -> FloatArray:
        return self.kf.x_hat

    def set_model(self, A: FloatArray, B: FloatArray) -> None:
        """New model: recompute the DARE gain (section 4.4.1)."""
        self.kf.A, self.kf.B = A, B
        self._refresh()

    def update(self, y: FloatArray) -> None:
        kf = self.kf
        innovation = np.atleast_1d(y) - einsum_no_blas("ij,j->i", kf.C, kf.x_hat)
        kf.x_hat = kf.x_hat + einsum_no_blas("ij,j->i", self.gain, innovation)

    def predict(self, u: FloatArray) -> None:
        kf = self.kf
        kf.x_hat = einsum_no_blas("ij,j->i", kf.A, kf.x_hat) + einsum_no_blas(
            "ij,j->i", kf.B, np.atleast_1d(u)
        )


def _fir_regressor(n: int):
    def phi(u: list[float], y: list[float]) -> FloatArray:  # [u_{k-1}, ..., u_{k-N}]
        past = u[: -n - 1 : -1]  # the last n inputs, newest first (no copy of the history)
        return np.array(past + [0.0] * (n - len(past)))

    return phi


def _arma_regressor(u: list[float], y: list[float]) -> FloatArray | None:
    """(4.35): [y_{k-1}, u_{k-1}]; none at k = 0."""
    return np.array([y[-2], u[-1]]) if u else None


def build(config: dict[str, Any]):
    """Plant, controller, estimator, initial state and parameters of one case."""
    model = config["run"]["model"]
    p = scenario_params(config)
    mpc = OutputMPC(p["horizon"], p["Q"], p["R"], bool(p["delta_u"]), bool(p["delta_u_first"]))
    n_theta = len(p["rls_theta0"])
    rls = RLS(p["rls_theta0"], float(p["rls_P0"]) * np.eye(n_theta))
    pe = PESettings(
        int(p["P"]), int(p["n_lags"]), float(p["rho0"]), p["pe_regressor"], p["pe_signal"]
    )
    estimator = None
    if model == "fir":
        plant = FIRPlant(p["change_steps"], p["thetas"], p["var_v"])
        model_of, regressor, x0 = fir_model, _fir_regressor(n_theta), np.array(p["x0"])
        on_update = None
    else:
        plant = ScalarPlant(p["A"], p["B"], p["var_w"], p["var_v"])
        model_of, regressor, x0 = arma_model, _arma_regressor, np.array([p["x0"]])
        on_update = None
        if p["estimator"] == "kalman":
            A, B, C = arma_model(p["theta_model0"])
            estimator = SteadyStateKF(
                KalmanFilter(A, B, C, p["kf_Q_w"], p["kf_R_v"], [p["x_hat0"]], [[p["kf_P0"]]])
            )
            on_update = lambda theta: estimator.set_model(*arma_model(theta)[:2])  # noqa: E731
        elif p["estimator"] != "none":
            raise EmpcError(f"estimator must be 'none' or 'kalman', got {p['estimator']!r}")
    controller = AdaptivePEMPC(
        mpc,
        model_of,
        rls,
        regressor,
        p["theta_model0"],
        p["update_every"],
        bool(p["reset_on_update"]),
        setpoint_schedule(p),
        p["u_min"],
        p["u_max"],
        pe,
        on_model_update=on_update,
        qp_method=config["run"]["qp_method"],
    )
    x0 = x0.astype(float)
    x0[0] += float(config["run"]["x0_perturbation"])  # 0 but in the -perturbed cases
    return plant, controller, estimator, x0, p


def run(config: dict[str, Any], hooks: list[StepHook] | None = None) -> Trace:
    """One closed-loop PE-MPC run; returns the trace (not yet written)."""
    from .metrics import pe_metrics

    plant, controller, estimator, x0, p = build(config)
    steps, seed = int(p["steps"]), int(config["run"]["seed"])
    rng = np.random.default_rng(seed)
    res = simulate(MeasurementTap(plant, controller), controller, x0, steps, rng, estimator, hooks)
    ctl = res.rec.group("controller")
    pe = {k[3:]: v for k, v in ctl.items() if k.startswith("pe.")}
    ad = {k[3:]: v for k, v in ctl.items() if k.startswith("ad.")}
    ad["theta_true"] = np.array([plant.theta(k) for k in range(steps)])
    groups = {
        "controller": {k: ctl[k] for k in ("status", "cost", "solve_time_s")},
        "pe": pe,
        "adaptation": ad,
    }
    if estimator is not None:
        groups["estimator"] = res.rec.group("estimator")
    fir = config["run"]["model"] == "fir"
    n = res.x.shape[1]
    x_names = [f"u_lag{i + 1}" for i in range(n)] if fir else ["x"]
    trace = Trace(
        experiment="pe-mpc",
        case=case_name(config),
        config=config,
        seed=seed,
        t=np.arange(steps, dtype=float),
        t_units="step",
        u=Signal(res.u, ["u"], ["1"]),
        y=Signal(res.y, ["y"], ["1"]),
        x=Signal(res.x, x_names, ["1"] * n),
        x_hat=Signal(res.x_hat, x_names, ["1"] * n),
        extra={"setpoint": Signal(ctl["setpoint"], ["y_s"], ["1"])},
        groups=groups,
    )
    trace.metrics = pe_metrics(trace)
    return trace

"""Run wiring of chapter 3: AUV plant (3.1)-(3.19), EKF, MPC C1-C6, one closed loop.

Per step (empc_cli.core.loop.simulate): altimeter y_k = kappa_k + eta_k (3.17) with eta from
the run's Generator (``run.seed``); EKF update; MPC (section 3.3); the plant integrates
(3.1)-(3.19) with RK4 (``run.substeps``) holding beta_k and the floor noise xi_k over the
0.2 s step, the earth-fixed pose (3.2) alongside; EKF prediction. xi is one fixed sequence
drawn from ``[floor].floor_seed``, the same for every run (section 3.3). Initial state: trim
with kappa_0 = ``run.offset_m``; the earth frame has its origin at the release point with
theta*(0) = 0, so theta_c(0) = theta(0) = 0.

Trace (docs/trace-format.md): ``x`` [u, w, q, theta, kappa, x_f], ``u`` = beta (rad), ``y`` =
kappa_measured (m), ``x_hat`` (6 columns, u = u0), ``position`` (x_c, z_c, theta_c; z down),
``controller/`` (the MPC's per-step info, see empc_cli.studies.auv.mpc), ``estimator/``
(``P`` (T, 6, 6) and ``gain`` (T, 6, 1) with zero u row and column, ``step_time_s`` = time of
the EKF work that produced x_hat_k: predict(beta_{k-1}) + update(y_k)). With ``run.estimator
= "true"`` the controller gets the true state, x_hat = x and there is no ``estimator/``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.core.loop import Recorder, StepHook, simulate
from empc_cli.core.runner import for_metrics_only
from empc_cli.core.trace import Signal, Trace
from empc_cli.errors import EmpcError
from empc_cli.estimation.ekf import ExtendedKalmanFilter

from . import CONTROLLERS, ESTIMATORS, NONLINEAR_CONTROLLER
from . import model as auv
from .cases import case_name, steps_of
from .metrics import auv_metrics, transient_steps

Array = NDArray[np.float64]

STATE_UNITS = ["m/s", "m/s", "rad/s", "rad", "m", "rad/s"]
POSITION_UNITS = ["m", "m", "rad"]


@dataclass(frozen=True)
class RunSettings:
    """The [run] table."""

    offset_m: float
    duration_s: float
    substeps: int
    estimator: str
    seed: int

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> RunSettings:
        """Read and check [run]; EmpcError naming the key when it is missing or bad."""
        table = _table(spec, "run", cls.__dataclass_fields__)
        offset, duration = table["offset_m"], table["duration_s"]
        for name, value in (("offset_m", offset), ("duration_s", duration)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise EmpcError(f"run.{name} must be a positive number, got {value!r}")
        for name in ("substeps", "seed"):
            value = table[name]
            if isinstance(value, bool) or not isinstance(value, int):
                raise EmpcError(f"run.{name} must be an integer, got {value!r}")
        if table["substeps"] < 1:
            raise EmpcError(f"run.substeps must be at least 1, got {table['substeps']}")
        if table["estimator"] not in ESTIMATORS:
            raise EmpcError(
                f"run.estimator must be one of {', '.join(ESTIMATORS)}, got {table['estimator']!r}"
            )
        return cls(
            float(offset), float(duration), table["substeps"], table["estimator"], table["seed"]
        )


@dataclass(frozen=True)
class EkfSettings:
    """The [ekf] table: diagonals over [w, q, theta, kappa, x_f]."""

    process_noise_var: tuple[float, ...]
    measurement_noise_var: float
    initial_estimate: tuple[float, ...]
    initial_covariance: tuple[float, ...]

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> EkfSettings:
        """Read and check [ekf]; EmpcError naming the key when it is missing or bad."""
        table = _table(spec, "ekf", cls.__dataclass_fields__)
        values: dict[str, Any] = {}
        for name in cls.__dataclass_fields__:
            shape = () if name == "measurement_noise_var" else (auv.N_STATES - 1,)
            try:
                array = np.asarray(table[name], dtype=float)
            except (TypeError, ValueError):
                array = np.array(np.nan)
            if array.shape != shape or not np.isfinite(array).all():
                what = "a finite number" if shape == () else "a list of 5 finite numbers"
                raise EmpcError(f"ekf.{name} must be {what}, got {table[name]!r}")
            if name != "initial_estimate" and not (array >= 0).all():
                raise EmpcError(f"ekf.{name} must be non-negative")
            values[name] = float(array) if shape == () else tuple(array.tolist())
        if not values["measurement_noise_var"] > 0:
            raise EmpcError("ekf.measurement_noise_var must be positive")
        return cls(**values)


def _table(spec: Mapping[str, Any], name: str, keys: Mapping[str, Any]) -> Mapping[str, Any]:
    table = spec.get(name)
    if not isinstance(table, Mapping):
        raise EmpcError(f"spec is missing table [{name}]")
    for key in keys:
        if key not in table:
            raise EmpcError(f"spec is missing {name}.{key}")
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise EmpcError(f"spec has unknown key {name}.{unknown[0]}")
    return table


class AuvPlant:
    """RK4 plant (3.1)-(3.19) with the earth-fixed pose (3.2), logged per step in ``position``."""

    def __init__(self, p: auv.AuvParams, dt: float, substeps: int, xi: Array) -> None:
        self.p, self.dt, self.substeps, self.xi = p, dt, substeps, xi
        self.pose = np.zeros(3)  # x_c, z_c, theta_c
        self.position = np.full((xi.size, 3), np.nan)
        from . import functions

        # rk4_step_with_position as a CasADi function (studies/auv/model_casadi.py; the numpy
        # one is its oracle), compiled C where `empc warm` built it (functions.compiled:
        # loaded without CasADi when indexed)
        self._rk4 = functions.Evaluator(functions.compiled("plant_step", p, dt, substeps))

    def measure(self, x: Array, k: int, rng: np.random.Generator) -> Array:
        """y_k = kappa_k + eta_k (3.17)."""
        return np.array([auv.measure(x, auv.altimeter_noise(rng, None, self.p))])

    def step(self, x: Array, u: Array, k: int, rng: np.random.Generator) -> Array:
        """x_{k+1}: beta_k and xi_k held over the step; logs the pose at step k first."""
        self.position[k] = self.pose
        out = self._rk4(x, self.pose, u[0], self.xi[k])
        self.pose = out[auv.N_STATES :]
        return out[: auv.N_STATES]


class AuvEkf:
    """EKF (5.19)-(5.26) on z = [w, q, theta, kappa, x_f], u held at u0, shown as 6 states.

    Model: Euler step (3.27) of (3.19a) with zero disturbance plus additive process noise,
    z+ = f_d([u0, z], beta)[1:] + w_k, w_k ~ N(0, Q_w); y = kappa + v, v ~ N(0, R_v).
    Jacobian: I + delta A[1:, 1:] with the analytic A of ``models.auv.jac_x``. With
    ``compiled`` (the default) each of update and predict is one call of a CasADi function
    (``auv_casadi.ekf_update`` / ``ekf_predict``: the equations of ``estimation.ekf`` on the
    compiled model, CasADi's derivative of the same expression); ``compiled=False`` runs
    :class:`~empc_cli.estimation.ExtendedKalmanFilter` on the numpy model, its test oracle.
    """

    def __init__(self, p: auv.AuvParams, dt: float, s: EkfSettings, compiled: bool = True) -> None:
        self.u0 = p.surge_speed_m_s
        n = auv.N_STATES - 1
        c = auv.MEASUREMENT_MATRIX[None, 1:]

        def full(z: Array) -> Array:
            return np.concatenate(([self.u0], z))

        def f(z: Array, u: Array, w: Array) -> Array:
            return auv.euler_step(full(z), u[0], dt, p)[1:] + w

        def jac_f_x(z: Array, u: Array, w: Array) -> Array:
            return np.eye(n) + dt * auv.jac_x(full(z), u[0], p)[1:, 1:]

        def jac_f_w(z: Array, u: Array, w: Array) -> Array:
            return np.eye(n)

        def h(z: Array, v: Array) -> Array:
            return c @ z + v

        def jac_h_x(z: Array, v: Array) -> Array:
            return c

        def jac_h_v(z: Array, v: Array) -> Array:
            return np.eye(1)

        self._ekf = ExtendedKalmanFilter(
            f,
            h,
            jac_f_x,
            jac_f_w,
            jac_h_x,
            jac_h_v,
            np.diag(s.process_noise_var),
            [[s.measurement_noise_var]],
            s.initial_estimate,
            np.diag(s.initial_covariance),
        )
        self._update = self._predict = None
        if compiled:
            from . import functions  # (CasADi's functions, compiled)

            update = (tuple(c[0]), float(s.measurement_noise_var))
            predict = (p, dt, tuple(s.process_noise_var))
            self._update = functions.Evaluator(functions.compiled("ekf_update", *update))
            self._predict = functions.Evaluator(functions.compiled("ekf_predict", *predict))
        self.step_time_s = 0.0  # predict(beta_{k-1}) + update(y_k)

    @property
    def x_hat(self) -> Array:
        return np.concatenate(([self.u0], self._ekf.x_hat))

    @property
    def P(self) -> Array:
        P = np.zeros((auv.N_STATES, auv.N_STATES))
        P[1:, 1:] = self._ekf.P
        return P

    @property
    def gain(self) -> Array:
        gain = np.zeros((auv.N_STATES, 1))  # zero u row (np.vstack's result, ~3x faster)
        gain[1:] = self._ekf.gain
        return gain

    def update(self, y: ArrayLike) -> None:
        t0 = time.perf_counter()
        ekf = self._ekf
        if self._update is None:
            ekf.update(y)
        elif math.isnan(y[0]):  # (5.23)-(5.26) skipped, gain zero, as ExtendedKalmanFilter
            # (one altimeter: y has one entry; math.isnan ~1.5 us less than np.isnan().any())
            ekf.gain = np.zeros_like(ekf.gain)
        else:
            n = ekf.x_hat.size
            out = self._update(ekf.x_hat, ekf.P.ravel(order="F"), y[0])
            ekf.x_hat, ekf.gain = out[:n], out[n + n * n :, None]
            ekf.P = out[n : n + n * n].reshape(n, n, order="F")
        self.step_time_s += time.perf_counter() - t0

    def predict(self, u: ArrayLike) -> None:
        t0 = time.perf_counter()
        ekf = self._ekf
        if self._predict is None:
            ekf.predict(u)
        else:
            n = ekf.x_hat.size
            out = self._predict(ekf.x_hat, ekf.P.ravel(order="F"), u[0])
            ekf.x_hat, ekf.P = out[:n], out[n:].reshape(n, n, order="F")
        self.step_time_s = time.perf_counter() - t0


def run(config: dict[str, Any], hooks: list[StepHook] | None = None) -> Trace:
    """One closed-loop run of the configured controller and offset; the trace, not yet written."""
    # the controllers (scipy.linalg, the QP solvers): imported by a run, not by 'empc list'
    from .mpc import AuvMpc, MpcSettings
    from .nmpc import AuvNmpc, SqpSettings

    try:
        p = auv.AuvParams.from_spec(config)
        mpc_settings = MpcSettings.from_spec(config)
    except ValueError as error:
        raise EmpcError(f"bad AUV spec: {error}") from None
    rs = RunSettings.from_spec(config)
    dt = mpc_settings.sample_time_s
    steps = steps_of(config)
    if steps < 1:
        raise EmpcError(f"run.duration_s must cover at least one {dt} s step")
    xi = auv.floor_noise(np.random.default_rng(p.floor_seed), steps, dt)
    plant = AuvPlant(p, dt, rs.substeps, xi)
    x0, _ = auv.trim(p)
    x0[auv.KAPPA] = rs.offset_m
    all_hooks = list(hooks or ())
    estimator = None
    if rs.estimator == "ekf":
        ekf = estimator = AuvEkf(p, dt, EkfSettings.from_spec(config))

        def record_ekf_time(k: int, rec: Recorder) -> None:
            rec.put("estimator/step_time_s", k, ekf.step_time_s)

        all_hooks.insert(0, record_ekf_time)
    controller: AuvMpc | AuvNmpc
    if mpc_settings.controller == NONLINEAR_CONTROLLER:
        nmpc = _table(config, "nmpc", SqpSettings.__dataclass_fields__)
        try:
            sqp = SqpSettings(int(nmpc["max_iterations"]), float(nmpc["step_tol_rad"]))
        except ValueError as error:
            raise EmpcError(f"bad AUV spec: {error}") from None
        controller = AuvNmpc(p, mpc_settings, sqp)
    else:
        controller = AuvMpc(p, mpc_settings)
    rng = np.random.default_rng(rs.seed)
    res = simulate(plant, controller, x0, steps, rng, estimator, all_hooks)
    names = list(auv.STATE_NAMES)
    groups = {"controller": res.rec.group("controller")}
    # cond(H) of every step, after the loop in one batch (a diagnostic the control does
    # not need: studies/auv/mpc.py); its time spread evenly over the steps. A run made for
    # its metrics alone (a sweep row) takes it over the transient only, where the metrics
    # read it (NaN after; the same metrics).
    t_cond = time.perf_counter()
    t = dt * np.arange(steps)
    transient = transient_steps(t, res.x[:, auv.KAPPA]) if for_metrics_only() else None
    groups["controller"]["cond_hessian"] = controller.hessian_conditions(transient)
    groups["controller"]["cond_time_s"] = np.full(steps, (time.perf_counter() - t_cond) / steps)
    if estimator is not None:
        groups["estimator"] = res.rec.group("estimator")
    trace = Trace(
        experiment="auv",
        case=case_name(mpc_settings.controller, rs.offset_m),
        config=config,
        seed=rs.seed,
        t=t,
        t_units="s",
        x=Signal(res.x, names, STATE_UNITS),
        u=Signal(res.u, ["beta"], ["rad"]),
        y=Signal(res.y, ["kappa_measured"], ["m"]),
        x_hat=Signal(res.x_hat, names, STATE_UNITS),
        extra={"position": Signal(plant.position, list(auv.POSITION_NAMES), POSITION_UNITS)},
        groups=groups,
    )
    trace.metrics = auv_metrics(trace)
    return trace


BENCH_CONTROLLERS = (*CONTROLLERS, NONLINEAR_CONTROLLER)
BENCH_FIELDS = ("linearise_time_s", "assemble_time_s", "cond_time_s", "solve_time_s")


def benchmark(config: dict[str, Any], controllers: tuple[str, ...] = BENCH_CONTROLLERS) -> str:
    """Per-step median times of closed loops of ``config`` (its offset, duration, estimator)
    for each controller, as a printable table: the parts of the controller step, the EKF
    step (predict + update), the whole controller step (median and max), the ratio
    (whole step) / (solver call), and cond(H), computed after the loop in one batch (not
    part of the step), per step. For C7 the parts are summed over its SQP iterations
    (``search`` = its line-search cost evaluations)."""
    header = (
        f"{'':<4}{'linearise':>10}{'assemble':>10}{'solve':>9}{'search':>9}"
        f"{'EKF':>8}{'step':>9}{'max step':>10}{'step/solve':>11}{'cond(H)':>9}"
    )
    lines = [
        f"median per step in microseconds over {steps_of(config)} steps from "
        f"{config['run']['offset_m']:g} m, estimator {config['run']['estimator']}, "
        f"QP solver {config['mpc']['qp_solver']}; cond(H): after the loop, per step",
        header,
    ]
    for controller in controllers:
        trace = run({**config, "mpc": {**config["mpc"], "controller": controller}})
        ctl = trace.groups["controller"]
        med = {name: float(np.median(ctl[name])) * 1e6 for name in BENCH_FIELDS}
        search = ctl.get("line_search_time_s")
        search_us = float(np.median(search)) * 1e6 if search is not None else float("nan")
        step = float(np.median(ctl["step_time_s"])) * 1e6
        step_max = float(np.max(ctl["step_time_s"])) * 1e6
        ekf = trace.groups.get("estimator", {}).get("step_time_s")
        ekf_us = float(np.median(ekf)) * 1e6 if ekf is not None else float("nan")
        solve = med["solve_time_s"]
        lines.append(
            f"{controller:<4}{med['linearise_time_s']:>10.1f}{med['assemble_time_s']:>10.1f}"
            f"{solve:>9.1f}{search_us:>9.1f}{ekf_us:>8.1f}"
            f"{step:>9.1f}{step_max:>10.1f}{step / solve:>11.2f}{med['cond_time_s']:>9.1f}"
        )
    from .model_casadi import QP_KERNEL  # CasADi: imported by the runs

    lines.append(f"condensed QP of C3-C7: {QP_KERNEL}")
    return "\n".join(lines)

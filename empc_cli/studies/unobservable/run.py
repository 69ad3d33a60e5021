"""Run wiring of section 5.4: plant (5.61), EKF, UKF or particle filter, NMPC (2.16).

The NMPC evaluates its cost and adjoint gradient with :func:`nmpc_cost_and_grad`: the
rollout of (5.61) without noise and :func:`empc_cli.control.nmpc.cost_and_adjoint`, compiled
together (numba, cached); ``ShootingNMPC.cost_and_grad`` runs the same source in Python and is
the reference (tests/test_unobservable.py).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numba import njit

from empc_cli.control.nmpc import ShootingNMPC, cost_and_adjoint
from empc_cli.core.loop import StepHook, simulate
from empc_cli.core.trace import Signal, Trace
from empc_cli.errors import EmpcError
from empc_cli.estimation import (
    AugmentedUKF,
    CompiledEkf,
    CompiledUkf,
    ExtendedKalmanFilter,
    ParticleFilter,
)
from empc_cli.estimation.jitable import predicted_covariance, update_equations
from empc_cli.estimation.ukf import points_to_propagate, predicted_moments, unscented_update

from . import FILTERS, model
from .metrics import unobservable_metrics

Filter = CompiledEkf | ExtendedKalmanFilter | CompiledUkf | AugmentedUKF | ParticleFilter


@njit(cache=True)
def nmpc_cost_and_grad(
    flat_u: np.ndarray, x0: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray
) -> tuple[float, np.ndarray]:
    """``ShootingNMPC.cost_and_grad`` of the noise-free (5.61) (m = 1), compiled."""
    horizon, n = flat_u.size, x0.size
    U = flat_u.reshape(horizon, 1)
    zero_w = np.zeros(n)  # noise replaced by its zero mean (2.16b)
    X = np.empty((horizon + 1, n))
    A = np.empty((horizon, n, n))
    B = np.empty((horizon, n, 1))
    X[0] = x0
    for j in range(horizon):
        X[j + 1] = model.f(X[j], U[j], zero_w)
        A[j], B[j] = model.jac_f_x(X[j], U[j], zero_w), model.jac_f_u(X[j], U[j])
    return cost_and_adjoint(X, U, A, B, Q, R, S)


@njit(cache=True)
def ekf_update(
    x: np.ndarray, P: np.ndarray, y: np.ndarray, R_v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The EKF's update (5.23)-(5.26) of (5.61b) in one compiled call: ``update_equations``
    with the Jacobians of ``model`` (the generic :class:`ExtendedKalmanFilter`'s numbers)."""
    v0 = np.zeros(1)
    innovation = y - model.h(x, v0)
    C, L = model.jac_h_x(x, v0), model.jac_h_v(x, v0)
    return update_equations(x, P, innovation, C, L, R_v, np.eye(x.size))


@njit(cache=True)
def ekf_predict(
    x: np.ndarray, P: np.ndarray, u: np.ndarray, Q_w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The EKF's prediction (5.20)-(5.22) of (5.61a) in one compiled call."""
    w0 = np.zeros(x.size)
    A, G = model.jac_f_x(x, u, w0), model.jac_f_w(x, u, w0)
    return model.f(x, u, w0), predicted_covariance(A, P, G, Q_w)


@njit(cache=True)
def ukf_update(
    x: np.ndarray,
    P: np.ndarray,
    X_x: np.ndarray,
    X_v: np.ndarray,
    y: np.ndarray,
    Wm: np.ndarray,
    Wc: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The UKF's update (5.37)-(5.43) of (5.61b) in one compiled call (:class:`CompiledUkf`):
    h of the kept points, then ``unscented_update``."""
    return unscented_update(x, P, X_x, model.h(X_x, X_v), y, Wm, Wc)  # (5.37): h(X^x, X^v)


@njit(cache=True)
def ukf_predict(
    x: np.ndarray,
    P: np.ndarray,
    u: np.ndarray,
    Q_w: np.ndarray,
    R_v: np.ndarray,
    Wm: np.ndarray,
    Wc: np.ndarray,
    gamma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, float]:
    """The UKF's prediction (5.31)-(5.36) of (5.61a) in one compiled call: the augmented
    points, f of their x and w blocks (all rows at once: (5.61) is elementwise), the mean and
    the symmetrised covariance; with the propagated x rows and the v rows, kept for the
    update, and the draw's status (``estimation.ukf.augmented_sigma_points``)."""
    X_x, X_w, rows, X_v, status, jitter = points_to_propagate(x, P, Q_w, R_v, gamma)
    F = model.f(X_x, u, X_w)  # (5.34), all rows at once
    mean, cov, X_next = predicted_moments(F, rows, Wm, Wc)  # (5.35), (5.36)
    return mean, cov, X_next, X_v, status, jitter


class _TimedFilter:
    """Delegates to a filter and records the wall time of each update + predict pair."""

    def __init__(self, inner: Filter) -> None:
        self.inner = inner
        self.step_time_s: list[float] = []
        self._t_update = 0.0

    def __getattr__(self, name: str) -> Any:  # x_hat, P, gain
        return getattr(self.inner, name)

    def update(self, y: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.inner.update(y)
        self._t_update = time.perf_counter() - t0

    def predict(self, u: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.inner.predict(u)
        self.step_time_s.append(self._t_update + time.perf_counter() - t0)


def make_filter(
    est: dict[str, Any], seed: int = 0, compiled_ekf: bool = True, compiled_ukf: bool = True
) -> Filter:
    """The configured filter; `seed` (run.seed) seeds the particle filter's own stream. The
    EKF's and the UKF's update and predict are each one compiled call (:func:`ekf_update`,
    :func:`ekf_predict`, :func:`ukf_update`, :func:`ukf_predict`); ``compiled_ekf=False``:
    the generic :class:`ExtendedKalmanFilter` on the same model, ``compiled_ukf=False``: the
    numpy :class:`AugmentedUKF`, their test references."""
    x0 = np.array([est["x_hat0"]])
    P0 = np.array([[est["P0"]]])
    Q_w, R_v = np.array([[est["Q_w"]]]), np.array([[est["R_v"]]])
    if est["filter"] == "ekf" and compiled_ekf:  # eqs (5.19)-(5.26)
        ekf_update(x0, P0, np.zeros(1), R_v)  # compile or load outside the timed steps
        ekf_predict(x0, P0, np.zeros(1), Q_w)
        return CompiledEkf(
            lambda x, P, y: ekf_update(x, P, y, R_v),
            lambda x, P, u: ekf_predict(x, P, u, Q_w),
            x0,
            P0,
            n_y=1,
        )
    if est["filter"] == "ekf":
        return ExtendedKalmanFilter(
            model.f,
            model.h,
            model.jac_f_x,
            model.jac_f_w,
            model.jac_h_x,
            model.jac_h_v,
            Q_w,
            R_v,
            x0,
            P0,
        )
    ukf_weights = {"alpha": est["ukf_alpha"], "beta": est["ukf_beta"], "kappa": est["ukf_kappa"]}
    if est["filter"] == "ukf" and compiled_ukf:  # eqs (5.27)-(5.43), L = 3
        ukf = CompiledUkf(ukf_update, ukf_predict, Q_w, R_v, x0, P0, **ukf_weights)
        ukf.load(np.zeros(1))  # compile or load outside the timed steps
        return ukf
    if est["filter"] == "ukf":  # eqs (5.27)-(5.43), L = n + dim w + dim v = 3
        return AugmentedUKF(
            model.f,
            model.h,
            Q_w,
            R_v,
            x0,
            P0,
            **ukf_weights,
            vectorised=True,  # (5.61) is elementwise: all sigma points in one call
        )
    if est["filter"] == "pf":  # bootstrap PF, beyond the thesis (section 5.5 left it aside)
        return ParticleFilter(
            model.f,  # (5.61) is vectorised over particle rows as written
            model.h,
            Q_w,
            R_v,
            x0,
            P0,
            n_particles=int(est["pf_particles"]),
            resample_threshold=float(est["pf_resample_threshold"]),
            # its own stream: the plant's Generator (run.seed) draws the same noise in
            # the EKF, UKF and PF loops (common random numbers)
            rng=np.random.default_rng([seed, int(est["pf_stream"])]),
        )
    raise EmpcError(f"unknown filter {est['filter']!r} (choose from {', '.join(FILTERS)})")


def run(config: dict[str, Any], hooks: list[StepHook] | None = None) -> Trace:
    """One closed-loop run of the configured filter; returns the trace (not yet written)."""
    plant_cfg, ctl, run_cfg = config["plant"], config["controller"], config["run"]
    steps, seed = int(run_cfg["steps"]), int(run_cfg["seed"])
    if steps <= 0:
        raise EmpcError(f"run.steps must be positive, got {steps}")
    plant = model.UnobservablePlant(var_w=plant_cfg["var_w"], var_v=plant_cfg["var_v"])
    zero_w = np.zeros(1)
    nmpc = ShootingNMPC(
        f=lambda x, u: model.f(x, u, zero_w),  # noise replaced by its zero mean (2.16b)
        jac_x=lambda x, u: model.jac_f_x(x, u, zero_w),
        jac_u=model.jac_f_u,
        Q=ctl["q"],
        R=ctl["r"],
        S=ctl["terminal_weight"],
        horizon=int(ctl["horizon"]),
        u_min=ctl["u_min"],
        u_max=ctl["u_max"],
        cost_and_grad=lambda flat_u, x0: nmpc_cost_and_grad(flat_u, x0, *weights),
    )
    weights = (nmpc.Q, nmpc.R, nmpc.S)
    nmpc_cost_and_grad(nmpc.plan.ravel(), np.zeros(1), *weights)  # load outside timed steps
    estimator = _TimedFilter(make_filter(config["estimator"], seed))
    rng = np.random.default_rng(seed)
    res = simulate(plant, nmpc, np.array([plant_cfg["x0"]]), steps, rng, estimator, hooks)
    est_rec = res.rec.group("estimator")
    est_rec["step_time_s"] = np.array(estimator.step_time_s)
    ctl_rec = res.rec.group("controller")
    trace = Trace(
        experiment="unobservable",
        case=config["estimator"]["filter"],
        config=config,
        seed=seed,
        t=np.arange(steps, dtype=float),
        t_units="s",
        x=Signal(res.x, ["x"], ["1"]),
        u=Signal(res.u, ["u"], ["1"]),
        y=Signal(res.y, ["y"], ["1"]),
        x_hat=Signal(res.x_hat, ["x"], ["1"]),
        groups={
            "controller": {
                "cost": ctl_rec["cost"],
                "solve_time_s": ctl_rec["solve_time_s"],
                "status": ctl_rec["status"],
                "iterations": ctl_rec["iterations"],
            },
            "estimator": est_rec,
        },
    )
    trace.metrics = unobservable_metrics(trace)
    return trace

"""Model-evaluation benchmark of the AUV: numpy reference vs the CasADi model, interleaved.

    python benchmarks/bench_auv_model.py [REPEATS]

Per function, the numpy code of ``models.auv`` / ``control`` (the test oracle) and the
compiled CasADi function of ``model_casadi`` that replaces it at run time are called
in turn REPEATS times (default 2000) on the same inputs, so machine load hits both alike;
printed are the medians, their ratio, and the largest difference of the outputs:

- plant RK4 step with the pose, 4 substeps; numpy ``rk4_step_with_position``.
- LTV QP / held QP: what C3, C4 (C7 per SQP iteration) and C5, C6 build per step: H, g and
  the constant of the condensed QP (3.43); numpy ``ltv_along_plan`` / ``affine_at`` +
  ``condense``, against the one compiled call (``AuvMpc.condensed_qp``).
- EKF step: update (5.23)-(5.26) + prediction (5.20)-(5.22) of the AUV EKF
  (``runs.auv.AuvEkf``): ``ExtendedKalmanFilter`` on the numpy model against the two
  compiled calls.
- C7 cost J(U) along the rollout; numpy ``nonlinear_cost``.
Also the time to build the CasADi functions (once per process).
"""

import os
import sys
import time

import numpy as np

from empc_cli.control.condensed import condense
from empc_cli.core.runner import resolve_config
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv.mpc import AuvMpc, MpcSettings, affine_at, ltv_along_plan
from empc_cli.studies.auv.nmpc import nonlinear_cost
from empc_cli.studies.auv.run import AuvEkf, EkfSettings


def qp_data(qp) -> np.ndarray:
    return np.concatenate([qp.H.ravel(), qp.g, [qp.const]])


def ekf_step(ekf: AuvEkf) -> np.ndarray:
    ekf.update(np.array([20.0]))
    ekf.predict(np.array([0.1]))
    return np.concatenate([ekf.x_hat, ekf.P.ravel()])


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    config = resolve_config("auv", {})
    p, s = auv.AuvParams.from_spec(config), MpcSettings.from_spec(config)
    dt, Np = s.sample_time_s, s.horizon
    t0 = time.perf_counter()
    from empc_cli.studies.auv import model_casadi as ac  # imports CasADi

    t1 = time.perf_counter()
    plant = ac.Evaluator(ac.plant_step(p, dt, 4))
    Q = np.diag([0.0, 0.0, s.theta_weight, s.kappa_weight, 0.0])
    S = 2.0 * Q  # any weights: only the evaluation is timed
    cost = ac.Evaluator(ac.rollout_cost(p, dt, Np, tuple(map(tuple, Q)), tuple(map(tuple, S)), 1.0))
    ltv_mpc = AuvMpc(p, MpcSettings.from_spec({"mpc": {**config["mpc"], "controller": "C3"}}))
    held_mpc = AuvMpc(p, MpcSettings.from_spec({"mpc": {**config["mpc"], "controller": "C5"}}))
    ekf_compiled = AuvEkf(p, dt, EkfSettings.from_spec(config))
    t2 = time.perf_counter()
    ekf_numpy = AuvEkf(p, dt, EkfSettings.from_spec(config), compiled=False)
    R = s.input_weight

    rng = np.random.default_rng(0)
    x = np.array([1.2, 0.1, 0.02, 0.05, 30.0, 0.001])
    plan, pose = rng.uniform(-0.5, 0.5, Np), np.array([10.0, 2.0, 0.1])
    shifted = np.append(plan[:-1], 0.0)  # the controllers' shifted plan (3.35) ...
    ltv_mpc.plan = held_mpc.plan = np.append(0.1, plan[:-1])  # ... of this previous plan

    def numpy_qp(model, mpc: AuvMpc) -> np.ndarray:
        return qp_data(condense(model.A, model.B, x[1:], mpc.Q, R, mpc.S, c=model.c))

    cases = {
        "plant RK4 step": (
            lambda: np.concatenate(auv.rk4_step_with_position(x, pose, 0.1, 0.3, dt, 4, p)),
            lambda: plant(x, pose, 0.1, 0.3),
        ),
        "LTV QP": (
            lambda: numpy_qp(ltv_along_plan(x, shifted, p, dt)[0], ltv_mpc),
            lambda: qp_data(ltv_mpc.condensed_qp(x, R)),
        ),
        "held QP": (
            lambda: numpy_qp(affine_at(x, 0.1, p, dt, Np), held_mpc),
            lambda: qp_data(held_mpc.condensed_qp(x, R)),
        ),
        "EKF step": (lambda: ekf_step(ekf_numpy), lambda: ekf_step(ekf_compiled)),
        "C7 cost J(U)": (
            lambda: np.array([nonlinear_cost(x, plan, Q, S, 1.0, p, dt)]),
            lambda: cost(x, plan),
        ),
    }
    print(f"cores={os.cpu_count()}, numpy {np.__version__}, {repeats} interleaved calls each")
    print(f"import casadi {t1 - t0:.2f} s, build the functions {t2 - t1:.2f} s")
    print(f"{'':<17}{'numpy us':>10}{'CasADi us':>11}{'ratio':>8}{'max |diff|':>12}")
    for name, (reference, compiled) in cases.items():
        times = np.empty((repeats, 2))
        for k in range(repeats):
            a = time.perf_counter()
            reference()
            b = time.perf_counter()
            compiled()
            times[k] = b - a, time.perf_counter() - b
        diff = float(np.max(np.abs(np.asarray(reference()) - np.asarray(compiled()))))
        med = np.median(times, axis=0) * 1e6
        print(f"{name:<17}{med[0]:>10.1f}{med[1]:>11.1f}{med[0] / med[1]:>8.1f}{diff:>12.1e}")


if __name__ == "__main__":
    main()

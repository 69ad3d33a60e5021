"""Peer benchmark: the C7 AUV NMPC ported to do-mpc, against our C7 and C4, side by side.

    pip install -e '.[bench]'         # do-mpc (CasADi + IPOPT)
    python benchmarks/bench_peer.py [STATES]

Same problem as C7 (studies/auv/nmpc.py): the model is the Euler step (3.27) of the AUV
(3.19a) built from the numpy model's own expressions (models/auv_casadi.rates_sx), the
horizon Np, the stage cost z'Qz + R_c beta^2 on z = x[1:], the terminal cost z'Sz, and
|beta| <= beta_max; do-mpc solves it with IPOPT (exact Hessian, warm started from its
previous solution), C7 by its Gauss-Newton SQP. The states are the STATES (default 1000)
estimates x_hat of a C7 closed loop from 100 m; per state, the three controllers are called
in turn (interleaved, so machine load hits all three alike), each warm started along the
sequence as in a closed loop. Printed: per-step medians and the ratios do-mpc/C7 and
do-mpc/C4, and how far do-mpc's first move and cost are from C7's.
"""

import os
import sys
import time
import warnings

import numpy as np

from empc_cli.core.runner import resolve_config
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv import model_casadi as auv_casadi
from empc_cli.studies.auv.mpc import AuvMpc, MpcSettings
from empc_cli.studies.auv.nmpc import AuvNmpc, SqpSettings
from empc_cli.studies.auv.run import run

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # do-mpc's notices about optional features
    import casadi as ca
    import do_mpc


def dompc_controller(nmpc: AuvNmpc) -> do_mpc.controller.MPC:
    """do-mpc MPC of the C7 problem: discrete Euler model, l = z'Qz + R beta^2, m = z'Sz."""
    p, s = nmpc.p, nmpc.s
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(auv.N_STATES, 1))
    beta = model.set_variable("_u", "beta")
    model.set_rhs("x", x + s.sample_time_s * auv_casadi.rates_sx(x, beta, 0.0, p))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = s.horizon
    mpc.settings.t_step = s.sample_time_s
    mpc.settings.store_full_solution = False
    mpc.settings.supress_ipopt_output()
    z = x[1:]
    mpc.set_objective(
        lterm=ca.bilin(ca.DM(nmpc.Q), z, z) + nmpc.R * beta**2,
        mterm=ca.bilin(ca.DM(nmpc.S), z, z),
    )
    mpc.set_rterm(beta=0.0)
    mpc.bounds["lower", "_u", "beta"] = -s.beta_max_rad
    mpc.bounds["upper", "_u", "beta"] = s.beta_max_rad
    mpc.setup()
    mpc.x0 = auv.trim(p)[0]
    mpc.set_initial_guess()
    return mpc


def main() -> None:
    n_states = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    delta = resolve_config("auv", {})["mpc"]["sample_time_s"]
    overrides = {"run.offset_m": 100.0, "run.duration_s": n_states * delta}
    config = resolve_config("auv", {**overrides, "mpc.controller": "C7"})
    states = run(config).x_hat.values  # the 1000 states: estimates along a C7 closed loop
    p, s = auv.AuvParams.from_spec(config), MpcSettings.from_spec(config)
    sqp = SqpSettings(**config["nmpc"])
    c7 = AuvNmpc(p, s, sqp)
    c4 = AuvMpc(p, MpcSettings.from_spec({"mpc": {**config["mpc"], "controller": "C4"}}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        peer = dompc_controller(c7)
    times = np.empty((n_states, 3))
    beta_gap, cost_gap = np.empty(n_states), np.empty(n_states)
    for k, x_hat in enumerate(states):
        t0 = time.perf_counter()
        beta_peer = float(np.asarray(peer.make_step(x_hat.reshape(-1, 1))).ravel()[0])
        t1 = time.perf_counter()
        beta_c7 = float(c7.control(x_hat, k)[0][0])
        t2 = time.perf_counter()
        c4.control(x_hat, k)
        t3 = time.perf_counter()
        times[k] = t1 - t0, t2 - t1, t3 - t2
        plan_peer = np.asarray(peer.opt_x_num["_u", :, 0]).ravel()
        beta_gap[k] = abs(beta_peer - beta_c7)
        cost_gap[k] = c7.cost(x_hat, plan_peer) / c7.cost(x_hat, c7.plan) - 1.0
    med = np.median(times, axis=0) * 1e6
    print(f"cores={os.cpu_count()}, do-mpc {do_mpc.__version__}, casadi {ca.__version__}")
    print(f"{n_states} states of a C7 closed loop from 100 m, Np = {s.horizon}, interleaved")
    print(f"{'':<8}{'median us':>10}{'max us':>10}")
    for name, column, worst in zip(("do-mpc", "C7", "C4"), med, times.max(axis=0), strict=True):
        print(f"{name:<8}{column:>10.1f}{worst * 1e6:>10.1f}")
    print(f"do-mpc/C7 = {med[0] / med[1]:.2f}, do-mpc/C4 = {med[0] / med[2]:.2f}")
    print(
        f"|beta_do-mpc - beta_C7|: median {np.median(beta_gap):.1e} rad, max {beta_gap.max():.1e}; "
        f"J(do-mpc plan)/J(C7 plan) - 1: median {np.median(cost_gap):.1e}, "
        f"min {cost_gap.min():.1e}, max {cost_gap.max():.1e}"
    )


if __name__ == "__main__":
    main()

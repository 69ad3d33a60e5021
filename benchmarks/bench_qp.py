"""Benchmark the condensed-QP path on an AUV-sized problem: python benchmarks/bench_qp.py

A random stable-ish affine LTV model with n = 5 states, m = 1 input, Np = 30 (30 QP
variables, |u| <= 0.5, as the chapter 3 MPC), Q = diag(0, 0, 10, 1, 0), S the DARE solution
of the nominal model, R drawn per instance (state-dependent weight (3.34)). Each of the
200 instances has a new model, initial state and weight, i.e. new H and g; the initial
states span small to large offsets so that some optima have active bounds.

Reports median times to build the prediction matrices (3.42), condense (3.43), compute the
condition number, and to solve the QP with DAQP, Clarabel (new solver each call, and one
solver re-used through its ``update`` method), DAQP through one ``DaqpBoxQP`` for the box
(the AUV controllers' solver: every instance has a new H here, so this is its daqp.solve
path without the per-call copies and checks of ``solve_box_qp``), cvxpy built once with
Parameters (DPP) and cvxpy rebuilt every call, their agreement with DAQP, and the ratios.
Times are whatever the machine gives (2 cores here, shared); OPENBLAS_CORETYPE, if set, is
printed since it can slow numpy down, and the benchmark runs as is.
"""

import os
import time
from collections.abc import Callable

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from empc_cli.control.condensed import CondensedQP, cond_hessian, condense, prediction_matrices
from empc_cli.control.qp import (
    ClarabelBoxQP,
    CvxpyDppBoxQP,
    DaqpBoxQP,
    QPResult,
    solve_box_qp,
    solve_box_qp_cvxpy,
)

N, M, NP, DELTA, U_MAX, N_INSTANCES = 5, 1, 30, 0.2, 0.5, 200


def instances(seed: int = 0) -> tuple[list[CondensedQP], list[dict]]:
    """Condensed QPs of random LTV models around one stable nominal model."""
    rng = np.random.default_rng(seed)
    Ac = rng.standard_normal((N, N))
    Ac -= (np.linalg.eigvals(Ac).real.max() + 0.3) * np.eye(N)  # continuous-time stable
    bc = 20.0 * rng.standard_normal((N, M))  # input gain: median cond(H) ~3 (AUV: 1.2-8)
    A_nom, B_nom = expm(DELTA * Ac), DELTA * bc
    Q = np.diag([0.0, 0.0, 10.0, 1.0, 0.0])
    S = solve_discrete_are(A_nom, B_nom, Q, 150.0 * np.eye(M))
    qps, models = [], []
    for scale in np.geomspace(0.1, 60.0, N_INSTANCES):
        model = dict(
            A=A_nom + DELTA * 0.1 * rng.standard_normal((NP, N, N)),
            B=B_nom * (1.0 + 0.1 * rng.standard_normal((NP, N, M))),
            c=DELTA * 0.05 * rng.standard_normal((NP, N)),
            x0=scale * rng.standard_normal(N),
            Q=Q,
            R=150.0 + rng.uniform(0.0, 250.0),
            S=S,
        )
        models.append(model)
        qps.append(condense(**model, u_min=-U_MAX, u_max=U_MAX))
    return qps, models


def median_us(fn: Callable[[], object], repeat: int = 2000) -> float:
    """Median wall time of ``fn()`` in microseconds."""
    times = np.empty(repeat)
    for k in range(repeat):
        t0 = time.perf_counter()
        fn()
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def main() -> None:
    coretype = os.environ.get("OPENBLAS_CORETYPE", "(unset)")
    print(f"OPENBLAS_CORETYPE={coretype}, cores={os.cpu_count()}, numpy {np.__version__}")
    qps, models = instances()
    n_active = [
        int(np.sum(np.abs(solve_box_qp(q.H, q.g, q.lb, q.ub).u) > U_MAX - 1e-7)) for q in qps
    ]
    print(
        f"{N_INSTANCES} QPs with {qps[0].g.size} variables; instances with active bounds: "
        f"{sum(a > 0 for a in n_active)}, median / max active bounds when any: "
        f"{np.median([a for a in n_active if a] or [0]):.0f} / {max(n_active)}"
    )

    mdl = models[0]
    t_pred = median_us(lambda: prediction_matrices(mdl["A"], mdl["B"], mdl["c"]))
    t_cond = median_us(lambda: condense(**mdl, u_min=-U_MAX, u_max=U_MAX))
    t_kappa = median_us(lambda: cond_hessian(qps[0].H))
    t_np_cond = median_us(lambda: np.linalg.cond(qps[0].H, 2))
    print(f"\nprediction matrices Phi, Gamma, w (3.42): {t_pred:7.1f} us")
    print(f"condense (prediction + H, g, const)   : {t_cond:7.1f} us")
    print(f"cond_hessian (eigvalsh)               : {t_kappa:7.1f} us")
    print(f"np.linalg.cond (SVD)                  : {t_np_cond:7.1f} us")

    dpp = CvxpyDppBoxQP(qps[0].g.size)
    t0 = time.perf_counter()
    dpp.solve(qps[0].H, qps[0].g, qps[0].lb, qps[0].ub)
    t_dpp_first = time.perf_counter() - t0
    box = DaqpBoxQP(-U_MAX * np.ones(qps[0].g.size), U_MAX * np.ones(qps[0].g.size))
    methods: dict[str, Callable[..., QPResult]] = {
        "daqp (daqp.solve)": lambda *a: solve_box_qp(*a, method="daqp"),
        "daqp, one DaqpBoxQP for the box (the AUV controllers')": lambda H, g, lb, ub: box.solve(
            H, g
        ),
        "clarabel direct, new solver": lambda *a: solve_box_qp(*a, method="clarabel"),
        "clarabel direct, update() (ClarabelBoxQP)": ClarabelBoxQP().solve,
        "cvxpy DPP + clarabel": dpp.solve,
        "cvxpy rebuild + clarabel": solve_box_qp_cvxpy,
    }
    results: dict[str, list[QPResult]] = {}
    times: dict[str, np.ndarray] = {}
    for name, solve in methods.items():
        out, ts = [], np.empty(len(qps))
        for k, q in enumerate(qps):
            t0 = time.perf_counter()
            out.append(solve(q.H, q.g, q.lb, q.ub))
            ts[k] = time.perf_counter() - t0
        results[name], times[name] = out, ts

    ref_name = "daqp (daqp.solve)"
    ref = results[ref_name]
    t_ref = np.median(times[ref_name])
    print(f"\ncvxpy DPP first call (compile + solve): {t_dpp_first * 1e3:.1f} ms")
    print("\n| solver call | median us | p90 us | x daqp | optimal | max |u - u_daqp| | max |dJ| |")
    print("|---|---|---|---|---|---|---|")
    for name, out in results.items():
        du = max(float(np.max(np.abs(r.u - d.u))) for r, d in zip(out, ref, strict=True))
        dj = max(abs(r.obj - d.obj) for r, d in zip(out, ref, strict=True))
        n_ok = sum(r.ok for r in out)
        med, p90 = np.median(times[name]) * 1e6, np.percentile(times[name], 90) * 1e6
        print(
            f"| {name} | {med:9.0f} | {p90:6.0f} | {med / (t_ref * 1e6):6.1f} | "
            f"{n_ok}/{len(out)} | {du:.1e} | {dj:.1e} |"
        )
    costs = [q.cost(r.u) for q, r in zip(qps, ref, strict=True)]
    kappas = [cond_hessian(q.H) for q in qps]
    print(f"\noptimal MPC cost (3.30), median: {np.median(costs):.4g}")
    print(f"cond(H) (3.40) median: {np.median(kappas):.3g}")


if __name__ == "__main__":
    main()

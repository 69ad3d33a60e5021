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

``python benchmarks/bench_qp.py replay [--old DIR] [--rounds 3] [--horizons 20,30,80]``: the
QP sequences of real closed loops. The ``DaqpBoxQP.solve`` calls (H, g, warm start) of AUV
runs of C1-C7 from 100 m at each horizon Np are recorded once (this tree), then replayed in
rounds, old tree and this tree alternating (``--old DIR`` first on PYTHONPATH of a fresh
process; without it this tree only): per solve the median time of one ``DaqpBoxQP`` for the
run's box against a raw ``daqp.solve`` of the same H, g, bounds and warm start (what the
wrapper asks DAQP for; a repeated H takes the workspace path in the wrapper, so C1 can be
below 1), cond(H) per H by ``condensed.cond_hessians`` on the run's H list, and from one
closed loop per case the median step time and cond(H)'s per-step share (cond_time_s over
step_time_s + cond_time_s). Prints the medians over the rounds and the old/new ratios. On a
loaded machine the robust numbers are the paired ones: wrapper/raw from alternating passes
in one process, old/new wrapper as the ratio of the two trees' wrapper/raw (the raw solve is
the same code in both), old/new cond from the old tree's built ``_condense`` loaded by path
beside this tree's, alternating passes in one process.
"""

import argparse
import importlib.util
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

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


REPLAY_CONTROLLERS = ("C1", "C2", "C3", "C4", "C5", "C6", "C7")


def record(horizons: list[int], path: Path) -> None:
    """The DaqpBoxQP.solve calls of AUV runs (C1-C7 from 100 m, each horizon) into ``path``."""
    from empc_cli.control import qp as qp_module
    from empc_cli.core.runner import resolve_config
    from empc_cli.studies.auv.run import run

    calls: list[tuple] = []
    solve = qp_module.DaqpBoxQP.solve

    def recording(self: DaqpBoxQP, H: np.ndarray, g: np.ndarray, active=None) -> QPResult:
        calls.append((H.copy(), g.copy(), None if active is None else active.copy()))
        return solve(self, H, g, active)

    qp_module.DaqpBoxQP.solve = recording
    sequences = {}
    try:
        for horizon in horizons:
            for controller in REPLAY_CONTROLLERS:
                calls.clear()
                config = resolve_config(
                    "auv",
                    {"run.offset_m": 100.0, "mpc.horizon": horizon, "mpc.controller": controller},
                )
                run(config)
                box = np.full(horizon, config["mpc"]["beta_max_rad"])
                sequences[f"{controller} Np={horizon}"] = (-box, box, list(calls))
    finally:
        qp_module.DaqpBoxQP.solve = solve
    with open(path, "wb") as file:
        pickle.dump(sequences, file)


def _paired_per_call(
    first: Callable[[], object], second: Callable[[], object], n_calls: int, repeat: int = 7
) -> tuple[float, float, float]:
    """Passes of ``first()`` and ``second()`` alternating (one pass: ``n_calls`` calls), so
    that both see the same load: their medians in us per call and the median of the
    per-pair ratios first / second."""
    times = np.empty((repeat, 2))
    for k in range(repeat):
        for j, fn in enumerate((first, second)):
            t0 = time.perf_counter()
            fn()
            times[k, j] = (time.perf_counter() - t0) / n_calls
    med = np.median(times, axis=0) * 1e6
    return float(med[0]), float(med[1]), float(np.median(times[:, 0] / times[:, 1]))


def _median_per_call(fn: Callable[[], object], n_calls: int, repeat: int = 7) -> float:
    """Median over ``repeat`` passes of ``fn()`` (one pass: ``n_calls`` calls), us per call."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) / n_calls)
    return float(np.median(times) * 1e6)


def _old_kernel(tree: Path) -> ModuleType | None:
    """The old tree's built ``_condense`` extension, loaded from its file (None if absent)."""
    found = sorted((tree / "empc_cli" / "control").glob("_condense*.so"))
    if not found:
        return None
    spec = importlib.util.spec_from_file_location("empc_cli.control._condense", found[0])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def time_tree(path: Path, old_tree: Path | None = None) -> dict[str, dict[str, float]]:
    """Per recorded case: the wrapper and raw DAQP per solve, cond(H) per H, and one closed
    loop's median step and cond(H) share, with whatever empc_cli is first on the path; with
    ``old_tree``, also the old tree's cond(H) kernel against this one's in this process."""
    import daqp

    from empc_cli.control.condensed import _condense, cond_hessians
    from empc_cli.core.runner import resolve_config
    from empc_cli.studies.auv.run import run

    with open(path, "rb") as file:
        sequences = pickle.load(file)
    old_kernel = _old_kernel(old_tree) if old_tree is not None else None
    out = {}
    for case, (lb, ub, calls) in sequences.items():
        nu = lb.size
        no_rows, cold = np.zeros((0, nu)), np.zeros(nu, dtype=np.intc)

        def wrapper(lb=lb, ub=ub, calls=calls) -> None:
            box = DaqpBoxQP(lb, ub)
            for H, g, active in calls:
                box.solve(H, g, active)

        def raw(lb=lb, ub=ub, calls=calls, no_rows=no_rows, cold=cold) -> None:
            for H, g, active in calls:
                daqp.solve(H, g, no_rows, ub, lb, cold if active is None else active)

        hessians = [H for H, _, _ in calls]
        controller, horizon = case.split(" Np=")
        config = resolve_config(
            "auv",
            {"run.offset_m": 100.0, "mpc.horizon": int(horizon), "mpc.controller": controller},
        )
        ctl = run(config).groups["controller"]
        step, cond_step = np.median(ctl["step_time_s"]), np.median(ctl["cond_time_s"])
        wrapper_us, raw_us, ratio = _paired_per_call(wrapper, raw, len(calls))
        out[case] = {
            "wrapper_us": wrapper_us,
            "raw_us": raw_us,
            "wrapper_over_raw": ratio,
            "cond_us": _median_per_call(lambda h=hessians: cond_hessians(h), len(hessians)),
            "step_us": float(step * 1e6),
            "cond_share": float(cond_step / (step + cond_step)),
        }
        if old_kernel is not None and _condense is not None:
            cond = np.empty(len(hessians))
            *_, ratio = _paired_per_call(
                lambda h=hessians, c=cond: old_kernel.conditions(h, c),
                lambda h=hessians, c=cond: _condense.conditions(h, c),
                len(hessians),
            )
            out[case]["cond_old_over_new"] = ratio
    return out


def replay(args: argparse.Namespace) -> None:
    """Record once, then time the old and this tree in alternating rounds (module docstring)."""
    here = Path(__file__).resolve().parents[1]
    trees = ([("old", Path(args.old).resolve())] if args.old else []) + [("new", here)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sequences.pkl"
        record([int(h) for h in args.horizons.split(",")], path)
        rounds: dict[str, list[dict]] = {name: [] for name, _ in trees}
        for k in range(args.rounds):
            for name, tree in trees:
                env = {**os.environ, "PYTHONPATH": str(tree)}
                cmd = [sys.executable, __file__, "_time", str(path)]
                if name == "new" and args.old:  # the old kernel beside this one, in-process
                    cmd.append(str(Path(args.old).resolve()))
                done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
                rounds[name].append(json.loads(done.stdout.splitlines()[-1]))
                print(f"round {k + 1}/{args.rounds}: {name} done", file=sys.stderr)
    med = {
        name: {
            case: {f: float(np.median([r[case][f] for r in results])) for f in results[0][case]}
            for case in results[0]
        }
        for name, results in rounds.items()
    }
    print(
        f"medians over {args.rounds} rounds; us per solve / per H / per step; wrapper/raw: "
        "median ratio of alternating passes in one process (the same load for both); "
        "cond(H): cond_hessians on the run's H (C1 and C2's runs take it from the LTI "
        "eigenvalues instead: their share ~0); old/new wrapper: the ratio of the trees' "
        "wrapper/raw (the raw solve is the same code); old/new cond: the two kernels' "
        "alternating passes in one process"
    )
    head = "| case | tree | wrapper | raw daqp.solve | wrapper/raw | cond(H) | step | cond share |"
    print(head + (" old/new wrapper | old/new cond |" if args.old else ""))
    for case in med["new"]:
        for name in med:
            m = med[name][case]
            line = (
                f"| {case} | {name} | {m['wrapper_us']:.1f} | {m['raw_us']:.1f} | "
                f"{m['wrapper_over_raw']:.2f} | {m['cond_us']:.1f} | {m['step_us']:.1f} "
                f"| {m['cond_share']:.0%} |"
            )
            if args.old and name == "new":
                wrapper = med["old"][case]["wrapper_over_raw"] / m["wrapper_over_raw"]
                line += f" {wrapper:.2f} | {m.get('cond_old_over_new', float('nan')):.2f} |"
            print(line)


if __name__ == "__main__":
    if sys.argv[1:2] == ["_time"]:  # a worker of replay: one tree's times as JSON
        old_tree = Path(sys.argv[3]) if len(sys.argv) > 3 else None
        print(json.dumps(time_tree(Path(sys.argv[2]), old_tree)))
    elif sys.argv[1:2] == ["replay"]:
        parser = argparse.ArgumentParser(prog="bench_qp.py replay")
        parser.add_argument("--old", help="a source tree put first on PYTHONPATH")
        parser.add_argument("--rounds", type=int, default=3)
        parser.add_argument("--horizons", default="20,30,80")
        replay(parser.parse_args(sys.argv[2:]))
    else:
        main()

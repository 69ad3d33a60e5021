"""Readings of the PE-MPC formulation (4.22)-(4.32) tried on Figure 4.4 (docs/deviations.md).

Runs case fir-setpoint over seeds 0..N-1 for each reading (a spec option; the first row is
the default, the reading the equations support) and reports the claim pe-sp-tracks
statistic: the largest |mean(y - y_s)| over the set-point segments (from 25 steps in).

It also checks, on the default runs, two things that are not spec options:
- the RLS regressor: for the strictly causal FIR model the RLS regressor of step i + 1,
  [u_i, u_{i-1}, u_{i-2}], is (4.24)'s phi_i, so Omega_k built from RLS regressors equals
  (4.23)'s at every step (measured: max abs difference);
- the two-QP split against a brute-force 1-D search over u_k (grid over the input box,
  lambda_min(Omega_k) >= rho0 tested on the full matrix, feasible pieces refined by
  bisection and a bounded 1-D minimisation of the box-QP value with u_k fixed), at every PE
  step with all N lags and no fallback from k = 75 on.

    nice -n 5 .venv/bin/python benchmarks/pe_readings.py --seeds 50 --out build/pe_readings.md

With ``--regulation`` it instead measures the zero-set-point runs (Figs 4.1, 4.8, 4.10,
4.12): the mean input and output over the last whole periods against sqrt(rho0) / P, the
mean of the impulse train +-sqrt(rho0) every P steps (Omega = rho0 I, the least-energy
PE input the loop settles on).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from empc_cli.control.qp import solve_box_qp
from empc_cli.core.loop import simulate
from empc_cli.core.runner import EXPERIMENTS, resolve_config
from empc_cli.studies.pe_mpc.claims import TRACK_BAND, segment_offsets
from empc_cli.studies.pe_mpc.metrics import periodicity_error
from empc_cli.studies.pe_mpc.run import MeasurementTap, build, run, scenario_params

CASE = "fir-setpoint"
READINGS = (
    ("as written: PE on u, Delta u of (4.32) from j = 0 (default)", {}),
    ("PE on u - u_s (steady-state input of the current model)", {"fir.pe_signal": "steady"}),
    ("PE on u - mean of the past inputs in Omega_k", {"fir.pe_signal": "mean"}),
    ("Delta u of (4.32) without the first move's term", {"fir.delta_u_first": False}),
)
GRID = 1001
FIGURE_SEED = 1  # run.seed of experiments/pe_mpc.toml: the run drawn in Figures 4.1-4.18


def config(seed: int, overrides: dict) -> dict:
    return resolve_config(
        "pe-mpc", {**EXPERIMENTS["pe-mpc"].cases[CASE], "run.seed": seed, **overrides}
    )


def offset(tr) -> float:
    return max(segment_offsets(tr))


def omega_gap_rls(tr) -> float:
    """max over steps of |Omega_k from RLS regressors - Omega_k of (4.23)|."""
    p = tr.config["fir"]
    P, N = int(p["setpoint"]["P"]), int(p["n_lags"])
    u = tr.u.values[:, 0]
    gap = 0.0
    for k in range(P + N, tr.steps - 1):
        lags = np.array([u[k - j - N + 1 : k - j + 1][::-1] for j in range(P)])  # (4.24)
        rls = np.array([u[i - N : i][::-1] for i in range(k + 1, k + 1 - P, -1)])  # phi^RLS_i
        gap = max(gap, float(np.max(np.abs(lags.T @ lags - rls.T @ rls))))
    return gap


class BruteForce:
    """Wraps the controller; after each step compares the applied cost with a 1-D search."""

    def __init__(self, ctl, start: int = 75) -> None:
        self.ctl, self.start = ctl, start
        self.steps = 0
        self.agree = 0  # steps where the brute-force optimum equals the applied cost
        self.worse: list[tuple[int, float]] = []  # (k, chosen cost - brute-force cost)

    def control(self, x_hat, k):
        u, info = self.ctl.control(x_hat, k)
        pe = self.ctl.pe
        if k >= self.start and info["pe.case_code"] != 0 and info["pe.lags"] == pe.n_lags:
            if not info["pe.fallback"]:
                self._check(x_hat, k, float(info["cost"]))
        return u, info

    def _check(self, x_hat, k: int, chosen: float) -> None:
        ctl, pe = self.ctl, self.ctl.pe
        past_u = ctl.u_hist[:-1]  # u_0 .. u_{k-1}
        g, const = ctl.mpc.linear_term(x_hat, ctl.setpoint(k), past_u[-1])
        Np, H = ctl.mpc.Np, ctl.mpc.H
        N, P = pe.n_lags, pe.P
        rev = np.asarray(past_u[::-1][: P + N - 2])  # u_{k-1}, u_{k-2}, ...
        older = np.array([rev[j - 1 : j - 1 + N] for j in range(1, P)])  # phi_{k-j}
        base = older.T @ older - pe.rho0 * np.eye(N)
        z = rev[: N - 1]

        def slack(v: np.ndarray) -> np.ndarray:
            phi = np.concatenate([v[:, None], np.broadcast_to(z, (v.size, N - 1))], axis=1)
            return np.linalg.eigvalsh(base + phi[:, :, None] * phi[:, None, :])[:, 0]

        def value(v: float) -> float:
            lb, ub = np.full(Np, ctl.u_min), np.full(Np, ctl.u_max)
            lb[0] = ub[0] = v
            res = solve_box_qp(H, g, lb, ub, method=ctl.qp_method)
            return res.obj + const if res.ok else np.inf

        grid = np.linspace(ctl.u_min, ctl.u_max, GRID)
        ok = slack(grid) >= 0.0
        if not ok.any():
            return
        self.steps += 1
        best = np.inf
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2] - 1, strict=True):
            lo, hi = grid[a], grid[b]
            if a > 0:  # refine the left end between an infeasible and a feasible point
                lo = _bisect(slack, grid[a - 1], grid[a])
            if b < GRID - 1:
                hi = _bisect(slack, grid[b + 1], grid[b])
            best = min(best, value(lo), value(hi))
            if hi > lo:
                r = minimize_scalar(
                    value, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9}
                )
                best = min(best, float(r.fun))
        gap = chosen - best
        tol = 1e-7 * (1.0 + abs(chosen))
        self.agree += abs(gap) <= tol
        if gap > tol:
            self.worse.append((k, gap))


def _bisect(slack, bad: float, good: float, iters: int = 40) -> float:
    for _ in range(iters):
        mid = 0.5 * (bad + good)
        if slack(np.array([mid]))[0] >= 0.0:
            good = mid
        else:
            bad = mid
    return good


def brute_force_run(seed: int) -> tuple[int, int, list[tuple[int, float]], float]:
    cfg = config(seed, {})
    plant, ctl, estimator, x0, p = build(cfg)
    bf = BruteForce(ctl)
    res = simulate(
        MeasurementTap(plant, ctl), bf, x0, int(p["steps"]), np.random.default_rng(seed), estimator
    )
    y, ys = res.y[:, 0], np.array([ctl.setpoint(k) for k in range(res.y.shape[0])])
    seg = [
        abs(np.mean(y[a + 25 : b] - ys[a + 25 : b]))
        for a, b in ((0, 75), (75, 200), (200, res.y.shape[0]))
    ]
    return bf.steps, bf.agree, bf.worse, float(max(seg))


REGULATION = ("fir-regulation", "fir-base", "fir-long-horizon", "fir-small-rho")


def regulation_table(seeds: int) -> list[str]:
    lines = [
        f"Zero-set-point runs, seeds 0-{seeds - 1} (`python benchmarks/pe_readings.py "
        f"--regulation --seeds {seeds}`), over the last whole periods of P (>= 60 steps); "
        "periodic = max |u_k - u_{k-P}| / max |u| < 0.05 there.",
        "",
        "| case | P | rho0 | sqrt(rho0) / P | median abs mean u | median abs mean y "
        "| fraction periodic | min abs mean u, periodic seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case in REGULATION:
        mean_u, mean_y, periodic = [], [], []
        for seed in range(seeds):
            tr = run(
                resolve_config("pe-mpc", {**EXPERIMENTS["pe-mpc"].cases[case], "run.seed": seed})
            )
            p = scenario_params(tr.config)
            P, rho0 = int(p["P"]), float(p["rho0"])
            u, y = tr.u.values[:, 0], tr.y.values[:, 0]
            w = P * int(np.ceil(60 / P))
            mean_u.append(abs(u[-w:].mean()))
            mean_y.append(abs(y[-w:].mean()))
            periodic.append(periodicity_error(u, P, w) < 0.05)
        mu, per = np.array(mean_u), np.array(periodic)
        low = f"{mu[per].min():.3f}" if per.any() else "-"
        lines.append(
            f"| {case} | {P} | {rho0:g} | {np.sqrt(rho0) / P:.3f} | {np.median(mu):.3f} "
            f"| {np.median(mean_y):.3f} | {per.mean():.2f} | {low} |"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--regulation", action="store_true", help="zero-set-point runs instead")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.regulation:
        text = "\n".join(regulation_table(args.seeds)) + "\n"
        print(text)
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(text)
        return
    lines = [
        f"Readings of (4.22)-(4.32) on case {CASE}, seeds 0-{args.seeds - 1} "
        f"(`python benchmarks/pe_readings.py --seeds {args.seeds}`); offset = max over set-point "
        f"segments of |mean(y - y_s)| from 25 steps in; tracking = offset < {TRACK_BAND}.",
        "",
        "| reading | spec option | median offset | fraction tracking | median fallback steps "
        f"| seed {FIGURE_SEED} offset (rank of {args.seeds}) |",
        "|---|---|---|---|---|---|",
    ]
    default_traces = []
    for name, over in READINGS:
        offs, fbs = [], []
        for seed in range(args.seeds):
            tr = run(config(seed, over))
            offs.append(offset(tr))
            fbs.append(int(np.sum(tr.groups["pe"]["fallback"])))
            if not over:
                default_traces.append(tr)
        opt = ", ".join(f"`{k} = {str(v).lower()}`" for k, v in over.items()) or "(default)"
        tracking = np.mean(np.array(offs) < TRACK_BAND)
        fig = ""
        if FIGURE_SEED < args.seeds:  # rank 1 = smallest offset
            rank = int(np.sum(np.array(offs) < offs[FIGURE_SEED])) + 1
            fig = f"{offs[FIGURE_SEED]:.3f} ({rank})"
        lines.append(
            f"| {name} | {opt} | {np.median(offs):.3f} | {tracking:.2f} | {np.median(fbs):.0f} "
            f"| {fig} |"
        )
        print(lines[-1], flush=True)
    gap = max(omega_gap_rls(tr) for tr in default_traces)
    lines += [
        "",
        f"RLS regressor vs (4.24): max |Omega_k difference| over all steps and seeds = {gap:.1e}.",
    ]
    steps = worse_total = agree = 0
    worse_lost = steps_lost = 0
    max_gap = 0.0
    for seed in range(args.seeds):
        n, same, worse, off = brute_force_run(seed)
        steps += n
        agree += same
        worse_total += len(worse)
        max_gap = max([max_gap, *(w for _, w in worse)])
        if off >= TRACK_BAND:
            steps_lost += n
            worse_lost += len(worse)
    lines.append(
        "Two-QP split vs brute-force 1-D search over u_k (default reading, k >= 75, all N "
        f"lags, no fallback): {steps} steps checked, {steps_lost} of them in seeds that lose "
        f"tracking; same optimal cost (to 1e-7 relative) at {agree}; brute force cheaper at "
        f"{worse_total} steps ({worse_lost} in those seeds), largest cost gap {max_gap:.1e}."
    )
    lines.append(f"Wall time {time.perf_counter() - t0:.0f} s.")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()

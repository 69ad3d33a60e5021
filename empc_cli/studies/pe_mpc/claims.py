"""Claims of chapter 4 (Figures 4.1-4.18): PE-MPC with RLS adaptation.

Thresholds were fixed from the thesis wording before the statistics were looked at; where
a claim did not reproduce it is ``expected=False`` with the measured reason.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from empc_cli.claims import Claim, Trivialiser, run_metrics, trivial_estimate
from empc_cli.core.trace import Trace

from .metrics import (
    THETA_TOL,
    complex_sinusoids,
    convergence_step,
    pe_metrics,
    spectral_peaks,
    theta_error,
)
from .scenarios import scenario_params

E = "pe-mpc"
PERIODIC_TOL = 0.05  # max |u_k - u_{k-P}| / max |u| over the last periods
BINDING_SHARE = 0.9  # "driven entirely by the PE constraint": u_k on a PE root this often
TRACK_BAND = 0.25  # |mean(y - y_s)| per settled set-point segment (a quarter of a unit step)
SS_TRACK_BAND = 0.1  # the same for the state-space runs (set-points 1 and 0.5)
ONE_QP_SHARE = 0.95  # "only one QP per step": share of steps solved by the plain QP
SLOWER_SHARE = 0.8  # "converges more slowly": in this share of seeds
PLANT_CHANGE_FIR_BASE = 55  # k of the plant change in 4.8-4.13 (spec [fir.base])
SETPOINT_CHANGE_SS = 200  # k of the set-point change / start of the sinusoid (4.4.1)
# Figure 4.6: the longest stretch of the set-point run free of set-point steps (75 -> 200),
# 25 steps after the step at k = 75 (the settle of segment_offsets); 25 whole periods of P = 4.
SP_SPECTRUM_WINDOW = (100, 200)
N_FIR = 3  # FIR parameters: excitation of order 3 ("three-parameter model", 4.3.1)
# Figure 4.16: "drives the plant away from the steady state": the input's share of the state
# (the plant with w = 0) is larger than the measurement noise, in rms, by this factor
AWAY_FACTOR = 3.0
SINE_FOLLOW = 0.8  # "follows the sinusoidal set-point": y's amplitude at its frequency >= 80 %


def theta_held(cases: tuple[str, ...]) -> Trivialiser:
    """A :data:`Trivialiser` for the adaptation claims: ``theta_hat`` held at the initial MPC
    model (``theta_model0`` of the spec) for the whole run, i.e. no learning at all."""

    def trivialise(traces: dict[str, Trace]) -> dict[str, Trace]:
        from .scenarios import scenario_params

        out = dict(traces)
        for case in cases:
            tr = traces[case]
            theta0 = np.asarray(scenario_params(tr.config)["theta_model0"], dtype=float)
            ad = dict(tr.groups["adaptation"])
            ad["theta_hat"] = np.broadcast_to(theta0, ad["theta_hat"].shape).copy()
            out[case] = replace(tr, groups={**tr.groups, "adaptation": ad}, metrics={})
        return out

    return trivialise


def _m(traces: dict[str, Trace], case: str) -> dict[str, float | int]:
    return run_metrics(traces[case], pe_metrics)


def _reg_bounds(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "fir-regulation")["bound_active_steps"])
    return value == 0, value


def _reg_binding(traces: dict[str, Trace]) -> tuple[bool, float]:
    tr = traces["fir-regulation"]
    pe = tr.groups["pe"]
    after = pe["case_code"] != 0
    value = float(np.mean(pe["binding"][after] | pe["fallback"][after]))
    return value >= BINDING_SHARE, value


def _reg_rls(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "fir-regulation")["theta_error_final"])
    return value < THETA_TOL, value


def _reg_periodic(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "fir-regulation")["periodicity_error_last"])
    return value < PERIODIC_TOL, value


def _reg_peaks(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "fir-regulation")["input_spectral_peaks_last"])
    return value >= 3, value


def segment_offsets(tr: Trace, settle: int = 25) -> list[float]:
    """|mean(y - y_s)| over each constant set-point segment, from ``settle`` steps in."""
    ys = tr.extra["setpoint"].values[:, 0]
    y = tr.y.values[:, 0]
    edges = [0, *(np.flatnonzero(np.diff(ys) != 0) + 1), tr.steps]
    return [
        float(abs(np.mean(y[a + settle : b] - ys[a + settle : b])))
        for a, b in zip(edges[:-1], edges[1:], strict=True)
        if b - a > settle
    ]


def _regulates(case: str):
    """Zero set-point runs: |mean y| from k = 25 on (the settle of the tracking claim)."""

    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        value = max(segment_offsets(traces[case]))
        return value < TRACK_BAND, value

    return predicate


def _sp_input_rich(traces: dict[str, Trace]) -> tuple[bool, float]:
    lo, hi = SP_SPECTRUM_WINDOW
    value = float(complex_sinusoids(traces["fir-setpoint"].u.values[lo:hi, 0]))
    return value >= N_FIR, value


def _sp_tracks(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = max(segment_offsets(traces["fir-setpoint"]))
    return value < TRACK_BAND, value


def _sp_converges(traces: dict[str, Trace]) -> tuple[bool, float]:
    err = theta_error(traces["fir-setpoint"])
    value = float(max(err[124], err[-1]))  # just before the plant change at 125, and at the end
    return value < THETA_TOL, value


def _sp_reset_speedup(traces: dict[str, Trace]) -> tuple[bool, float]:
    """Decades of estimate error lost in the 8 steps after the reset at k = 150 minus those
    lost in the 8 steps before it."""
    err = theta_error(traces["fir-setpoint"])
    after = np.log10(err[150] / err[158])
    before = np.log10(err[142] / err[150])
    value = float(after - before)
    return value > 0, value


def pe_violations(tr: Trace) -> int:
    """Steps whose applied u_k lies in the PE-excluded set (fallback steps excepted)."""
    pe, u = tr.groups["pe"], tr.u.values[:, 0]
    lo, hi = pe["roots"][:, 0], pe["roots"][:, 1]
    tol = 1e-6 * (1.0 + np.abs(u))
    ok_fb = pe["fallback"] == 1
    inside = (u > lo + tol) & (u < hi - tol)
    outside = (u < lo - tol) | (u > hi + tol)
    bad = ((pe["case_code"] == 2) & inside) | ((pe["case_code"] == 3) & outside)
    return int(np.sum(bad & ~ok_fb))


def _sp_never_excluded(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(pe_violations(traces["fir-setpoint"]))
    return value == 0, value


def _sp_no_double_infeasible(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "fir-setpoint")["fallback_steps"])
    return value == 0, value


def _conv_after_change(tr: Trace) -> int:
    k = convergence_step(theta_error(tr), PLANT_CHANGE_FIR_BASE)
    return tr.steps if k < 0 else k


def _slower(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        base = _conv_after_change(traces["fir-base"])
        other = _conv_after_change(traces[case])
        return other > base, float(other - base)

    return predicate


def _smaller_input(traces: dict[str, Trace]) -> tuple[bool, float]:
    """rms(u) of the rho0 = 1.8 run over that of the base run (same seed)."""
    rms = [
        float(np.sqrt(np.mean(traces[c].u.values[:, 0] ** 2)))
        for c in ("fir-base", "fir-small-rho")
    ]
    value = rms[1] / rms[0]
    return value < 1.0, value


def _base_converges(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(theta_error(traces["fir-base"])[-1])
    return value < THETA_TOL, value


def _ss_estimates(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        value = float(_m(traces, case)["theta_error_final"])
        return value < THETA_TOL, value

    return predicate


def _ss_tracks(traces: dict[str, Trace]) -> tuple[bool, float]:
    tr = traces["ss-full-state"]
    y, ys = tr.y.values[:, 0], tr.extra["setpoint"].values[:, 0]
    k = SETPOINT_CHANGE_SS
    value = max(abs(np.mean(y[k - 50 : k] - ys[k - 50 : k])), abs(np.mean(y[-50:] - ys[-50:])))
    return value < SS_TRACK_BAND, float(value)


def approach_end(tr: Trace) -> int:
    """First step where y reaches 90 % of the first set-point."""
    y, ys = tr.y.values[:, 0], tr.extra["setpoint"].values[:, 0]
    hit = np.flatnonzero(y >= 0.9 * ys[0])
    return int(hit[0]) if hit.size else tr.steps


def _one_qp_share(tr: Trace, window: slice) -> float:
    """Share of steps solved by the one plain QP without PE restriction (green in Figs
    4.15b/4.17b: ``pe/active`` 0, no fallback). ``n_qp == 1`` is not that statistic: a PE
    interval (alpha < 0), a half line, or a split with one branch outside the input bounds
    is also solved as one QP, but with the PE constraint active (blue/red in the thesis)."""
    pe = tr.groups["pe"]
    plain = (pe["active"][window] == 0) & (pe["fallback"][window] == 0)
    return float(np.mean(plain)) if plain.size else float("nan")


def _approach_one_qp(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        tr = traces[case]
        value = _one_qp_share(tr, slice(0, approach_end(tr)))
        return value >= ONE_QP_SHARE, value

    return predicate


def _near_setpoint_two_qps(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        tr = traces[case]
        start = approach_end(tr)
        if start >= SETPOINT_CHANGE_SS:  # never near the set-point: nothing to observe
            return False, 0.0
        value = 1.0 - _one_qp_share(tr, slice(start, SETPOINT_CHANGE_SS))
        return value >= 0.5, value

    return predicate


def _sine_pe_inactive(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        value = _one_qp_share(traces[case], slice(SETPOINT_CHANGE_SS, None))
        return value >= ONE_QP_SHARE, value

    return predicate


def _ssk_peaks(traces: dict[str, Trace]) -> tuple[bool, float]:
    tr = traces["ss-kalman"]
    k = SETPOINT_CHANGE_SS
    peaks = (spectral_peaks(tr.u.values[k:, 0]), spectral_peaks(tr.y.values[k:, 0]))
    value = max(abs(n - 2) for n in peaks)
    return value == 0, float(value)


def input_driven_state(tr: Trace) -> np.ndarray:
    """The plant's state driven by the applied input alone: x+ = A x + B u from x0 (w = 0)."""
    p = scenario_params(tr.config)
    a, b = float(p["A"]), float(p["B"])
    x = np.empty(tr.steps)
    x[0] = float(p["x0"])
    for k, u_k in enumerate(tr.u.values[:-1, 0]):
        x[k + 1] = a * x[k] + b * u_k
    return x


def _ssk_leaves_rest(traces: dict[str, Trace]) -> tuple[bool, float]:
    """rms of the input-driven state from PE activation (k = P + 1) to the sinusoid, over
    the measurement noise sd: > AWAY_FACTOR means the input moved the plant off rest."""
    tr = traces["ss-kalman"]
    p = scenario_params(tr.config)
    window = slice(int(p["P"]) + 1, int(p["sine_start"]))
    rms = float(np.sqrt(np.mean(input_driven_state(tr)[window] ** 2)))
    value = rms / float(np.sqrt(p["var_v"]))
    return value > AWAY_FACTOR, value


def sine_amplitude_ratio(tr: Trace) -> float:
    """Amplitude of y at the set-point's sinusoid frequency (least squares on sin, cos and a
    constant, k >= sine_start) over the sinusoid's amplitude."""
    p = scenario_params(tr.config)
    k0, period = int(p["sine_start"]), float(p["sine_period"])
    phase = 2 * np.pi * (np.arange(k0, tr.steps) - k0) / period
    basis = np.column_stack([np.sin(phase), np.cos(phase), np.ones(phase.size)])
    coef, *_ = np.linalg.lstsq(basis, tr.y.values[k0:, 0], rcond=None)
    return float(np.hypot(coef[0], coef[1]) / float(p["sine_amplitude"]))


def _ssk_follows_sine(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = sine_amplitude_ratio(traces["ss-kalman"])
    return value >= SINE_FOLLOW, value


def _ssk_kf(traces: dict[str, Trace]) -> tuple[bool, float]:
    tr = traces["ss-kalman"]
    err = tr.x.values[50:, 0] - tr.x_hat.values[50:, 0]
    sd_v = float(np.sqrt(tr.config["ss"]["var_v"]))
    value = float(np.sqrt(np.mean(err**2)))
    return value < sd_v, value


CLAIMS = [
    Claim(
        "pe-reg-bounds-inactive",
        "fig4_01",
        "Regulation: the input bounds are never active",
        "steps with |u| at the bound 5",
        "== 0",
        E,
        ("fir-regulation",),
        _reg_bounds,
        seeded=True,
    ),
    Claim(
        "pe-reg-input-from-pe",
        "fig4_01",
        "Regulation: the input is driven entirely by the PE constraint",
        "share of PE steps with u_k on a PE root (or fallback)",
        f">= {BINDING_SHARE}",
        E,
        ("fir-regulation",),
        _reg_binding,
        seeded=True,
        # Does not reproduce as stated: in the P-periodic limit cycle one or two moves per
        # period lie strictly inside the PE feasible set (6/7 = 0.86 binding in the cycle);
        # median share 0.87 over 50 seeds, >= 0.9 in 42 % of them.
        expected=False,
    ),
    Claim(
        "pe-reg-regulates",
        "fig4_01",
        "Regulation to zero: the output is regulated to the zero set-point",
        "|mean(y - y_s)| from k = 25 to the end (zero set-point)",
        f"< {TRACK_BAND}",
        E,
        ("fir-regulation",),
        _regulates("fir-regulation"),
        seeded=True,
        # Threshold: the band of pe-sp-tracks (a quarter of a unit set-point step), reused
        # unchanged for every zero-set-point run (chosen from the thesis's "regulation to
        # zero"/"follow the set-point", not from these runs). Reproduces since the PE
        # decisions are taken to a margin (issue 25): 100 % of seeds 0-49, median 0.079 (it
        # held in 62 %, median 0.14, while exact-zero tests took rounding-dependent
        # decisions). With P = 7 > N = 3 the impulse train +-sqrt(rho0) every P steps
        # (Omega = rho0 I) need not share a sign, so no mean is forced (unlike P = N below).
        # `python benchmarks/pe_readings.py --regulation` measures the mean input.
    ),
    Claim(
        "pe-reg-rls-converges",
        "fig4_02",
        "Regulation: the RLS estimates converge to the true FIR coefficients",
        "max_i |theta_hat_i - theta_i| at the last step",
        f"< {THETA_TOL}",
        E,
        ("fir-regulation",),
        _reg_rls,
        seeded=True,
        trivial=theta_held(("fir-regulation",)),
    ),
    Claim(
        "pe-reg-periodic",
        "fig4_03",
        "Regulation: the input tends to a periodic signal (period P, Theorem 4.2.2)",
        "max |u_k - u_{k-P}| / max |u| over the last whole periods (>= 50 steps)",
        f"< {PERIODIC_TOL}",
        E,
        ("fir-regulation",),
        _reg_periodic,
        seeded=True,
        # Partly reproduces: P-periodic (error < 0.05) by step 400 in 68 % of seeds 0-49;
        # the others are still in the transient (seeds 0 and 7, aperiodic at 200 steps, were
        # periodic to 1e-4 by 400). The time to reach the cycle depends on the noise.
        expected=False,
    ),
    Claim(
        "pe-reg-three-peaks",
        "fig4_03",
        "Regulation: the input spectrum has three peaks (excitation of order 3)",
        "non-DC local maxima of the one-sided |FFT| over the last periods (> 10 % of max)",
        ">= 3",
        E,
        ("fir-regulation",),
        _reg_peaks,
        seeded=True,
    ),
    Claim(
        "pe-sp-tracks",
        "fig4_04",
        "Set-point: the output follows the set-point with a small oscillation",
        "max over set-point segments (from 25 steps in) of |mean(y - y_s)|",
        f"< {TRACK_BAND}",
        E,
        ("fir-setpoint",),
        _sp_tracks,
        seeded=True,
        # Does not reproduce: the energy-minimising loop settles on the PE boundary
        # Omega ~ rho0 I, where alpha << 0 and the feasible first move shrinks to a point, so
        # the input is pinned to a periodic pattern whose mean the MPC cannot move; measured
        # offsets 0.19-1.56 (seeds 0-3). The thesis-literal split (u <= low root or u >= high
        # root also when alpha < 0) tracked no better (an earlier prototype: 0.5-0.8). Branch
        # ties are not the cause (seed 1: one tie in 48 two-QP steps). Not a bug of the loop
        # (review, seeds 0-3): the same loop without PE, fed the PE run's model updates,
        # tracks (offsets <= 0.036; without PE and with its own RLS, u stays 0 and
        # theta_hat = 0); the chosen u_k equalled the brute-force optimum (grid over u_k,
        # rest of the horizon optimised, lambda_min(Omega_k) >= rho0) at all 263 PE steps
        # of seed 1. Seed 1 after y_s -> -1 at k = 200: 89 of 93 steps are alpha < 0
        # intervals, all 3 lags, no fallback; by k = 224 u locks into a 4-periodic pattern
        # (max |u_k - u_{k-4}| = 0.006 over k = 240-299) of mean -0.58, and y stays at -0.58.
        # (Before the PE-set fixes of the review the same seed drifted to y = +3.)
        # Readings ruled out over seeds 0-49 (docs/deviations.md, benchmarks/pe_readings.py):
        # PE on u - u_s or on u minus the window mean, the RLS regressor (the same Omega_k
        # for the FIR model), (4.32) without the first move's term: none tracks in any seed;
        # the two-QP choice equals a brute-force 1-D search over u_k at every checked step.
        expected=False,
    ),
    Claim(
        "pe-sp-converges",
        "fig4_05",
        "Set-point: estimates converge before and after the plant change at k = 125",
        "max(error at k = 124, error at the last step), max-abs over theta",
        f"< {THETA_TOL}",
        E,
        ("fir-setpoint",),
        _sp_converges,
        seeded=True,
        trivial=theta_held(("fir-setpoint",)),
    ),
    Claim(
        "pe-sp-reset-speedup",
        "fig4_05",
        "Set-point: convergence speeds up at k = 150 (covariance reset)",
        "log10 error drop over k = 150..158 minus the drop over k = 142..150",
        "> 0",
        E,
        ("fir-setpoint",),
        _sp_reset_speedup,
        seeded=True,
        trivial=theta_held(("fir-setpoint",)),
    ),
    Claim(
        "pe-sp-input-rich",
        "fig4_06",
        "Set-point: the input spectrum shows excitation suited to three parameters",
        f"two-sided spectral lines (> 10 % of max, DC once) of u over k = {SP_SPECTRUM_WINDOW[0]}"
        f"..{SP_SPECTRUM_WINDOW[1] - 1} (no set-point step inside)",
        f">= {N_FIR}",
        E,
        ("fir-setpoint",),
        _sp_input_rich,
        seeded=True,
    ),
    Claim(
        "pe-sp-never-excluded",
        "fig4_07",
        "The solution never lies inside the interval the PE constraint excludes",
        "steps with u_k inside the roots (alpha > 0) or outside them (alpha < 0), no fallback",
        "== 0",
        E,
        ("fir-setpoint",),
        _sp_never_excluded,
        seeded=True,
    ),
    Claim(
        "pe-sp-never-both-infeasible",
        "fig4_07",
        "At no step are both QPs infeasible",
        "steps whose PE set within the bounds was empty (fallback u_k = u_{k-P} applied)",
        "== 0",
        E,
        ("fir-setpoint",),
        _sp_no_double_infeasible,
        seeded=True,
        # Does not reproduce, and not by rounding: in 18 of seeds 0-19 the first fallback
        # step is genuinely infeasible, max over u_k in [u_min, u_max] of lambda_min(Omega_k)
        # - rho0 between -2.6e-5 and -0.35 (5e-4 grid refined by a bounded 1-D search), with
        # Omega_{k-1} >= rho0 I and the PE set outside the bounds (seed 1, k = 157: u_k in
        # [5.73, 6.76]), after the input pattern moved towards a bound. All 61 fallback steps
        # of seeds 0-19 are infeasible (largest max -1.1e-8): 42 with Omega_{k-1} >= rho0 I
        # (to 1e-6), 19 right after a fallback (Omega_{k-1} not > rho0 I, so Theorem
        # 4.2.2's u_k = u_{k-P} is not guaranteed feasible). Before the review's fixes there
        # were 111, 9 of them with a feasible point lost to rounding. The fallback is logged
        # (pe/fallback).
        expected=False,
    ),
    Claim(
        "pe-base-regulates",
        "fig4_08",
        "Base example: the output is regulated to the zero set-point",
        "|mean(y - y_s)| from k = 25 to the end (zero set-point)",
        f"< {TRACK_BAND}",
        E,
        ("fir-base",),
        _regulates("fir-base"),
        seeded=True,
        # Holds in 60 % of seeds 0-49 (median 0.14; 18 %, median 0.67, before the decisions to
        # a margin of issue 25). With P = N = 3 the constant vector is an
        # eigenvector of Omega_k of a P-periodic input with eigenvalue (sum over a period)^2,
        # so Omega_k >= rho0 I forces |mean u| >= sqrt(rho0) / P = 0.53 (plant DC gain 1.0
        # after k = 55): a zero-mean periodic limit is infeasible
        # (test_with_p_equal_n_the_excitation_condition_forces_a_mean_input); only 2 % of the
        # seeds reach a periodic limit within 200 steps, the others wander below that mean.
        expected=False,
    ),
    Claim(
        "pe-base-converges",
        "fig4_09",
        "Base example (P = 3, rho0 = 2.5): estimates converge after the plant change at k = 55",
        "max-abs estimate error at the last step",
        f"< {THETA_TOL}",
        E,
        ("fir-base",),
        _base_converges,
        seeded=True,
        trivial=theta_held(("fir-base",)),
    ),
    Claim(
        "pe-long-horizon-regulates",
        "fig4_10",
        "P = 5: the output is regulated to the zero set-point",
        "|mean(y - y_s)| from k = 25 to the end (zero set-point)",
        f"< {TRACK_BAND}",
        E,
        ("fir-long-horizon",),
        _regulates("fir-long-horizon"),
        seeded=True,
        # Holds in no seed of 0-49 (median 0.35, as before issue 25's decision margins): the
        # input becomes P-periodic near the
        # impulse train of mean sqrt(rho0) / P = 0.32 (benchmarks/pe_readings.py
        # --regulation), and the plant's DC gain after k = 55 is 1.0.
        expected=False,
    ),
    Claim(
        "pe-long-horizon-slower",
        "fig4_11",
        "P = 5 converges more slowly than the base example",
        "convergence step after k = 55 (error stays < 0.05) minus the base's, same seed",
        "> 0",
        E,
        ("fir-base", "fir-long-horizon"),
        _slower("fir-long-horizon"),
        seeded=True,
        trivial=theta_held(("fir-base", "fir-long-horizon")),
        min_fraction=SLOWER_SHARE,
        # Reproduces: slower than the base in 98 % of seeds 0-49 (median +21 steps) with the
        # PE decisions taken to a margin (issue 25). Its verdict had hinged on the BLAS
        # kernel (60 %, +3 under one, 100 % under the other) while exact-zero tests decided
        # the base run's lag counts and QPs by rounding.
    ),
    Claim(
        "pe-small-rho-regulates",
        "fig4_12",
        "rho0 = 1.8: the output is regulated to the zero set-point",
        "|mean(y - y_s)| from k = 25 to the end (zero set-point)",
        f"< {TRACK_BAND}",
        E,
        ("fir-small-rho",),
        _regulates("fir-small-rho"),
        seeded=True,
        # Holds in 66 % of seeds 0-49 (median 0.18; 36 %, median 0.31, before issue 25's
        # decision margins); as for the base case (P = N = 3) a periodic limit needs
        # |mean u| >= sqrt(rho0) / P = 0.45; only 4 % of seeds are periodic over the last 60
        # steps, and the claim's window (k >= 25) holds the transient
        # (benchmarks/pe_readings.py --regulation).
        expected=False,
    ),
    Claim(
        "pe-small-rho-slower",
        "fig4_13",
        "rho0 = 1.8 converges more slowly than the base example",
        "convergence step after k = 55 (error stays < 0.05) minus the base's, same seed",
        "> 0",
        E,
        ("fir-base", "fir-small-rho"),
        _slower("fir-small-rho"),
        seeded=True,
        trivial=theta_held(("fir-base", "fir-small-rho")),
        min_fraction=SLOWER_SHARE,
        # Does not reproduce: slower than the base in 14 % of seeds 0-49 (median 0 steps)
        # with issue 25's decision margins (28 %, median -8.5, before; 70 %, +5.5, before the
        # review's PE-set fixes); an earlier prototype found about a third.
        expected=False,
    ),
    Claim(
        "pe-small-rho-smaller-input",
        "fig4_12",
        "rho0 = 1.8: the input keeps almost the same shape but is smaller",
        "rms(u) with rho0 = 1.8 / rms(u) of the base example, same seed",
        "< 1",
        E,
        ("fir-base", "fir-small-rho"),
        _smaller_input,
        seeded=True,
        # Only in the median: ratio 0.86, below 1 in 72 % of seeds 0-49. Both runs meet
        # genuinely infeasible steps on the boundary (fallback u_k = u_{k-P}: median 3 of
        # 200 steps in the base run, 6 with rho0 = 1.8), so the amplitude is not set by rho0
        # alone.
        expected=False,
    ),
    Claim(
        "pe-ss-estimates",
        "fig4_14",
        "State space: the estimates converge to a = 1, b = 0.5",
        "max-abs ARMA estimate error at the last step",
        f"< {THETA_TOL}",
        E,
        ("ss-full-state",),
        _ss_estimates("ss-full-state"),
        seeded=True,
        trivial=theta_held(("ss-full-state",)),
    ),
    Claim(
        "pe-ss-tracks",
        "fig4_14",
        "State space: the output tracks the set-points",
        "max over the last 50 steps of each set-point of |mean(y - y_s)|",
        f"< {SS_TRACK_BAND}",
        E,
        ("ss-full-state",),
        _ss_tracks,
        seeded=True,
        # Does not reproduce: with Q = 0.1 on y_s - y and R = 1000 on delta u the delta-u term
        # dominates the QP objective, so the PE branch nearest u_{k-1} wins whatever the
        # tracking error; y wanders (offset < 0.1 in 36 % of seeds). Even without PE
        # (rho0 = 0) the loop overshoots to ~1.7 (an earlier prototype: ~1.65). The weights alone do
        # it: the unconstrained MPC law on the true model gives closed-loop poles
        # 0.9947 +- 0.036j (|z| = 0.9953); noise-free with the bounds, y peaks at 1.67
        # (k = 85) and is 0.75 at k = 199.
        expected=False,
    ),
    Claim(
        "pe-ss-approach-one-qp",
        "fig4_15",
        "State space: only one QP per step during the approach to y_s = 1 (PE inactive)",
        "share of steps before y first reaches 0.9 solved by the plain QP (PE on input lags)",
        f">= {ONE_QP_SHARE}",
        E,
        ("ss-full-state",),
        _approach_one_qp("ss-full-state"),
        seeded=True,
        # Does not reproduce (as an earlier prototype found): with PE on two input lags the slowly
        # ramping input (R = 1000 on delta u) is not rich, so PE is active from the end of
        # the warm-up; median plain-QP share 0.37 (seeds 0-19).
        expected=False,
    ),
    Claim(
        "pe-ss-approach-one-qp-arma",
        "fig4_15",
        "As above, with PE on the RLS regressor [y_{k-1}, u_{k-1}] (4.35)",
        "share of steps before y first reaches 0.9 solved by the plain QP (PE on [y, u])",
        f">= {ONE_QP_SHARE}",
        E,
        ("ss-full-state-arma",),
        _approach_one_qp("ss-full-state-arma"),
        seeded=True,
        # Not reproduced either: median plain-QP share 0.75 (seeds 0-19). The warm-up ramp
        # (u ~ 0.01-0.02 after P + 1 = 19 steps) leaves sum u^2 < rho0, so the first PE steps
        # force a split; the forced sign flip then slows the approach. An earlier
        # prototype reproduced it.
        expected=False,
    ),
    Claim(
        "pe-ss-near-setpoint-active",
        "fig4_15",
        "State space: near the set-point the PE constraint becomes active (two QPs)",
        "share of steps from reaching 0.9 to k = 200 with the PE constraint active (0 if never)",
        ">= 0.5",
        E,
        ("ss-full-state",),
        _near_setpoint_two_qps("ss-full-state"),
        seeded=True,
        # Holds where the output reaches 0.9 before k = 200 (PE-active share 1.0 in 10 of the
        # 12 such seeds of 0-19, 0.91 and 0.42 in the others); in the other 8 it never does
        # (see pe-ss-tracks), the window is empty and the claim fails.
        expected=False,
    ),
    Claim(
        "pe-ssk-estimates",
        "fig4_16",
        "Kalman filter case: the estimates converge",
        "max-abs ARMA estimate error at the last step",
        f"< {THETA_TOL}",
        E,
        ("ss-kalman",),
        _ss_estimates("ss-kalman"),
        seeded=True,
        trivial=theta_held(("ss-kalman",)),
    ),
    Claim(
        "pe-ssk-leaves-rest",
        "fig4_16",
        "Kalman filter case: from the zero steady state the PE-MPC drives the plant away from rest",
        "rms of the input-driven state (x+ = A x + B u, w = 0) from k = P + 1 to k = 199, "
        "over sd(v)",
        f"> {AWAY_FACTOR:g}",
        E,
        ("ss-kalman",),
        _ssk_leaves_rest,
        seeded=True,
        # Threshold from the wording ("away from the steady state"): the input alone moves
        # the plant by more than three measurement-noise sd's; a zero input gives 0
        # (tests/test_ledger_claims.py). Measured on seeds 0-49 before the chapter-4
        # decision-rule change of issue 26: 5.4-15.8 (median 9.1), all seeds hold.
    ),
    Claim(
        "pe-ssk-follows-sine",
        "fig4_16",
        "Kalman filter case: from k = 200 the output follows the sinusoidal set-point "
        "(Fig 4.16(a) shows it on the dashed set-point)",
        "amplitude of y at the set-point's frequency (least squares, k >= 200) over the "
        "set-point's amplitude",
        f">= {SINE_FOLLOW}",
        E,
        ("ss-kalman",),
        _ssk_follows_sine,
        seeded=True,
        # Does not reproduce: with R = 1000 on delta u and |u| <= 0.1 the loop answers the
        # sinusoid (amplitude 0.5, period 100) with an output amplitude of 0.05-0.24
        # (ratio 0.10-0.48, median 0.29, seeds 0-49, measured before the chapter-4
        # decision-rule change of issue 26); the thesis's figure shows the output on the
        # set-point. y = y_s gives 1, y = 0 gives 0 (tests/test_ledger_claims.py).
        expected=False,
    ),
    Claim(
        "pe-ssk-sine-pe-inactive",
        "fig4_17",
        "Kalman filter case: after k = 200 (sinusoidal set-point) both PE constraints inactive",
        "share of steps k >= 200 solved by the plain QP (PE on input lags)",
        f">= {ONE_QP_SHARE}",
        E,
        ("ss-kalman",),
        _sine_pe_inactive("ss-kalman"),
        seeded=True,
        # Does not reproduce: the sluggish loop (R = 1000 on delta u) follows the sinusoid
        # with a small amplitude, which does not excite enough; plain-QP share median 0.20.
        expected=False,
    ),
    Claim(
        "pe-ssk-sine-pe-inactive-arma",
        "fig4_17",
        "As above, with PE on the RLS regressor [y_{k-1}, u_{k-1}] (4.35)",
        "share of steps k >= 200 solved by the plain QP (PE on [y, u])",
        f">= {ONE_QP_SHARE}",
        E,
        ("ss-kalman-arma",),
        _sine_pe_inactive("ss-kalman-arma"),
        seeded=True,
        # Does not reproduce with PE on [y, u] either: median plain-QP share 0.56.
        expected=False,
    ),
    Claim(
        "pe-ssk-two-peaks",
        "fig4_18",
        "Kalman filter case: input and output spectra have two peaks each",
        "max over u, y of |non-DC spectral peaks (> 10 % of max) - 2|, k >= 200",
        "== 0",
        E,
        ("ss-kalman",),
        _ssk_peaks,
        seeded=True,
        # Does not reproduce: the input spectrum over k >= 200 is broadband (the PE-forced
        # moves are aperiodic), with many local maxima above 10 % of the largest (median
        # 40 more than two over seeds 0-49); at least two are present in 90 % of seeds.
        expected=False,
    ),
    Claim(
        "pe-ssk-kf-follows",
        "fig4_18",
        "Kalman filter case: the state estimate follows the state",
        "rms(x - x_hat) for k >= 50",
        "< sd of v (0.025)",
        E,
        ("ss-kalman",),
        _ssk_kf,
        seeded=True,
        trivial=trivial_estimate(("ss-kalman",), "prior"),
        # Borderline: rms(x - x_hat) median 0.024, below sd(v) in 58 % of seeds. The filter
        # runs on the RLS model (wrong before the first update at k = 50), so its error is
        # above the ~0.014 of a filter with the true model.
        expected=False,
    ),
]

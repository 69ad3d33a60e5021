"""Claims of chapter 3 (Figs 3.2-3.35), on the 18 thesis runs (one trace each).

The floor is the same fixed sequence in every run (as in the thesis); the altimeter noise is
seeded by ``run.seed``. Statistics come from ``metrics.auv`` recomputed on the traces.
"""

from __future__ import annotations

from empc_cli.claims import Claim, run_metrics, trivial_estimate
from empc_cli.core.trace import Trace

from .metrics import UNMEASURED_STATES, auv_metrics

OFFSETS = (20, 50, 100)
OSCILLATION_RATIO = 5.0  # "far above": total variation at least 5x the C4 run's
SMOOTH_MAX_REVERSALS = 2  # "smooth": at most 2 large (> 0.05 rad) reversals of delta beta
COND_RATIO = 0.5  # "well below": median cond(H) of C4 at most half of C3's
NMP_MIN_RISE_M = 0.005  # a first rise of kappa by at least 5 mm counts as moving the wrong way
EKF_MAX_RMS_M = 0.2  # EKF kappa error below the altimeter noise sd (the raw measurement)
# Section 3.5 read as a measurable statement (fixed before the C7 runs): the state-dependent
# weight "gets most of the benefit" of solving the NLP if C4 recovers at least half of the
# closed-loop cost reduction from C3 (one QP, R_c) to C7 (SQP to convergence, R_c), at 50 and
# 100 m, where C3 oscillates.
BENEFIT_SHARE = 0.5
# Heading backward. Section 3.2.2: Q_c is "a penalty on the angle theta in order to avoid the
# vehicle heading backward"; section 3.3, C4 from 50 m: "without any potentially dangerous
# transient". Read (fixed before any multi-seed run was looked at): the nose never passes the
# vertical dive theta_v = -pi/2 (section 3.3 draws it as "the shortest path" down; past it
# the vehicle points backwards) and x_c never runs back by more than 1 m, less than half
# the 2.5 m hull of the chosen vehicle: a drift within the vehicle's own length, invisible
# on the thesis's trajectory plots (x axes of 100-150 m), is not "heading backward".
BACKWARD_MARGIN_M = 1.0
# "the EKF state estimation gives very satisfactory estimates" (section 3.3, read from Fig
# 3.3(a)), applied to the states the altimeter does not measure (theta, w, q, x_f). Fixed
# before any multi-seed run was looked at: very satisfactory = rms error after the first
# 10 s at most a quarter of the state's own sd over the same window, i.e. the estimate
# explains >= 94 % of the state's variance (on a panel spanning ~4 sd the two curves stay
# within 1/16 of its height). x_hat = 0 or held at the prior scores >= 1.
EKF_MAX_ERROR_OVER_SPREAD = 0.25
# Section 3.5: with the constant weight "the linearized model used in the MPC produces then
# an ill-conditioned optimization problem"; section 3.4.2: with an ill-conditioned H "a small
# error in H (stemming from a small model error) can lead to a large error in H^-1" (3.49).
# Read (fixed before any run was looked at): cond(H) > 100, where a 1 % relative error of H
# can move the unconstrained plan (3.49) by up to 100 % (relative error <= cond(H) x 1 %).
COND_LARGE = 100.0


def case(controller: str, offset: int) -> str:
    return f"{controller}-offset{offset}"


def _metric(traces: dict[str, Trace], ctl: str, offset: int, key: str) -> float:
    return float(run_metrics(traces[case(ctl, offset)], auv_metrics)[key])


def _converged(ctls: tuple[str, ...], offsets: tuple[int, ...], want: bool):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        hits = [_metric(traces, c, o, "converged") == float(want) for c in ctls for o in offsets]
        return all(hits), float(sum(hits))

    return predicate


def _c3_oscillates(traces: dict[str, Trace]) -> tuple[bool, float]:
    ratios = [
        _metric(traces, "C3", o, "input_total_variation")
        / _metric(traces, "C4", o, "input_total_variation")
        for o in (50, 100)
    ]
    rev_c3 = min(_metric(traces, "C3", o, "reversals") for o in (50, 100))
    rev_c4 = max(_metric(traces, "C4", o, "reversals") for o in (50, 100))
    return min(ratios) > OSCILLATION_RATIO and rev_c3 > 5 * max(rev_c4, 1.0), min(ratios)


def _c4_benefit_share(traces: dict[str, Trace]) -> tuple[bool, float]:
    shares = []
    for o in (50, 100):
        j3, j4, j7 = (_metric(traces, c, o, "closed_loop_cost") for c in ("C3", "C4", "C7"))
        shares.append((j3 - j4) / (j3 - j7) if j3 > j7 else float("nan"))
    worst = min(shares)  # NaN (C7 no better than C3) compares False
    return bool(worst >= BENEFIT_SHARE), worst


def _c4_cheaper_than_c7(traces: dict[str, Trace]) -> tuple[bool, float]:
    ratio = min(
        _metric(traces, "C7", o, "median_step_time_s")
        / _metric(traces, "C4", o, "median_step_time_s")
        for o in OFFSETS
    )
    return ratio > 1.0, ratio


def _smooth(ctl: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        worst = max(_metric(traces, ctl, o, "reversals") for o in OFFSETS)
        return worst <= SMOOTH_MAX_REVERSALS, worst

    return predicate


def _grows(ctl: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        tv = [_metric(traces, ctl, o, "input_total_variation") for o in OFFSETS]
        reversals_100 = _metric(traces, ctl, 100, "reversals")
        return tv[0] < tv[1] < tv[2] and reversals_100 > SMOOTH_MAX_REVERSALS, reversals_100

    return predicate


def _cond_lower(offset: int, bound: float = COND_RATIO):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        ratio = _metric(traces, "C4", offset, "median_cond_hessian_transient") / _metric(
            traces, "C3", offset, "median_cond_hessian_transient"
        )
        return ratio < bound, ratio

    return predicate


def _non_minimum_phase(traces: dict[str, Trace]) -> tuple[bool, float]:
    tr = traces[case("C1", 20)]
    kappa = tr.x.col("kappa")
    first = tr.t <= 2.0
    rise = float(kappa[first].max() - kappa[0])
    dives = tr.u.values[0, 0] > 0  # the first move pushes the nose down
    return dives and rise > NMP_MIN_RISE_M, rise


def _saturates(traces: dict[str, Trace]) -> tuple[bool, float]:
    tr = traces[case("C1", 20)]
    bound = tr.config["mpc"]["beta_max_rad"]
    first = abs(float(tr.u.values[0, 0]))
    return abs(first - bound) < 1e-9, first


def _worst_converged(traces: dict[str, Trace], key: str) -> float:
    """Max of metric ``key`` over the converged runs; NaN (the claim fails) if none is."""
    values = [
        float(m[key])
        for m in (run_metrics(t, auv_metrics) for t in traces.values())
        if m["converged"]
    ]
    return max(values) if values else float("nan")


def _ekf_accurate(traces: dict[str, Trace]) -> tuple[bool, float]:
    worst = _worst_converged(traces, "ekf_kappa_rms_error_m")
    return bool(worst < EKF_MAX_RMS_M), worst


def _ekf_unmeasured(state: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        worst = _worst_converged(traces, f"ekf_{state}_error_over_spread")
        return bool(worst <= EKF_MAX_ERROR_OVER_SPREAD), worst

    return predicate


def _no_heading_backward(offset: int):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        m = run_metrics(traces[case("C4", offset)], auv_metrics)
        drift = float(m["backward_drift_m"])
        upright = m["time_theta_below_vertical_s"] == 0.0
        return bool(upright and drift <= BACKWARD_MARGIN_M), drift

    return predicate


def _c2_50_fails(traces: dict[str, Trace]) -> tuple[bool, float]:
    """C2 from 50 m does not converge; the value shown is its backward drift of x_c (m)."""
    m = run_metrics(traces[case("C2", 50)], auv_metrics)
    return not m["converged"], float(m["backward_drift_m"])


def _converges_here(ctl: str, offset: int):
    """Claim.here: whether the run converges, its settling time, drift and time past -pi/2."""

    def here(traces: dict[str, Trace]) -> str:
        m = run_metrics(traces[case(ctl, offset)], auv_metrics)
        outcome = (
            f"converges (settles in {float(m['settling_time_s']):.1f} s)"
            if m["converged"]
            else "does not converge"
        )
        return (
            f"{ctl} from {offset} m {outcome} after {float(m['backward_drift_m']):.1f} m of "
            f"backward drift of x_c and {float(m['time_theta_below_vertical_s']):.1f} s with "
            "theta < -pi/2"
        )

    return here


def _backward_here(offset: int):
    """Claim.here of the heading-backward claims: time past the vertical beside the drift."""

    def here(traces: dict[str, Trace]) -> str:
        m = run_metrics(traces[case("C4", offset)], auv_metrics)
        return (
            f"C4 from {offset} m spends {float(m['time_theta_below_vertical_s']):.1f} s with "
            f"theta < -pi/2 (past the vertical dive) and drifts "
            f"{float(m['backward_drift_m']):.1f} m backward"
        )

    return here


def _grows_here(ctl: str):
    """Claim.here of the oscillation claims: the total variation at each offset."""

    def here(traces: dict[str, Trace]) -> str:
        tv = [_metric(traces, ctl, o, "input_total_variation") for o in OFFSETS]
        trend = "rises" if tv[0] < tv[1] < tv[2] else ("falls" if tv[0] > tv[1] > tv[2] else "")
        path = " -> ".join(f"{v:.3g}" for v in tv)
        offsets = ", ".join(f"{o}" for o in OFFSETS)
        word = f"{trend} with the offset" if trend else "is not monotone in the offset"
        reversals = int(_metric(traces, ctl, 100, "reversals"))
        return (
            f"{ctl}'s input total variation {word}: {path} rad from {offsets} m, "
            f"{reversals} large reversals from 100 m"
        )

    return here


def _cond_here(traces: dict[str, Trace]) -> str:
    cond = _metric(traces, "C3", 100, "median_cond_hessian_transient")
    side = "above" if cond > COND_LARGE else "below"
    return (
        f"C3 from 100 m has median cond(H) {cond:.3g} over the transient, {side} "
        f"{COND_LARGE:g}; tableS3_5 gives cond(H) against the horizon and the speed"
    )


def _cond_large(traces: dict[str, Trace]) -> tuple[bool, float]:
    cond = _metric(traces, "C3", 100, "median_cond_hessian_transient")
    return bool(cond > COND_LARGE), cond


ALL = tuple(case(c, o) for c in ("C1", "C2", "C3", "C4", "C5", "C6") for o in OFFSETS)


# the even figures 3.2-3.32, where the unmeasured states and their estimates are drawn
STATE_FIGURES = "fig3_" + ",".join(f"{n:02d}" for n in range(2, 33, 2))


def _ekf_unmeasured_claim(state: str) -> Claim:
    return Claim(
        f"auv-ekf-{state.replace('_', '')}-accurate",
        STATE_FIGURES,
        f"section 3.3: the EKF gives very satisfactory estimates, here of the unmeasured {state}",
        f"max over converged runs of rms({state}_hat - {state}) / sd({state}) after 10 s",
        f"<= {EKF_MAX_ERROR_OVER_SPREAD}",
        "auv",
        ALL,
        _ekf_unmeasured(state),
        trivial=trivial_estimate(ALL, "zero"),
        # Finding for x_f (the floor filter): its error is about its own spread (ratio 0.93
        # in the seed-0 figure runs; theta, w, q: 0.07-0.15). Measured reason: the EKF's own
        # posterior sd of x_f after 10 s is 0.90-0.93 of x_f's sd (estimator/P of C1-20,
        # C4-20, C4-100): the altimeter hardly informs x_f, which reaches kappa only through
        # two integrations (theta' = q + C_f x_f (3.15), kappa' ~ u sin(theta) (3.16)) under
        # 0.2 m noise; x_hat_f follows x_f with correlation 0.4-0.5.
        expected=state != "x_f",
    )


CLAIMS = [
    Claim(
        "auv-nmp-start",
        "fig3_03",
        "non-minimum phase: the first rudder move (dive) first lifts the vehicle",
        "max kappa over the first 2 s minus kappa_0, C1 from 20 m",
        f"> {NMP_MIN_RISE_M} m",
        "auv",
        (case("C1", 20),),
        _non_minimum_phase,
    ),
    Claim(
        "auv-input-saturates",
        "fig3_03",
        "the input constraint is hit in the first steps",
        "|beta_0|, C1 from 20 m",
        "= beta_max",
        "auv",
        (case("C1", 20),),
        _saturates,
    ),
    Claim(
        "auv-lti-20-succeeds",
        "fig3_02-05",
        "C1 and C2 reach 10 m altitude from 20 m and follow the floor",
        "converged runs (|kappa| < 1.5 m over the last 20 s, no loop)",
        "2 of 2",
        "auv",
        (case("C1", 20), case("C2", 20)),
        _converged(("C1", "C2"), (20,), True),
    ),
    Claim(
        "auv-c1-50-fails",
        "fig3_06-07",
        "C1 fails from 50 m (the LTI model is too poor)",
        "runs that do not converge (loop or no convergence)",
        "1 of 1",
        "auv",
        (case("C1", 50),),
        _converged(("C1",), (50,), False),
    ),
    Claim(
        "auv-c2-50-fails",
        "fig3_08-09",
        "C2 fails from 50 m as well (the variable weight is not enough)",
        "backward drift of x_c [m] of C2 from 50 m (the claim reads whether it converges)",
        "not converged",
        "auv",
        (case("C2", 50),),
        _c2_50_fails,
        here=_converges_here("C2", 50),
        # Finding: with our (chosen) vehicle parameters C2 converges from 50 m without a loop
        # (settling about as late as C4, table3_1); it loops from 100 m. The offset where C2
        # starts to fail is shown by the sweep (figS3_1). It converges heading backward: the
        # value shown is its backward drift (table3_1: backward drift, time past the
        # vertical). The readings under which it fails as the thesis says: tableS3_6.
        expected=False,
    ),
    Claim(
        "auv-ltv-succeed",
        "fig3_10-33",
        "C3-C6 follow the floor from 20, 50 and 100 m",
        "converged runs",
        "12 of 12",
        "auv",
        tuple(case(c, o) for c in ("C3", "C4", "C5", "C6") for o in OFFSETS),
        _converged(("C3", "C4", "C5", "C6"), OFFSETS, True),
    ),
    Claim(
        "auv-ltv-100-over-seeds",
        "fig3_18-21,30-33",
        "C3-C6 follow the floor from 100 m (the thesis shows one noise realisation)",
        "converged runs of C3, C4, C5, C6 from 100 m on one altimeter-noise seed",
        "4 of 4",
        "auv",
        tuple(case(c, 100) for c in ("C3", "C4", "C5", "C6")),
        _converged(("C3", "C4", "C5", "C6"), (100,), True),
        seeded=True,
        # With S = Q (3.45) C4-C6 converge from 100 m on seeds 0-49 and C3 on 47 of them (it
        # loops on seeds 31, 35, 45): 94 %, above the 90 % rule. With the DARE's S it was
        # a finding: C3 looped on some noise seeds from 70 to 120 m (13/25 successes from
        # 100 m in a 25-seed sweep); other readings: tableS3_6 (seed 0).
    ),
    Claim(
        "auv-c3-oscillates",
        "fig3_15,19",
        "C3 from 50 and 100 m: large input oscillations in the transient",
        "min over 50/100 m of TV(C3)/TV(C4); C3 reversals > 5x C4's",
        f"> {OSCILLATION_RATIO}",
        "auv",
        tuple(case(c, o) for c in ("C3", "C4") for o in (50, 100)),
        _c3_oscillates,
        # Finding under the spec's reading S = Q (3.45): C3 chatters from 100 m (reversals
        # and total variation far above C4's, table3_1) but not from 50 m, where its input is
        # as smooth as C4's. It holds with the DARE's S (whose larger terminal weight on
        # kappa makes C3 aggressive from 50 m too) at the spec's Np; readings: tableS3_6.
        expected=False,
    ),
    Claim(
        "auv-c4-smooth",
        "fig3_13,17,21",
        "C4 input smooth from every offset",
        "max over offsets of beta reversals > 0.05 rad",
        f"<= {SMOOTH_MAX_REVERSALS}",
        "auv",
        tuple(case("C4", o) for o in OFFSETS),
        _smooth("C4"),
    ),
    Claim(
        "auv-c5-oscillation-grows",
        "fig3_23,27,31",
        "C5 input oscillations larger from larger offsets",
        "TV increasing over 20 < 50 < 100 m; reversals at 100 m",
        f"increasing and > {SMOOTH_MAX_REVERSALS}",
        "auv",
        tuple(case("C5", o) for o in OFFSETS),
        _grows("C5"),
        here=_grows_here("C5"),
    ),
    Claim(
        "auv-c6-oscillation-grows",
        "fig3_25,29,33",
        "C6 input oscillations larger from larger offsets",
        "TV increasing over 20 < 50 < 100 m; reversals at 100 m",
        f"increasing and > {SMOOTH_MAX_REVERSALS}",
        "auv",
        tuple(case("C6", o) for o in OFFSETS),
        _grows("C6"),
        here=_grows_here("C6"),
        # Finding: C6 stays smooth from every
        # offset. With the state-dependent weight R = kappa^2 + 150 the large-offset moves
        # are damped hard, so the poor within-horizon accuracy of the LTV-LTI model never
        # shows as oscillation; C5 (constant weight) does oscillate, as the thesis says.
        expected=False,
    ),
    Claim(
        "auv-cond-100",
        "fig3_34",
        "state-dependent weight: much lower Hessian condition number, 100 m",
        "median cond(H) over the transient, C4 / C3",
        f"< {COND_RATIO}",
        "auv",
        (case("C3", 100), case("C4", 100)),
        _cond_lower(100),
        # Finding under the spec's reading S = Q (3.45): cond(H) = (l_max + 2R) / (l_min + 2R)
        # with l the eigenvalues of 2 Bhat' Qhat Bhat, l_min ~ 0; with S = Q, l_max / R_c is
        # ~0.4 (tableS3_5), so C3's cond(H) is already ~1.4 and no weight can bring it below
        # 1, i.e. the ratio stays above ~0.7. It holds with the DARE's S or Bhat (3.44),
        # whose l_max is larger (tableS3_6).
        expected=False,
    ),
    Claim(
        "auv-cond-20-lower",
        "fig3_35",
        "state-dependent weight: lower Hessian condition number, 20 m",
        "median cond(H) over the transient, C4 / C3",
        "< 1",
        "auv",
        (case("C3", 20), case("C4", 20)),
        _cond_lower(20, 1.0),
    ),
    Claim(
        "auv-cond-20-much-lower",
        "fig3_35",
        "state-dependent weight: much lower Hessian condition number, 20 m",
        "median cond(H) over the transient, C4 / C3",
        f"< {COND_RATIO}",
        "auv",
        (case("C3", 20), case("C4", 20)),
        _cond_lower(20),
        # Finding: from 20 m the transient is short and kappa small, so R(k) = kappa^2 + 150
        # rises to at most 550: cond(H) is lower with the weight, but not halved, under
        # every reading (tableS3_6).
        expected=False,
    ),
    Claim(
        "auv-ekf-accurate",
        "fig3_02-32",
        "the EKF estimate is good in every successful run",
        "max over converged runs of rms(kappa_hat - kappa) after 10 s",
        f"< {EKF_MAX_RMS_M} m (altimeter sd)",
        "auv",
        ALL,
        _ekf_accurate,
        trivial=trivial_estimate(ALL, "zero"),
    ),
    *(_ekf_unmeasured_claim(state) for state in UNMEASURED_STATES),
    Claim(
        "auv-c4-50-no-backward",
        "fig3_16-17",
        "C4 from 50 m: no 'potentially dangerous transient', Q_c keeps the vehicle from "
        "heading backward (sections 3.3, 3.2.2)",
        "C4 from 50 m: time with theta < -pi/2 and backward drift of x_c [m, value shown]",
        f"0 s and <= {BACKWARD_MARGIN_M:g} m",
        "auv",
        (case("C4", 50),),
        _no_heading_backward(50),
        here=_backward_here(50),
        seeded=True,
        # Holds under S = Q (3.45) (the spec's reading on seeds 0-49; other readings:
        # tableS3_6, seed 0). With the DARE's S it does not: its larger
        # terminal weight on kappa (the cost (3.29) hardly resists a steep dive far from the
        # target, Q_c theta^2 = 25 at the vertical against kappa^2 = 2500 at 50 m) makes C4
        # dive past the vertical and run back (docs/deviations.md, chapter 3).
    ),
    Claim(
        "auv-c4-100-no-backward",
        "fig3_20-21",
        "C4 from 100 m: Q_c keeps the vehicle from heading backward (section 3.2.2)",
        "C4 from 100 m: time with theta < -pi/2 and backward drift of x_c [m, value shown]",
        f"0 s and <= {BACKWARD_MARGIN_M:g} m",
        "auv",
        (case("C4", 100),),
        _no_heading_backward(100),
        here=_backward_here(100),
        seeded=True,
        # Holds under S = Q (3.45) at the spec's Np (on seeds 0-49); with the DARE's S, C4
        # runs back more than 1 m (other readings: tableS3_6, seed 0).
    ),
    Claim(
        "auv-cond-c3-100-large",
        "fig3_34",
        "section 3.5: with the constant weight the linearised model gives an ill-conditioned "
        "QP (C3 from 100 m)",
        "median cond(H) (3.43) of C3 from 100 m over the transient",
        f"> {COND_LARGE:g}",
        "auv",
        (case("C3", 100),),
        _cond_large,
        here=_cond_here,
        # Finding under the spec's reading (S = Q, Bhat (3.42)): R_c = 150 dominates H.
        # tableS3_5 measures why: cond(H) = (l_max + R_c) / (l_min + R_c) with l the
        # eigenvalues of Bhat' Qhat Bhat, l_min ~ 0, so cond(H) ~ 1 + l_max / R_c, and
        # l_max / R_c is small at Np = 30, u0 = 1.2 m/s; it is large only with a longer
        # horizon or a faster vehicle. With Bhat (3.44), whose sums of powers grow along
        # the horizon, it holds with the DARE's S (tableS3_6): "ill-conditioned" depends on
        # the reading of (3.44).
        expected=False,
    ),
    Claim(
        "auv-c7-succeeds",
        "figS3_2",
        "C7 (SQP nonlinear MPC, beyond the thesis) succeeds from 20, 50 and 100 m",
        "converged runs (|kappa| < 1.5 m over the last 20 s, no loop)",
        "3 of 3",
        "auv",
        tuple(case("C7", o) for o in OFFSETS),
        _converged(("C7",), OFFSETS, True),
        hypothesis=True,
    ),
    Claim(
        "auv-c4-most-of-nlp-benefit",
        "figS3_2",
        "section 3.5: the state-dependent weight (C4) gets most of the benefit of solving the "
        "nonlinear problem (C7)",
        "min over 50, 100 m of (J_C3 - J_C4) / (J_C3 - J_C7), J = closed-loop cost",
        f">= {BENEFIT_SHARE}",
        "auv",
        tuple(case(c, o) for c in ("C3", "C4", "C7") for o in (50, 100)),
        _c4_benefit_share,
        # Finding: C3's single QP already reaches C7's closed-loop cost (with S = Q the same
        # to 3 digits at 50 and 100 m, table3_2; the share is then undefined, NaN, and
        # fails); C4 pays for its smooth input with a higher cost. What C4 does get for one
        # QP is C7's smoothness (total variation, table3_2), not its cost. Readings under
        # which it holds: tableS3_6.
        expected=False,
    ),
    Claim(
        "auv-c4-cheaper-than-c7",
        "figS3_2",
        "section 3.5: C4 costs one QP per step, less time than the SQP of C7",
        "min over 20, 50, 100 m of median step time C7 / C4",
        "> 1",
        "auv",
        tuple(case(c, o) for c in ("C4", "C7") for o in OFFSETS),
        _c4_cheaper_than_c7,
    ),
]

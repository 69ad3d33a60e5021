"""Claims of Figures 5.6 (EKF fails), 5.7 (UKF works), section 5.4, and figS5_2 (PF)."""

from __future__ import annotations

import numpy as np

from empc_cli.claims import Claim, run_metrics, trivial_estimate
from empc_cli.core.trace import Trace

from .grid_bayes import unobservable_bayes_estimate
from .metrics import ZERO_BAND, restoring_force_z, unobservable_metrics

GAIN_COLLAPSED = 0.01  # |K| below this is "the gain is ~0"
CONTROL_ZERO = 0.01  # mean |u| below this is "the control is ~0"
# One boundary separates "drifts" from "regulated near 0" : rms over
# the last half of 0.5, five one-step process-noise sd. A first choice of 0.3 for the UKF
# side, made before any run, lay inside the UKF loop's own stationary spread (0.31-0.35 over
# seeds 0-19): near x = 0 the measurement x^3 carries almost no information (x = 0.3 gives
# 0.027 against a noise sd of 0.32), so no filter can hold the state tighter. See README.
DRIFT_RMS = 0.5
# "The state drifts" = no restoring force acts on it: the mean-reversion coefficient of x
# over the last half is not significantly positive (z < 2, a one-sided 2-sigma test). A first
# statistic, rms x > 0.5 in >= 80 % of seeds, held in 76 % of 50 seeds: the loop stops acting
# in every seed, but how far a random walk wanders in 100 steps is itself random.
RESTORING_Z = 2.0
# "The filter is able to estimate the state" (section 5.4) must mean more than the constant
# estimate 0, which the old bound rms(x - x_hat) < 0.5 let pass (seed 1: error rms 0.353
# against a state rms of 0.349). An estimate "estimates the state" when its error is smaller
# than the state itself: rms(x - x_hat) < 0.7 rms(x) over the last half, i.e. it explains at
# least half of the state's mean square (1 - 0.7^2 = 0.51). Threshold chosen from the thesis's
# words before any multi-seed run of this statistic; only the seed-1 numbers above had been
# seen (they come from the issue that asked for it). x_hat = 0 gives exactly 1, x_hat held at
# the prior 0.5 more than 1.
TRACKING_RATIO = 0.7
# "No drift in the state estimation" (section 5.4): the estimation error x - x_hat is pulled
# back towards 0, i.e. its mean-reversion z-score (RESTORING_Z, the test of a random walk)
# over the run after the first NO_DRIFT_FROM steps is at least RESTORING_Z. The EKF's
# collapsed estimate (x_hat = 0 while x drifts) is the failure it must catch.
NO_DRIFT_FROM = 20


def _m(traces: dict[str, Trace], case: str) -> dict[str, float | int]:
    return run_metrics(traces[case], unobservable_metrics)


def _ekf_gain(traces: dict[str, Trace]) -> tuple[bool, float]:
    m = _m(traces, "ekf")
    value = float(m["median_abs_gain_last_half"])
    return m["k_estimate_reaches_zero"] >= 0 and value < GAIN_COLLAPSED, value


def _ekf_control_zero(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "ekf")["mean_abs_u_last_half"])
    return value < CONTROL_ZERO, value


def _ekf_drift(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "ekf")["restoring_z_last_half"])
    return value < RESTORING_Z, value


def _ukf_regulates(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "ukf")["rms_x_last_half"])
    return value < DRIFT_RMS, value


def _tracking_ratio(m: dict[str, float | int]) -> float:
    """rms(x - x_hat) / rms(x) over the last half: 1 for x_hat = 0."""
    return float(m["rms_estimate_error_last_half"]) / float(m["rms_x_last_half"])


def _tracks(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        value = _tracking_ratio(_m(traces, case))
        return value < TRACKING_RATIO, value

    return predicate


def _no_drift(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        tr = traces[case]
        error = tr.x.col("x") - tr.x_hat.col("x")
        value = restoring_force_z(error[NO_DRIFT_FROM:])
        return value >= RESTORING_Z, value

    return predicate


def bayes_tracking_ratio(tr: Trace) -> float:
    """rms(x - x_bayes) / rms(x) over the last half, x_bayes the exact posterior mean
    (grid_bayes.py) from the run's own inputs and measurements: the least any estimator's
    error can be on these records, in expectation."""
    x = tr.x.col("x")
    x_bayes = unobservable_bayes_estimate(tr.config, tr.u.values[:, 0], tr.y.values[:, 0])
    half = slice(tr.steps // 2, None)
    return float(np.sqrt(np.mean((x - x_bayes)[half] ** 2)) / np.sqrt(np.mean(x[half] ** 2)))


def _bayes_cannot_track(case: str):
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        value = bayes_tracking_ratio(traces[case])
        return value >= TRACKING_RATIO, value

    return predicate


def _ukf_beats_ekf(traces: dict[str, Trace]) -> tuple[bool, float]:
    """Same seed = same noise sequences in both loops (common random numbers)."""
    ratio = float(_m(traces, "ukf")["rms_x_last_half"] / _m(traces, "ekf")["rms_x_last_half"])
    return ratio < 1.0, ratio


def _pf_regulates(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = float(_m(traces, "pf")["rms_x_last_half"])
    return value < DRIFT_RMS, value


def _pf_error_below_ukf(traces: dict[str, Trace]) -> tuple[bool, float]:
    """Same plant noise in both loops; the PF's own draws come from a separate stream. The
    comparison alone: whether either filter estimates the state is unobs-*-tracks."""
    ratio = float(_m(traces, "pf")["rms_estimate_error_last_half"]) / float(
        _m(traces, "ukf")["rms_estimate_error_last_half"]
    )
    return ratio < 1.0, ratio


CLAIMS = [
    Claim(
        "unobs-ekf-gain-collapse",
        "fig5_06",
        "EKF: once the estimate reaches 0 the Kalman gain is ~0 and the estimate stays there",
        f"median |K| over the last half, given |x_hat| < {ZERO_BAND} was reached",
        f"< {GAIN_COLLAPSED}",
        "unobservable",
        ("ekf",),
        _ekf_gain,
        seeded=True,
    ),
    Claim(
        "unobs-ekf-control-zero",
        "fig5_06",
        "EKF: with the estimate at 0 the NMPC applies ~0 control",
        "mean |u| over the last half",
        f"< {CONTROL_ZERO}",
        "unobservable",
        ("ekf",),
        _ekf_control_zero,
        seeded=True,
    ),
    Claim(
        "unobs-ekf-state-drifts",
        "fig5_06",
        "EKF: the true state drifts (no control acts on it, a random walk)",
        "z-score of the mean-reversion coefficient of x over the last half",
        f"< {RESTORING_Z}",
        "unobservable",
        ("ekf",),
        _ekf_drift,
        seeded=True,
    ),
    Claim(
        "unobs-ukf-regulates",
        "fig5_07",
        "UKF: NMPC regulates the true state near 0",
        "rms of the true x over the last half",
        f"< {DRIFT_RMS}",
        "unobservable",
        ("ukf",),
        _ukf_regulates,
        seeded=True,
    ),
    Claim(
        "unobs-ukf-tracks",
        "fig5_07",
        "UKF: the filter is able to estimate the state",
        "rms(x - x_hat) / rms(x) over the last half (1 for x_hat = 0)",
        f"< {TRACKING_RATIO}",
        "unobservable",
        ("ukf",),
        _tracks("ukf"),
        seeded=True,
        trivial=trivial_estimate(("ukf",), "zero"),
        # FINDING: holds in none of seeds 0-9 (the 200-step NMPC runs were too slow on the
        # loaded build machine for 50 seeds; the old bound rms(x - x_hat) < 0.5 held in all
        # 10): median ratio 0.97 (0.93-1.01), correlation of x_hat with x 0.16-0.38. The UKF's
        # estimate is barely better than x_hat = 0: near x = 0 the measurement x^3 carries
        # almost no information (x = 0.3 gives 0.027 against a noise sd of 0.32), so the
        # estimate reacts only to the larger excursions. That is enough for the loop to
        # regulate (unobs-ukf-regulates) but not to "estimate the state". Structural, not a
        # weakness of the UKF: the exact Bayes filter on the same records does no better
        # (unobs-bayes-ukf-loop), so no estimator can pass at these noise levels. "No drift of
        # the estimate", the other half of the thesis's sentence, is unobs-ukf-no-drift.
        expected=False,
    ),
    Claim(
        "unobs-ukf-no-drift",
        "fig5_07",
        "UKF: there is no drift in the state estimation",
        f"mean-reversion z-score of x - x_hat from k = {NO_DRIFT_FROM} to the end",
        f">= {RESTORING_Z}",
        "unobservable",
        ("ukf",),
        _no_drift("ukf"),
        seeded=True,
        # Threshold: the random-walk test of unobs-ekf-state-drifts, reused (a drifting error
        # has |z| < 2 in ~95 % of runs); window from k = 20, past the start at x0 = 0.5. The
        # EKF loop's error fails it (tests/test_ledger_claims.py). A constant estimate in
        # the UKF's own loop would pass: the claim is about drift, the accuracy is
        # unobs-ukf-tracks. Holds in 98 % of seeds 0-49 (z median 2.84, 1.81-3.97); the EKF
        # loop's error: 2 % (median 0.63, -1.33-2.06).
    ),
    Claim(
        "unobs-bayes-ukf-loop",
        "fig5_07",
        "Structural bound: on the UKF loop's own records the exact Bayes filter cannot "
        "estimate the state either",
        "rms(x - x_bayes) / rms(x) over the last half, x_bayes the exact grid posterior mean",
        f">= {TRACKING_RATIO}",
        "unobservable",
        ("ukf",),
        _bayes_cannot_track("ukf"),
        seeded=True,
        hypothesis=True,
        # The posterior mean is the least-squares estimate of x_k given u and y (grid_bayes.py,
        # tested against the Kalman filter), so if it fails unobs-ukf-tracks's threshold no
        # filter can pass it on average. Holds in all of seeds 0-49: median 0.967 (0.828-1.08),
        # the UKF's own 0.968; on the EKF loop's records, where |x| ~ 1 and x^3 is
        # informative, the same filter gets 0.008-0.48 (seeds 0-18).
    ),
    Claim(
        "unobs-ukf-beats-ekf",
        "fig5_07",
        "UKF in the loop holds the state closer to 0 than the EKF (same noise)",
        "rms x (UKF loop) / rms x (EKF loop), last half, same seed",
        "< 1",
        "unobservable",
        ("ekf", "ukf"),
        _ukf_beats_ekf,
        seeded=True,
    ),
    Claim(
        "unobs-pf-regulates",
        "figS5_2",
        "PF (beyond the thesis): NMPC regulates the true state near 0",
        "rms of the true x over the last half",
        f"< {DRIFT_RMS}",
        "unobservable",
        ("pf",),
        _pf_regulates,
        seeded=True,
        hypothesis=True,
    ),
    Claim(
        "unobs-pf-tracks",
        "figS5_2",
        "PF (beyond the thesis): the filter is able to estimate the state",
        "rms(x - x_hat) / rms(x) over the last half (1 for x_hat = 0)",
        f"< {TRACKING_RATIO}",
        "unobservable",
        ("pf",),
        _tracks("pf"),
        seeded=True,
        trivial=trivial_estimate(("pf",), "zero"),
        # FINDING: holds in none of seeds 0-9 (old bound rms(x - x_hat) < 0.5: all): median
        # ratio 0.98, as the UKF's (see unobs-ukf-tracks): no filter reads x near 0 from x^3
        # (unobs-bayes-pf-loop).
        expected=False,
        hypothesis=True,
    ),
    Claim(
        "unobs-pf-no-drift",
        "figS5_2",
        "PF (beyond the thesis): there is no drift in the state estimation",
        f"mean-reversion z-score of x - x_hat from k = {NO_DRIFT_FROM} to the end",
        f">= {RESTORING_Z}",
        "unobservable",
        ("pf",),
        _no_drift("pf"),
        seeded=True,
        hypothesis=True,
        # As unobs-ukf-no-drift: holds in 98 % of seeds 0-49 (median 2.80).
    ),
    Claim(
        "unobs-bayes-pf-loop",
        "figS5_2",
        "Structural bound: on the PF loop's own records the exact Bayes filter cannot "
        "estimate the state either",
        "rms(x - x_bayes) / rms(x) over the last half, x_bayes the exact grid posterior mean",
        f">= {TRACKING_RATIO}",
        "unobservable",
        ("pf",),
        _bayes_cannot_track("pf"),
        seeded=True,
        hypothesis=True,
        # As unobs-bayes-ukf-loop: holds in all of seeds 0-49, median 0.965 (0.895-1.05), the
        # PF's own 0.970.
    ),
    Claim(
        "unobs-pf-error-below-ukf",
        "figS5_2",
        "PF (beyond the thesis): smaller estimation error than the UKF in the same loop",
        "rms(x - x_hat) PF loop / UKF loop, last half, same plant noise",
        "< 1",
        "unobservable",
        ("ukf", "pf"),
        _pf_error_below_ukf,
        seeded=True,
        # the prior held fails it; x_hat = 0 ties with the UKF (whose error is ~0.97 rms x)
        trivial=trivial_estimate(("pf",), "prior"),
        # Does not hold: a tie, not a win. The comparison alone (issue 26; the tracking
        # condition of issue 12 made it fail whenever unobs-pf-tracks did): the PF's error is
        # below the UKF's in 60 % of seeds 0-49, median ratio 0.99 (0.88-1.21). Near x = 0
        # the measurement x^3 carries almost no information, so both filters sit at the
        # limit of the exact Bayes filter (unobs-bayes-*-loop).
        expected=False,
        hypothesis=True,
    ),
]

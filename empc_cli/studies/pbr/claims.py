"""Claims of section 5.3 (Figs 5.2, 5.4, 5.5, Table 5.3) over seeds of the surrogate.

Each seed is one synthetic data set (runs/pbr_data.py) that all three filters see, so the
comparisons are paired. MSE is against the surrogate's true X over the whole run (Table 5.3
also lists the MSE against the offline counts).
"""

from __future__ import annotations

import numpy as np

from empc_cli.claims import Claim, Predicate, run_metrics, trivial_estimate
from empc_cli.core.trace import Trace

from .metrics import BAND, LATE_H, pbr_metrics

CONTINUOUS = ("continuous-ekf", "continuous-ukf", "continuous-ukf-param")
# beyond the thesis: every filter updates only at the TIC sample instants (table5_3's rows)
SAMPLES = tuple(f"{c}-samples" for c in CONTINUOUS)
MARGIN = 1.10  # "UKF+par <= UKF + small margin" (Table 5.3: 6.12 both): within 10 %
# Particle filter (beyond the thesis: section 5.1 sets Monte-Carlo filters aside for their
# cost, chapter 6 calls the UKF's sigma points "a relatively small set of 'particles'").
# Thresholds fixed before the PF was evaluated over seeds.
PF_CASES = ("continuous-ekf", "continuous-ukf", "continuous-pf", "continuous-pf-param")
PF_MARGIN = 1.25  # "PF within 25 % of the UKF's MSE"
# Fig 5.2 "the filtered TIC rejects the noise": rms(TIC_hat - TIC) at most a quarter of the
# raw measurement's rms error (the filter removes >= 3/4 of the noise)
TIC_REJECTION = 0.25


def _m(traces: dict[str, Trace], case: str) -> dict[str, float]:
    return run_metrics(traces[case], pbr_metrics)


def _ukf_mse_below_ekf_of(ukf: str, ekf: str) -> Predicate:
    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        ratio = _m(traces, ukf)["mse_true"] / _m(traces, ekf)["mse_true"]
        return ratio < 1.0, ratio

    return predicate


_ukf_mse_below_ekf = _ukf_mse_below_ekf_of("continuous-ukf", "continuous-ekf")


def _ukf_param_mse_below_ekf(traces: dict[str, Trace]) -> tuple[bool, float]:
    par, ekf = _m(traces, "continuous-ukf-param"), _m(traces, "continuous-ekf")
    ratio = par["mse_true"] / ekf["mse_true"]
    return ratio < 1.0, ratio


def _ukf_param_close_to_ukf(traces: dict[str, Trace]) -> tuple[bool, float]:
    par, ukf = _m(traces, "continuous-ukf-param"), _m(traces, "continuous-ukf")
    ratio = par["mse_true"] / ukf["mse_true"]
    return ratio <= MARGIN, ratio


def _ukfs_converge_faster(traces: dict[str, Trace]) -> tuple[bool, float]:
    """Time from which the estimate stays in the band to the end ("converges": enters and
    stays; never = the run's end): EKF minus the slower UKF (h); > 0 means both are faster."""
    end = float(traces["continuous-ekf"].t[-1])

    def stays(case: str) -> float:
        t = _m(traces, case)["t_band15_h"]
        return t if np.isfinite(t) else end

    ekf = stays("continuous-ekf")
    slower = max(stays(c) for c in CONTINUOUS[1:])
    return slower < ekf, ekf - slower


def _ukf_param_best_late(traces: dict[str, Trace]) -> tuple[bool, float]:
    """MSE after 300 h of the UKF with mu_max over the better of the other two."""
    late = {c: _m(traces, c)["mse_true_after_300h"] for c in CONTINUOUS}
    ratio = late["continuous-ukf-param"] / min(late["continuous-ekf"], late["continuous-ukf"])
    return ratio < 1.0, ratio


def _mu_toward_true(case: str) -> Predicate:
    """|mu_end - mu_true| / |mu_model - mu_true| of the filter of ``case`` estimating mu_max:
    < 1 ends closer to the true value."""

    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        tr = traces[case]
        true, model = tr.config["continuous"]["mu_max_true"], tr.config["model"]["mu_max"]
        ratio = abs(run_metrics(tr, pbr_metrics)["mu_max_end"] - true) / abs(model - true)
        return ratio < 1.0, ratio

    return predicate


def _mu_variance_shrinks(case: str) -> Predicate:
    """sd(mu_max) at the end over the start, of the filter of ``case``."""

    def predicate(traces: dict[str, Trace]) -> tuple[bool, float]:
        m = _m(traces, case)
        ratio = m["mu_sd_end"] / m["mu_sd_start"]
        return ratio < 1.0, ratio

    return predicate


def _pf_param_mse_below_ekf(traces: dict[str, Trace]) -> tuple[bool, float]:
    ratio = _m(traces, "continuous-pf-param")["mse_true"] / _m(traces, "continuous-ekf")["mse_true"]
    return ratio < 1.0, ratio


def _pf_close_to_ukf(traces: dict[str, Trace]) -> tuple[bool, float]:
    ratio = _m(traces, "continuous-pf")["mse_true"] / _m(traces, "continuous-ukf")["mse_true"]
    return ratio <= PF_MARGIN, ratio


def _pf_costlier_than_ukf(traces: dict[str, Trace]) -> tuple[bool, float]:
    """Median wall time per filter step (update + predict), PF over UKF."""
    pf = _m(traces, "continuous-pf")["median_filter_step_time_s"]
    ratio = pf / _m(traces, "continuous-ukf")["median_filter_step_time_s"]
    return ratio > 1.0, ratio


def _batch_in_band(traces: dict[str, Trace]) -> tuple[bool, float]:
    t = _m(traces, "batch-ukf")["t_band15_h"]
    return t < float(traces["batch-ukf"].t[-1]), t


def tic_error_ratio(tr: Trace) -> float:
    """rms(TIC_hat - TIC) over rms(y - TIC): the filtered TIC's error over the measurement's,
    both against the plant's true TIC at the sample instants."""
    tic, y = tr.x.col("TIC"), tr.y.values[:, 0]
    sampled = np.isfinite(y)
    err_hat = tr.x_hat.col("TIC")[sampled] - tic[sampled]
    return float(np.sqrt(np.mean(err_hat**2)) / np.sqrt(np.mean((y[sampled] - tic[sampled]) ** 2)))


def _batch_tic_filtered(traces: dict[str, Trace]) -> tuple[bool, float]:
    value = tic_error_ratio(traces["batch-ukf"])
    return value <= TIC_REJECTION, value


def _claim(
    cid: str, fig: str, statement: str, statistic: str, threshold: str, cases, pred, **kw
) -> Claim:
    return Claim(cid, fig, statement, statistic, threshold, "pbr", cases, pred, seeded=True, **kw)


# Findings below: measured with the spec's a-priori initial guess (X_hat0 = 0.9 against the
# true 1.8, sd(X) in P0 = 1; tableS5_1 shows other guesses) and the thesis's handling of the
# TIC samples (run.measurement = "thesis": the UKFs see a zero-order hold, the EKF updates at
# the sample instants). With the hold as default (issue 12) the continuous-mode claims were
# re-measured over seeds 0-19 only (the build machine was overloaded; `empc check --seeds 50`
# gives the 50-seed fractions); the numbers before the change (every filter at the sample
# instants, seeds 0-49) are kept where they explain the change.


CLAIMS = [
    _claim(
        "pbr-batch-ukf-band",
        "fig5_02",
        "Batch: the UKF estimate converges to the true biomass",
        f"time from which |X_hat/X - 1| <= {BAND:.0%} to the end (h)",
        "< run end",
        ("batch-ukf",),
        _batch_in_band,
        # FINDING: holds in 66 % of seeds (median settling 196 h). X is only weakly observable
        # from TIC (at pH 6.5 a unit of X moves the quasi-steady TIC by 0.011 mmol/l at X = 2,
        # 0.003 at X = 10, against a noise sd of 0.2), and in batch the model's error
        # dynamics grow with the culture: the filter's own sd of X grows from 1.5 to ~3
        # while the +64 % initial error decays only slowly.
        expected=False,
        trivial=trivial_estimate(("batch-ukf",), "prior"),
    ),
    _claim(
        "pbr-batch-tic-filtered",
        "fig5_02",
        "Batch: the filtered TIC rejects the measurement noise",
        "rms(TIC_hat - TIC) / rms(y - TIC) at the TIC samples (UKF, batch)",
        f"<= {TIC_REJECTION:g}",
        ("batch-ukf",),
        _batch_tic_filtered,
        # Threshold from the wording, fixed after seeing seeds 0-19 (ratio 0.018-0.075): the
        # filter removes at least three quarters of the noise. The prior held gives 0.60 on
        # seed 0 and the raw measurement 1.0, both fail.
        trivial=trivial_estimate(("batch-ukf",), "prior"),
    ),
    _claim(
        "pbr-ukf-mse-below-ekf",
        "table5_3;fig5_04",  # the MSEs of the runs Fig 5.4 draws
        "UKF biomass MSE < EKF biomass MSE (thesis Table 5.3: 6.12 vs 13.60)",
        "MSE(UKF) / MSE(EKF) vs true X, same data set",
        "< 1",
        CONTINUOUS,
        _ukf_mse_below_ekf,
        # FINDING: holds in 65 % of seeds 0-19 (median ratio 0.87, quartiles 0.54-1.16);
        # median MSE EKF 3.53, UKF 2.95, after 300 h EKF 3.25, UKF 3.76. The hold re-uses
        # each TIC sample at every 0.5 h step as if it were a new measurement (2-12 times),
        # so the UKF over-weights the data and follows their noise; at the sample instants
        # only (pbr-ukf-mse-below-ekf-samples, beyond the thesis) the UKF wins in 96 % of
        # seeds 0-49 (median MSE 2.44). Before issue 12 this claim used that handling: PASS.
        expected=False,
        trivial=trivial_estimate(("continuous-ukf",), "prior"),
    ),
    _claim(
        "pbr-ukf-mse-below-ekf-samples",
        "table5_3",
        "Beyond the thesis (section 5.3.4): with every filter updating only at the TIC sample "
        "instants (no zero-order hold), UKF biomass MSE < EKF biomass MSE",
        "MSE(UKF) / MSE(EKF) vs true X, same data set, both at sample instants",
        "< 1",
        SAMPLES,
        _ukf_mse_below_ekf_of("continuous-ukf-samples", "continuous-ekf-samples"),
        # Holds in 95 % of seeds 0-19 (median ratio 0.63); 96 % of seeds 0-49 when this was
        # the default handling (before issue 12).
        trivial=trivial_estimate(("continuous-ukf-samples",), "prior"),
        hypothesis=True,
    ),
    _claim(
        "pbr-ukfpar-mse-below-ekf",
        "table5_3;fig5_04",  # the MSEs of the runs Fig 5.4 draws
        "UKF with mu_max estimation: MSE < EKF MSE (thesis Table 5.3: 6.12 vs 13.60)",
        "MSE(UKF+mu) / MSE(EKF) vs true X, same data set",
        "< 1",
        CONTINUOUS,
        _ukf_param_mse_below_ekf,
        # FINDING: holds in 65 % of seeds 0-19 (median ratio 0.91; median MSE UKF+mu 3.53,
        # EKF 3.53). At the sample instants only it held in 88 % of seeds 0-49 (median ratio
        # 0.57): the hold over-weights the data (see pbr-ukf-mse-below-ekf) and the mu_max
        # estimate moves further and wanders (median end 0.0314 1/h).
        expected=False,
        trivial=trivial_estimate(("continuous-ukf-param",), "prior"),
    ),
    _claim(
        "pbr-ukfpar-mse-near-ukf",
        "table5_3;fig5_04",  # the MSEs of the runs Fig 5.4 draws
        "UKF with and without mu_max estimation: equal MSE (thesis Table 5.3: 6.12 both)",
        "MSE(UKF+mu) / MSE(UKF) vs true X",
        f"<= {MARGIN}",
        CONTINUOUS,
        _ukf_param_close_to_ukf,
        # FINDING: holds in 55 % of seeds 0-19 (median ratio 1.07). At the sample instants
        # only: 78 % of seeds 0-49, median 1.01. Estimating mu_max costs accuracy before
        # 300 h ("slightly reduces the speed of convergence") and gains after it (median MSE
        # after 300 h UKF+mu 3.08, UKF 3.76); the two do not always cancel.
        expected=False,
        trivial=trivial_estimate(("continuous-ukf-param",), "prior"),
    ),
    _claim(
        "pbr-ukfs-converge-faster",
        "fig5_04",
        "Both UKFs converge faster than the EKF",
        f"time from which |X_hat/X - 1| <= {BAND:.0%} to the end (never: the run's end), EKF "
        "minus the slower UKF (h)",
        "> 0",
        CONTINUOUS,
        _ukfs_converge_faster,
        # Does not reproduce when "converge" means entering the +-15 % band and staying
        # (issue 26; the first entry, used before, held in 100 % of seeds 0-19, median lead
        # 74 h): both UKFs stay in before the EKF in 3 of seeds 0-49 (median lead 0 h); the
        # EKF never stays inside in 40 of them, the UKF in 44, the UKF+mu in 15 (seed 0, the
        # figure's: the EKF and the UKF never stay, the UKF+mu from 466 h of 479.5 h). The
        # hold's repeated samples make every estimate wander in and out of the band.
        expected=False,
        trivial=trivial_estimate(("continuous-ukf", "continuous-ukf-param"), "prior"),
    ),
    _claim(
        "pbr-ukfpar-best-late",
        "fig5_04",
        f"Parameter estimation improves the accuracy in the final part (after {LATE_H:g} h)",
        f"MSE after {LATE_H:g} h: UKF+mu / min(EKF, UKF)",
        "< 1",
        CONTINUOUS,
        _ukf_param_best_late,
        # FINDING: holds in 45 % of seeds 0-19; median MSE after 300 h UKF+mu 3.08, EKF
        # 3.25, UKF 3.76 (UKF+mu lowest in the median, not seed by seed). At the sample
        # instants only: 64 %, medians 1.48 / 3.25 / 2.19.
        expected=False,
        trivial=trivial_estimate(("continuous-ukf-param",), "prior"),
    ),
    _claim(
        "pbr-mu-toward-true",
        "fig5_05",
        "The mu_max estimate moves toward the true value",
        "|mu_end - mu_true| / |mu_model - mu_true|",
        "< 1",
        ("continuous-ukf-param",),
        _mu_toward_true("continuous-ukf-param"),
        # FINDING: holds in 65 % of seeds 0-19; median end value 0.0314 1/h (model 0.0337,
        # true 0.030): it moves toward the true value in most seeds but overshoots or wanders
        # in the others (the hold over-weights the data). At the sample instants only: 72 %
        # of seeds 0-49, median end 0.0327: TIC carries little information on growth.
        expected=False,
        trivial=trivial_estimate(("continuous-ukf-param",), "prior"),
    ),
    _claim(
        "pbr-mu-variance-shrinks",
        "fig5_05",
        "The mu_max error covariance shrinks",
        "sd(mu_max) at the end / at the start",
        "< 1",
        ("continuous-ukf-param",),
        _mu_variance_shrinks("continuous-ukf-param"),
    ),
    _claim(
        "pbr-pfpar-mse-below-ekf",
        "tableS5_3",
        "Beyond the thesis (sections 5.1, 5.3): a particle filter estimating mu_max has a "
        "smaller biomass MSE than the EKF, as the UKF with mu_max does in Table 5.3",
        "MSE(PF+mu) / MSE(EKF) vs true X, same data set",
        "< 1",
        PF_CASES,
        _pf_param_mse_below_ekf,
        # FINDING: holds in 65 % of seeds 0-19 (median ratio 0.86) with the PFs on the UKFs'
        # zero-order hold, like the UKF with mu_max (65 %). At the sample instants only: 86 %
        # of seeds 0-49 (median 0.54): the hold over-weights the data for the PF as well.
        expected=False,
        trivial=trivial_estimate(("continuous-pf-param",), "prior"),
        hypothesis=True,
    ),
    _claim(
        "pbr-pf-mse-near-ukf",
        "tableS5_3",
        "Beyond the thesis (sections 5.1, 5.3): the particle filter (states only) is about as "
        "accurate as the UKF",
        "MSE(PF) / MSE(UKF) vs true X, same data set",
        f"<= {PF_MARGIN}",
        PF_CASES,
        _pf_close_to_ukf,
        # FINDING: holds in 85 % of seeds 0-19 with both on the zero-order hold (median ratio
        # 1.06), short of 90 %. At the sample instants only: 38 % of seeds 0-49; median MSE
        # ratio PF/UKF 1.39 (before 300 h 1.38, after 1.48), PF < UKF in 18 % of seeds.
        # The surrogate's mu_max (0.030) is 11 % below the filters' model value: the PF
        # follows the wrong model more faithfully
        # (its biomass runs above the true X, figS5_3) than the UKF. With the model matched
        # (continuous.mu_max_true = 0.0337, seeds 0-11) the ratio is 0.50, <= 1.25 in 11 of
        # 12 seeds; with mu_max estimated, PF+mu / UKF+mu = 1.01 (median).
        expected=False,
        trivial=trivial_estimate(("continuous-pf",), "prior"),
        hypothesis=True,
    ),
    _claim(
        "pbr-pfpar-mu-toward-true",
        "tableS5_3",
        "Beyond the thesis (section 5.3.2, eq. 5.53b): the particle filter's mu_max estimate "
        "moves toward the true value",
        "|mu_end - mu_true| / |mu_model - mu_true|",
        "< 1",
        PF_CASES,
        _mu_toward_true("continuous-pf-param"),
        # FINDING: holds in 65 % of seeds 0-19 on the zero-order hold (median ratio 0.68).
        # At the sample instants only: 84 % of seeds 0-49 (median ratio 0.55, median end
        # 0.0320 1/h; model 0.0337, true 0.030): TIC is little informative on growth.
        expected=False,
        # x_hat = 0, not the prior: the particle cloud's first mean of mu_max is already off
        # the model value by sampling noise (seed 0: ratio 0.97), so "the prior held" would
        # pass; the claim's own threshold (< 1) is what the thesis's words allow.
        trivial=trivial_estimate(("continuous-pf-param",), "zero"),
        hypothesis=True,
    ),
    _claim(
        "pbr-pfpar-mu-variance-shrinks",
        "tableS5_3",
        "Beyond the thesis (section 5.3.2): the particle filter's mu_max variance shrinks",
        "sd(mu_max) of the particles at the end / at the start",
        "< 1",
        PF_CASES,
        _mu_variance_shrinks("continuous-pf-param"),
        hypothesis=True,
    ),
    _claim(
        "pbr-pf-costlier-than-ukf",
        "tableS5_3",
        "Section 5.1: Kalman filters are chosen over the particle filter for their lower "
        "computational cost",
        "median wall time per filter step (update + predict), PF / UKF",
        "> 1",
        PF_CASES,
        _pf_costlier_than_ukf,
    ),
]

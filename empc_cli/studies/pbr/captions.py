"""What each figure of the study shows, in our words: what is drawn, never what it is
supposed to prove (where a claim on a figure is a FINDING, the report adds what the thesis
says and what we measure, from the ledger)."""

CAPTIONS = {
    "fig5_01": "The bubble-column photobioreactor: light, air and CO2 supply, feed and outflow, "
    "the TIC measurement and the offline cell counts.",
    "fig5_02": "Simulated batch culture: UKF biomass estimate against the true biomass, and "
    "the filtered TIC against its noisy measurements.",
    "fig5_03": "Continuous mode: dilution input and TIC measurements (a synthetic surrogate of "
    "the laboratory data, which is not available).",
    "fig5_04": "Biomass estimated by the EKF, the UKF and the UKF that also estimates mu_max, "
    "against the offline counts; and their estimation errors.",
    "fig5_05": "The mu_max estimate with its covariance, against the identified value.",
    "figS5_1": "Supplementary: EKF/UKF biomass MSE ratio and share of seeds where the UKF "
    "wins, over the initial guess X_hat0 and the sd of X in P0 (metrics-only sweep).",
    "figS5_3": "Supplementary (beyond the thesis): the photobioreactor with a bootstrap particle "
    "filter without and with mu_max estimation against the two UKFs; biomass and mu_max.",
}

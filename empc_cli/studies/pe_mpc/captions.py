"""What each figure of the study shows, in our words: what is drawn, never what it is
supposed to prove (where a claim on a figure is a FINDING, the report adds what the thesis
says and what we measure, from the ledger)."""

CAPTIONS = {
    "fig4_01": "FIR plant regulated to zero by PE-MPC: input (bounds dotted) and output.",
    "fig4_02": "Regulation: RLS estimates of the three FIR coefficients against the true values.",
    "fig4_03": "Regulation: the input and the amplitude spectrum of its settled part (the "
    "thesis reads the order of excitation from the number of peaks).",
    "fig4_04": "Set-point changes at k = 75 and 200 and a plant change at k = 125: input and "
    "output of PE-MPC, set-point dashed.",
    "fig4_05": "Set-point run: RLS estimates against the true values before and after the "
    "plant change and the covariance reset.",
    "fig4_06": "Set-point run: amplitude spectrum of the input.",
    "fig4_07": "A short interval of the set-point run: input bounds, the two PE roots and the "
    "chosen input per step.",
    "fig4_08": "Base case (rho_0 = 2.5, P = 3, plant change at k = 55): input and output.",
    "fig4_09": "Base case: RLS estimates against the true values.",
    "fig4_10": "Longer PE period P = 5: input and output.",
    "fig4_11": "P = 5: RLS estimates against the true values (the base case is Fig 4.9).",
    "fig4_12": "Lower excitation level rho_0 = 1.8: input and output.",
    "fig4_13": "rho_0 = 1.8: RLS estimates against the true values (the base case is Fig 4.9).",
    "fig4_14": "State-space plant, full state feedback, set-point change at k = 200: input and "
    "output with the set-point; ARMA estimates against the true parameters.",
    "fig4_15": "Same run: input bounds, the two PE roots and the chosen input; which QP gave "
    "u_k at each step (one QP = PE inactive).",
    "fig4_16": "Kalman filter in the loop, sinusoidal set-point from k = 200: input and output "
    "with the set-point; ARMA estimates against the true parameters.",
    "fig4_17": "Same run: input bounds, the two PE roots and the chosen input; which QP gave "
    "u_k at each step (one QP = PE inactive).",
    "fig4_18": "Same run: amplitude spectra of the input and the output; the state and its "
    "Kalman estimate.",
}

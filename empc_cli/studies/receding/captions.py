"""What each figure of the study shows, in our words: what is drawn, never what it is
supposed to prove (where a claim on a figure is a FINDING, the report adds what the thesis
says and what we measure, from the ledger)."""

CAPTIONS = {
    "fig2_01": "The receding horizon on a real run: at time k the MPC predicts the output over "
    "Np steps along a reference trajectory that approaches the set-point, applies only the "
    "first planned move, and plans again at k + 1 from the new measurement.",
}

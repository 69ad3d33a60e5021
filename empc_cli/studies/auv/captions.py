"""What each figure of the study shows, in our words: what is drawn, never what it is
supposed to prove (where a claim on a figure is a FINDING, the report adds what the thesis
says and what we measure, from the ledger)."""

CAPTIONS = {
    "fig3_01": "The AUV in the earth-fixed frame OXZ and its body-fixed frame Cxz, pitched by "
    "theta_c; surge u along its axis, heave w across it.",
    "fig3_34": "Condition number of the QP Hessian over time, C3 (constant input weight R_c) "
    "against C4 (state-dependent weight), 100 m initial offset.",
    "fig3_35": "The same comparison of Hessian condition numbers at 20 m initial offset.",
    "figS3_1": "Supplementary: AUV offset sweep (C1-C7 x 10-150 m x altimeter-noise seeds, "
    "metrics only): share of seeds reaching the floor from each initial offset, with its "
    "Wilson 95 % interval; closed-loop cost relative to C7.",
    "figS3_2": "Supplementary (beyond the thesis): altitude error of C3, C4 and the SQP "
    "nonlinear MPC C7 from 20, 50 and 100 m, and their controller step times.",
}

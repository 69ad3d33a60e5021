"""Tables of chapter 3 (table3_1, table3_2, tableS3_1, tableS3_2, tableS3_5, tableS3_6), from
the study's traces and its sweep table."""

from __future__ import annotations

import json
from pathlib import Path

from empc_cli.core.files import atomic_write
from empc_cli.core.runner import trace_path
from empc_cli.core.sweep import figure_rows
from empc_cli.core.trace import read_trace
from empc_cli.report.tables import from_rows, from_traces

from . import figures
from .cases import (
    READING_HORIZONS,
    READINGS,
    THESIS_OFFSETS_M,
    Reading,
    reading_case,
    thesis_cases,
)

READINGS_TABLE = "tableS3_6"

# table3_2 and figS3_2: C3, C4 and C7 at the thesis offsets
NMPC_COMPARISON = tuple(f"{c}-offset{o}" for c in ("C3", "C4", "C7") for o in THESIS_OFFSETS_M)


def write(results: Path, out: Path) -> list[Path]:
    note_3_1 = (
        "table3_1: the 18 thesis runs (C1-C6 x 20/50/100 m), metrics recomputed from the "
        "traces; cond(H) over the transient (until settling); backward drift = largest run "
        "of x_c back below its running maximum; time with theta < -pi/2 (past the vertical "
        "dive); step time = median of the whole controller call, QP solve time = mean of the "
        "solver call (a few slow solves lift the mean above the median step); "
        "'-' = no value (no settling, or no estimator)."
    )
    note_s3_3 = (
        "tableS3_5 (beyond the thesis): cond(H) (3.43) of C3's QP at the release point from "
        "100 m (trim, zero previous plan) against the horizon Np and the surge speed u0, "
        "rebuilt from the run's config (its readings of S and Bhat); "
        "l = eigenvalues of Bhat' Qhat Bhat, "
        "cond(H) = (l_max + R_c) / (l_min + R_c); the last column is the cond(H) the C3 run "
        "recorded at its first step (same point)."
    )
    note_3_2 = (
        "table3_2 (beyond the thesis): C3 (LTV, R_c) vs C4 (LTV, state-dependent R) vs C7 "
        "(SQP nonlinear MPC, R_c); closed-loop cost = sum over the run of (3.30)'s stage "
        "cost on the true state with R = R_c; step time = the whole controller call."
    )
    note_s3_2 = (
        "tableS3_2 (beyond the thesis): table3_2 over the offset sweep of figS3_1 (10-150 m, "
        "altimeter-noise seeds): share of successful seeds, median closed-loop cost over C7's "
        "on the same seed, median settling time (successful runs), input total variation and "
        "step times."
    )
    note_s3_1 = (
        "tableS3_1 (beyond the thesis): the offset sweep of figS3_1, success (|kappa| < 1.5 m "
        "over the last 20 s and no loop) per controller and initial offset over the "
        "altimeter-noise seeds, with the Wilson 95 % interval of the share."
    )
    note_s3_6 = (
        "tableS3_6: every chapter-3 claim (claims.json) evaluated under each reading of the "
        "printed equations: S = terminal weight ('Q': the last block of Qhat (3.45) as "
        "printed; 'dare': the DARE solution), Bhat ('3.42': the model's blocks A^(i-j) B; "
        "'3.44': the sums of powers as printed), horizon Np (the thesis gives none); one run "
        "each on the figures' altimeter-noise seed 0 (seeded claims too). Cell: yes / no = "
        "the thesis's statement holds / does not hold under that reading, with the measured "
        "value; 'spec' marks the spec's reading (the ledger's). C7 has no Bhat: its runs "
        "depend on S and Np only."
    )
    frame = figure_rows(results, "figS3_1")  # read once for both tables
    sweep = from_rows(frame, out, figures.sweep_success_rows, "tableS3_1", note_s3_1)
    sweep += from_rows(frame, out, figures.nmpc_sweep_rows, "tableS3_2", note_s3_2)
    return (
        sweep
        + readings_table(results, out, note_s3_6)
        + from_traces(
            [trace_path(results, "auv", case) for case in thesis_cases()],
            figures.table_rows,
            out,
            "table3_1",
            figures.fmt,
            note_3_1,
        )
        + from_traces(
            [trace_path(results, "auv", case) for case in NMPC_COMPARISON],
            figures.nmpc_rows,
            out,
            "table3_2",
            figures.fmt,
            note_3_2,
        )
        + from_traces(
            [trace_path(results, "auv", "C3-offset100")],
            lambda traces: figures.cond_sweep_rows(traces[0]),
            out,
            "tableS3_5",
            figures.fmt,
            note_s3_3,
        )
    )


def readings_table(results: Path, out: Path, note: str) -> list[Path]:
    """tableS3_6 (CSV, Markdown) and ``tables/tableS3_6.readings.json`` ({claim id: the
    readings under which it holds}, the ledger's ``readings``); nothing while any run of
    ``cases.reading_cases`` is missing."""
    from empc_cli.report.tables import write_table

    from .claims import CLAIMS

    needed = {reading_case(c, r) for claim in CLAIMS for c in claim.cases for r in READINGS}
    paths = {case: trace_path(results, "auv", case) for case in needed}
    if not all(p.exists() for p in paths.values()):
        return []
    traces = {case: read_trace(path) for case, path in paths.items()}
    spec = _spec_reading()
    rows, display, labels = [], [], {}
    for claim in CLAIMS:
        holding = []
        for weight, matrix in dict.fromkeys((r[0], r[1]) for r in READINGS):
            row: dict[str, object] = {"claim": claim.id, "S": weight, "Bhat": matrix}
            shown = {"claim": claim.id, "S": weight, "Bhat": f"({matrix})"}
            for horizon in READING_HORIZONS:
                reading = (weight, matrix, horizon)
                holds, value = claim.predicate(
                    {c: traces[reading_case(c, reading)] for c in claim.cases}
                )
                row[f"holds Np={horizon}"] = bool(holds)
                row[f"value Np={horizon}"] = float(value)
                mark = " (spec)" if reading == spec else ""
                shown[f"Np={horizon}"] = (
                    f"{'yes' if holds else 'no'} {figures.fmt(float(value))}{mark}"
                )
                if holds:
                    holding.append(reading)
            rows.append(row)
            display.append(shown)
        labels[claim.id] = readings_label(holding, claim.seeded)
    written = write_table(rows, out / "tables", READINGS_TABLE, figures.fmt, note, display=display)
    target = out / "tables" / f"{READINGS_TABLE}.readings.json"
    atomic_write(target, (json.dumps(labels, indent=1) + "\n").encode())
    return [*written, target]


def _spec_reading() -> Reading:
    """The spec's reading (its [mpc] table): that of the figure runs and the ledger."""
    from empc_cli.core.runner import resolve_config

    mpc = resolve_config("auv", {})["mpc"]
    return (mpc["terminal_weight"], mpc["input_matrix"], int(mpc["horizon"]))


def readings_label(holding: list[Reading], seeded: bool = False) -> str:
    """e.g. ``holds under 5 of 12 readings (tableS3_6): S=Q, Bhat (3.42), Np 30, 40; ...``;
    a seeded claim's says that the table evaluates it on seed 0 only."""
    total = len(READINGS)
    where = f"{READINGS_TABLE}, seed 0" if seeded else READINGS_TABLE
    if not holding:
        return f"holds under none of the {total} readings ({where})"
    groups: dict[tuple[str, str], list[int]] = {}
    for weight, matrix, horizon in holding:
        groups.setdefault((weight, matrix), []).append(horizon)
    parts = [f"S={w}, Bhat ({b}), Np {', '.join(map(str, n))}" for (w, b), n in groups.items()]
    return f"holds under {len(holding)} of {total} readings ({where}): {'; '.join(parts)}"

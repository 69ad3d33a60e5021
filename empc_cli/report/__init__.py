"""Figures and tables drawn from run outputs only (never from typed-in numbers).

``figure_specs()`` maps a figure id (``figC_NN``) to the traces it reads and its drawing
function; which case feeds which figure comes from the run registry. The sweep figures
(figS3_1, figS5_1) read the rows of their metrics-only sweep table instead
(``runs.sweep.figure_rows``): every row is one run's metrics, computed by the run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import pandas as pd
from matplotlib.figure import Figure

from empc_cli.core.trace import Trace, read_trace, trace_stamp
from empc_cli.errors import EmpcError
from empc_cli.report import auv, diagrams, pbr, pe_mpc, robustness, style, tables, unobservable
from empc_cli.runs import EXPERIMENTS, trace_path
from empc_cli.runs import robustness as robust_runs
from empc_cli.runs.auv import THESIS_OFFSETS_M, thesis_cases
from empc_cli.runs.robustness import FIGURE_IDS as ROBUST_FIGURES
from empc_cli.runs.robustness import TABLE_IDS as ROBUST_TABLES
from empc_cli.runs.sweep import figure_rows, figure_table

if TYPE_CHECKING:
    from distributed import Future

    from empc_cli.runs.engine import Engine

CONDITION_FIGURES = {"fig3_34": 100, "fig3_35": 20}  # C3 vs C4 at this offset (m)
# tableS5_3 (all five filters) and figS5_3 (UKFs and PFs) of the photobioreactor
PBR_PF_CASES = tuple(f"continuous-{f}" for f in ("ekf", "ukf", "ukf-param", "pf", "pf-param"))
NMPC_COMPARISON = tuple(f"{c}-offset{o}" for c in ("C3", "C4", "C7") for o in THESIS_OFFSETS_M)


@dataclass(frozen=True)
class FigureSpec:
    fig_id: str
    experiment: str  # "" for a drawing (no trace)
    cases: tuple[str, ...]
    draw: Callable[..., Figure]  # called with one Trace per case, in order
    table: bool = False  # draw(rows): reads the rows of its sweep table, not traces
    # draw(rows_of(results)): rows from another source (robustness summaries), None = not run
    rows_of: Callable[[Path], pd.DataFrame | None] | None = None
    source: Callable[[Path], Path] | None = None  # the file rows_of reads (for the stamp)


def figure_specs() -> dict[str, FigureSpec]:
    specs = {
        "fig1_01": FigureSpec("fig1_01", "", (), diagrams.draw_mpc_structure),
        "fig3_01": FigureSpec("fig3_01", "", (), diagrams.draw_auv_frames),
        "fig5_01": FigureSpec("fig5_01", "", (), diagrams.draw_photobioreactor),
        "fig5_06": FigureSpec("fig5_06", "unobservable", ("ekf",), unobservable.draw),
        "fig5_07": FigureSpec("fig5_07", "unobservable", ("ukf",), unobservable.draw),
        "figS5_2": FigureSpec(
            "figS5_2", "unobservable", ("ekf", "ukf", "pf"), unobservable.draw_filters
        ),
    }
    if "receding" in EXPERIMENTS:
        specs["fig2_01"] = FigureSpec("fig2_01", "receding", ("horizon",), diagrams.draw_receding)
    if "auv" in EXPERIMENTS:
        for case, ids in EXPERIMENTS["auv"].figures.items():
            state_id, io_id = ids[0], ids[1]
            specs[state_id] = FigureSpec(
                state_id, "auv", (case,), partial(auv.draw_state, fig_id=state_id)
            )
            specs[io_id] = FigureSpec(
                io_id, "auv", (case,), partial(auv.draw_io_trajectory, fig_id=io_id)
            )
        for fig_id, offset in CONDITION_FIGURES.items():
            cases = (f"C3-offset{offset}", f"C4-offset{offset}")
            specs[fig_id] = FigureSpec(
                fig_id, "auv", cases, partial(auv.draw_condition, fig_id=fig_id)
            )
        specs["figS3_1"] = FigureSpec("figS3_1", "auv", (), auv.draw_sweep, table=True)
        specs["figS3_2"] = FigureSpec("figS3_2", "auv", NMPC_COMPARISON, auv.draw_nmpc)
    if "pe-mpc" in EXPERIMENTS:
        for case, ids in EXPERIMENTS["pe-mpc"].figures.items():
            for fig_id in ids:
                draw = partial(pe_mpc.DRAW[fig_id], fig_id=fig_id)
                specs[fig_id] = FigureSpec(fig_id, "pe-mpc", (case,), draw)
    if "pbr" in EXPERIMENTS:
        continuous = ("continuous-ekf", "continuous-ukf", "continuous-ukf-param")
        specs["fig5_02"] = FigureSpec("fig5_02", "pbr", ("batch-ukf",), pbr.draw_batch)
        specs["fig5_03"] = FigureSpec("fig5_03", "pbr", ("continuous-ekf",), pbr.draw_data)
        specs["fig5_04"] = FigureSpec("fig5_04", "pbr", continuous, pbr.draw_estimates)
        specs["fig5_05"] = FigureSpec("fig5_05", "pbr", ("continuous-ukf-param",), pbr.draw_mu)
        specs["figS5_1"] = FigureSpec("figS5_1", "pbr", (), pbr.draw_sensitivity, table=True)
        specs["figS5_3"] = FigureSpec("figS5_3", "pbr", PBR_PF_CASES[1:], pbr.draw_pf)
    for name, fig_id in ROBUST_FIGURES.items():
        if name in EXPERIMENTS:
            specs[fig_id] = FigureSpec(
                fig_id,
                name,
                (),
                partial(robustness.draw, fig_id=fig_id, experiment=EXPERIMENTS[name].name),
                rows_of=partial(robust_runs.summarise, name=name),
                source=partial(robust_runs.rows_path, name=name),
            )
    return dict(sorted(specs.items()))


class Drawn(NamedTuple):
    written: list[Path]  # PNG and PDF files drawn now
    skipped: list[str]  # figure ids whose traces have not been run yet
    kept: list[str]  # figure ids already drawn from the same traces by the same code


def _report_code_sha256() -> str:
    """Hash of the drawing code: a changed figure function redraws every figure."""
    digest = hashlib.sha256()
    for source in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(source.read_bytes())
    return digest.hexdigest()


def draw_figures(
    results: Path, out: Path, only: list[str] | None = None, engine: Engine | None = None
) -> Drawn:
    """Draw every (or ``only`` the named) figure from the traces under ``results``.

    Without ``only``, a figure whose traces have not been run yet is skipped and its id
    returned; a figure named in ``only`` with a missing trace is an error, and so is a
    corrupt trace in any case. A figure whose PNG and PDF were drawn from the same traces
    (config hash and creation time) by the same drawing code is kept, not redrawn: the key
    is stored next to it as ``.<fig_id>.key``. With an ``engine`` the figures to draw are
    tasks on it (each draws one figure in a worker); else they are drawn here.
    """
    from empc_cli.runs.engine import Task

    specs = figure_specs()
    unknown = sorted(set(only or ()) - set(specs))
    if unknown:
        raise EmpcError(f"unknown figure {unknown[0]!r} (see 'empc list')")
    drawn = Drawn([], [], [])
    code = _report_code_sha256()
    fig_dir = out / "figures"
    todo: list[tuple[str, str, pd.DataFrame | None]] = []  # id, key, the rows of a table figure
    for fig_id, spec in specs.items():
        if only and fig_id not in only:
            continue
        if spec.table or spec.rows_of is not None:
            rows = spec.rows_of(results) if spec.rows_of else figure_rows(results, fig_id)
            if rows is None:
                if only:
                    raise EmpcError(f"{fig_id}: its sweep has not run yet ('empc run all')")
                drawn.skipped.append(fig_id)
                continue
            source = spec.source(results) if spec.source else figure_table(results, fig_id)
            stat = source.stat()
            stamps: list[object] = [[len(rows), stat.st_size, stat.st_mtime_ns]]
        else:
            rows = None
            paths = [trace_path(results, spec.experiment, c) for c in spec.cases]
            if not only and not all(p.exists() for p in paths):
                drawn.skipped.append(fig_id)
                continue
            stamps = [trace_stamp(p) for p in paths]
        key_file = fig_dir / f".{fig_id}.key"
        key = json.dumps({"code": code, "traces": stamps})
        outputs = [fig_dir / f"{fig_id}.{ext}" for ext in ("png", "pdf")]
        if key_file.exists() and key_file.read_text() == key and all(o.exists() for o in outputs):
            drawn.kept.append(fig_id)
            continue
        todo.append((fig_id, key, rows))
    if engine is None:
        for fig_id, key, rows in todo:
            drawn.written.extend(draw_one(results, out, fig_id, key, rows))
        return drawn
    written: dict[str, list[Path]] = {}

    def done(fig_id: str, future: Future) -> None:
        written[fig_id] = future.result()

    here, there = results.absolute(), out.absolute()
    engine.run(
        [
            Task(draw_one, (here, there, f, k, r), partial(done, f), DRAW_COST_S.get(f, 1.0))
            for f, k, r in todo
        ]
    )
    for fig_id, _, _ in todo:  # registry order, whatever order they completed in
        drawn.written.extend(out / "figures" / p.name for p in written[fig_id])
    return drawn


# Seconds to draw a figure, for the order of the drawing tasks only (dearest first); the
# others count 1 s. provenance: benchmarks/bench_build.py (docs/performance.md).
DRAW_COST_S: dict[str, float] = {}


def draw_one(
    results: Path, out: Path, fig_id: str, key: str, rows: pd.DataFrame | None = None
) -> list[Path]:
    """Draw figure ``fig_id`` from the traces under ``results`` (a table figure from its
    ``rows``) into ``out/figures`` (PNG and PDF) and store its cache ``key`` beside it; the
    files written."""
    spec = figure_specs()[fig_id]
    if rows is not None:
        figure = spec.draw(rows)
    else:
        paths = [trace_path(results, spec.experiment, c) for c in spec.cases]
        figure = spec.draw(*[read_trace(p) for p in paths])
    fig_dir = out / "figures"
    paths = style.save(figure, fig_dir, fig_id)
    (fig_dir / f".{fig_id}.key").write_text(key)
    return paths


def write_tables(results: Path, out: Path) -> list[Path]:
    """table3_1 (AUV), table5_3, tableS5_1, tableS5_3 (photobioreactor), tableS5_2, and the
    robustness tables (tableS3_3, tableS4_1, tableS5_4), each when its runs exist."""
    return (
        _auv_tables(results, out)
        + _pbr_tables(results, out)
        + _pbr_pf_table(results, out)
        + _unobs_tables(results, out)
        + _robust_tables(results, out)
    )


def _robust_tables(results: Path, out: Path) -> list[Path]:
    """tableS3_3, tableS4_1, tableS5_4: each claim over the parameter sets of ``empc
    robustness`` (written when its table has rows)."""
    written: list[Path] = []
    for name, table_id in ROBUST_TABLES.items():
        frame = robust_runs.summarise(results, name) if name in EXPERIMENTS else None
        if frame is None:
            continue
        meta = robust_runs.read_meta(results, name) or {}
        status = robust_runs.study_status(results, name)
        rejected = ", ".join(f"{n} {why}" for why, n in meta.get("rejected", {}).items())
        note = (
            f"{table_id} (beyond the thesis): each {name} claim over parameter sets drawn from "
            f"the spec's [priors] (scrambled Halton, {meta.get('drawn')} draws, rejected by the "
            f"validity rules: {rejected or 'none'}; {status.text(name) if status else ''}; "
            f"'{meta.get('command')}' at commit {meta.get('commit')}, {meta.get('date')}). share = "
            "sets on which the thesis's statement holds by the claim's own rule, Wilson 95 % "
            "interval; label: holds robustly >= 90 %, structural finding <= 10 %, else "
            "calibration-dependent; deciding parameters = largest Spearman rank correlation "
            "between a prior's value and the claim's per-set share of seeds holding "
            "(docs/robustness.md)."
        )
        written += tables.write_table(
            robustness.table_rows(frame), out / "tables", table_id, _fmt, note, latex=True
        )
        like = robust_runs.thesis_like(results, name)
        if like is not None:
            like_id = robust_runs.THESIS_LIKE_IDS[name]
            like_note = (
                f"{like_id} (beyond the thesis): the most thesis-like parameter set of "
                f"{table_id}, an alternative calibration (the spec's stays the default): "
                f"{like[1]}."
            )
            written += tables.write_table(
                like[0].to_dict("records"), out / "tables", like_id, _fmt, like_note, latex=True
            )
    return written


def _pbr_pf_table(results: Path, out: Path) -> list[Path]:
    """tableS5_3: table5_3's filters and the particle filters, with time per filter step."""
    if "pbr" not in EXPERIMENTS:
        return []
    note = (
        "tableS5_3 (beyond the thesis): table5_3 with the bootstrap particle filter without "
        "and with mu_max estimation (same x0, P0, Q_w, R_v as the UKFs), synthetic surrogate, "
        "seed of the figures; median wall time of one filter update + predict."
    )
    paths = [trace_path(results, "pbr", c) for c in PBR_PF_CASES]
    return _table(paths, pbr.tableS5_3_rows, out, "tableS5_3", _fmt, note, latex=True)


def _unobs_tables(results: Path, out: Path) -> list[Path]:
    paths = [trace_path(results, "unobservable", c) for c in ("ekf", "ukf", "pf")]
    note = (
        "tableS5_2 (beyond the thesis): EKF vs UKF vs particle filter in the section 5.4 NMPC "
        "loop, same plant noise (seed of the figures); last half of the run; wall time of one "
        "filter update + predict."
    )
    return _table(paths, unobservable.table_rows, out, "tableS5_2", _fmt, note, latex=True)


# table5_3: the thesis's three filters, then the same at sample instants (beyond the thesis)
PBR_TABLE_CASES = tuple(
    f"continuous-{f}{m}" for m in ("", "-samples") for f in ("ekf", "ukf", "ukf-param")
)


def _seed_traces(results: Path, name: str, cases: tuple[str, ...]) -> list[dict[str, Trace]]:
    """The claims' seed runs of ``cases``: seeds 0, 1, ... as long as every case's seed trace
    exists with the current config (``empc check`` / ``empc all`` write them)."""
    from empc_cli.runs import resolve_config, trace_is_current

    exp, batches = EXPERIMENTS[name], []
    for seed in itertools.count():
        paths = {}
        for case in cases:
            config = resolve_config(name, {**exp.cases[case], "run.seed": seed})
            path = trace_path(results, name, case, seed)
            if not trace_is_current(path, config):
                return batches
            paths[case] = path
        batches.append({case: read_trace(path) for case, path in paths.items()})
    return batches


def _pbr_tables(results: Path, out: Path) -> list[Path]:
    if "pbr" not in EXPERIMENTS:
        return []
    written: list[Path] = []
    paths = [trace_path(results, "pbr", c) for c in PBR_TABLE_CASES]
    if all(p.exists() for p in paths):
        seeds = _seed_traces(results, "pbr", PBR_TABLE_CASES)
        rows, shown = pbr.table5_3_rows([read_trace(p) for p in paths], seeds)
        caption = (
            "Mean squared error of the biomass estimate [(1e9 cell/l)^2] over the whole run, "
            "synthetic surrogate of the continuous culture (the laboratory data are not "
            f"public): the figure seed and the median [quartiles] over {len(seeds)} seeds "
            "(one data set per seed, seen by every filter), against the surrogate's true X "
            "and the offline counts (the thesis's reference). First three rows: the thesis's "
            "handling of the irregular TIC samples (zero-order hold for the UKFs, updates at "
            "sample instants for the continuous-discrete EKF); last three: every filter at "
            "the sample instants (beyond the thesis). Thesis (Table 5.3): EKF 13.60, UKF 6.12, "
            "UKF with mu_max estimation 6.12."
        )
        written += tables.write_table(
            rows, out / "tables", "table5_3", _fmt, "table5_3: " + caption, True, caption, shown
        )
    note_s5_1 = (
        "tableS5_1: sensitivity of the EKF/UKF ordering to the initial biomass guess "
        "X_hat0 (true 1.8) and the sd of X in P0, for the thesis's handling of the TIC "
        "samples and for updates at sample instants only (beyond the thesis); MSE vs the "
        "true X over the whole run."
    )
    return written + _sweep_table(
        figure_rows(results, "figS5_1"), out, pbr.sensitivity_rows, "tableS5_1", note_s5_1
    )


def _sweep_table(
    frame: pd.DataFrame | None,
    out: Path,
    rows_of: Callable[[pd.DataFrame], list[dict[str, object]]],
    table_id: str,
    note: str,
) -> list[Path]:
    """Write a table from a sweep figure's rows (``figure_rows``), or nothing while the sweep
    has not run (``frame`` None)."""
    if frame is None:
        return []
    return tables.write_table(rows_of(frame), out / "tables", table_id, _fmt, note, latex=True)


def _table(
    paths: list[Path],
    rows_of: Callable[[list[Trace]], list[dict[str, object]]],
    out: Path,
    table_id: str,
    fmt: Callable[[object], str],
    note: str,
    latex: bool = False,
) -> list[Path]:
    """Write one table from its traces, or nothing while any of them is not run yet."""
    if not all(p.exists() for p in paths):
        return []
    rows = rows_of([read_trace(p) for p in paths])
    return tables.write_table(rows, out / "tables", table_id, fmt, note, latex=latex)


def _fmt(value: object) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _auv_tables(results: Path, out: Path) -> list[Path]:
    if "auv" not in EXPERIMENTS:
        return []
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
        "rebuilt from the run's config; l = eigenvalues of Gamma' Qhat Gamma, "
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
    frame = figure_rows(results, "figS3_1")  # read once for both tables
    sweep = _sweep_table(frame, out, auv.sweep_success_rows, "tableS3_1", note_s3_1)
    sweep += _sweep_table(frame, out, auv.nmpc_sweep_rows, "tableS3_2", note_s3_2)
    return (
        sweep
        + _table(
            [trace_path(results, "auv", case) for case in thesis_cases()],
            auv.table_rows,
            out,
            "table3_1",
            auv.fmt,
            note_3_1,
        )
        + _table(
            [trace_path(results, "auv", case) for case in NMPC_COMPARISON],
            auv.nmpc_rows,
            out,
            "table3_2",
            auv.fmt,
            note_3_2,
        )
        + _table(
            [trace_path(results, "auv", "C3-offset100")],
            lambda traces: auv.cond_sweep_rows(traces[0]),
            out,
            "tableS3_5",
            auv.fmt,
            note_s3_3,
        )
    )

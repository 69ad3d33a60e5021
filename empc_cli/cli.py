"""The ``empc`` command line (Typer). Bad input ends with one line on stderr and exit code 2."""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from typer._click.exceptions import NoArgsIsHelpError

from empc_cli import __version__
from empc_cli.config import BASELINE_FILE, CLAIMS_FILE
from empc_cli.core.files import check_folder, check_output_file
from empc_cli.errors import EmpcError, RunFailed
from empc_cli.runs import (
    EXPERIMENTS,
    RESULTS_DIR,
    Experiment,
    execute,
    experiment,
    progress_bar,
    resolve_config,
    trace_path,
)
from empc_cli.schema import SEED_MAX, STEPS_MAX

MAX_RUNS = 1_000_000  # runs of one sweep grid unless --max-runs raises it

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rich.progress import Progress

    from empc_cli.claims import ClaimResult
    from empc_cli.runs import Job
    from empc_cli.runs.engine import Engine

app = typer.Typer(
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Reproduce Marafioti (NTNU 2010), Enhanced MPC, from closed-loop runs.",
)
run_app = typer.Typer(no_args_is_help=True, help="Run one experiment case and write its trace.")
app.add_typer(run_app, name="run")
bench_app = typer.Typer(no_args_is_help=True, help="Step-time benchmarks.")
app.add_typer(bench_app, name="bench")

MAX_WORKERS = 4 * (os.cpu_count() or 1)


def _finite_range(low: float, high: float) -> Callable[[float | None], float | None]:
    """Typer callback: a float option in (low, high], finite (no inf, no NaN)."""

    def check(value: float | None) -> float | None:
        if value is not None and not (math.isfinite(value) and low < value <= high):
            raise typer.BadParameter(f"{value:g} is not in ({low:g}, {high:g}]")
        return value

    return check


def _results_folder(value: Path) -> Path:
    try:
        return check_folder(value, "--results")
    except EmpcError as exc:
        raise typer.BadParameter(str(exc)) from None


def _out_file(value: Path | None) -> Path | None:
    try:
        return value and check_output_file(value)
    except EmpcError as exc:
        raise typer.BadParameter(str(exc)) from None


Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
Results = Annotated[
    Path,
    typer.Option(help="Results folder (traces/, figures/, tables/).", callback=_results_folder),
]
SpecFile = Annotated[Path | None, typer.Option("--spec", help="Spec file instead of the default.")]
Seed = Annotated[
    int | None,
    typer.Option(min=0, max=SEED_MAX, help="Seed of the run's Generator (0 to 2^63-1)."),
]
Steps = Annotated[
    int | None, typer.Option(min=1, max=STEPS_MAX, help=f"Closed-loop steps (1 to {STEPS_MAX:,}).")
]
Out = Annotated[Path | None, typer.Option(help="Trace file to write.", callback=_out_file)]
Force = Annotated[bool, typer.Option("--force", help="Rerun even if an identical trace exists.")]
SetItems = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Any spec value, repeatable: a dotted key (mpc.horizon=40) or its unique leaf, "
        "typed like the spec ([0.9, 0.3] for a list); recorded in the trace's config.",
    ),
]
PrintConfig = Annotated[
    bool,
    typer.Option("--print-config", help="Print the resolved config and its hash; run nothing."),
]
Workers = Annotated[
    int | None,
    typer.Option(
        min=0,
        max=MAX_WORKERS,
        help="Local Dask worker processes (default: one per core; 0: in this process, no Dask; "
        f"at most 4 per core, {MAX_WORKERS} here).",
    ),
]
OFFSET_RANGE = (0.0, 1000.0)  # m, as run.offset_m in empc_cli.schema
Offset = Annotated[
    float | None,
    typer.Option(
        help="Initial height above the 10 m target altitude (m, in (0, 1000]).",
        callback=_finite_range(*OFFSET_RANGE),
    ),
]
Scheduler = Annotated[
    str | None,
    typer.Option(help="Address of an existing Dask scheduler, e.g. tcp://HOST:8786."),
]


class FilterName(StrEnum):
    ekf = "ekf"
    ukf = "ukf"
    pf = "pf"


AuvController = StrEnum("AuvController", {c: c for c in ("C1", "C2", "C3", "C4", "C5", "C6", "C7")})


class AuvEstimator(StrEnum):
    ekf = "ekf"
    true = "true"


def _report_outcome(outcome, quiet: bool) -> None:
    if not quiet:
        what = "kept (same config hash)" if outcome.skipped else f"{outcome.seconds:.2f} s"
        typer.echo(f"{outcome.path}: {what}")


def _resolve(exp: Experiment, overrides: dict, spec: Path | None, sets: list[str] | None) -> dict:
    """The spec with the command's options and its ``--set KEY=VALUE`` items applied."""
    from empc_cli.overrides import parse_set

    extra = parse_set(exp.name, list(sets or []), resolve_config(exp.name, {}, spec))
    for key, value in extra.items():
        if overrides.get(key) is not None and overrides[key] != value:
            raise EmpcError(f"--set {key}={value} contradicts another option of the command")
    return resolve_config(exp.name, {**overrides, **extra}, spec)


def _print_config(config: dict) -> None:
    import json

    from empc_cli.config import config_sha256

    typer.echo(json.dumps(config, indent=2, sort_keys=True))
    typer.echo(f"config_sha256: {config_sha256(config)}")


def _run_one(
    exp: Experiment,
    config: dict,
    out: Path | None,
    results: Path,
    force: bool,
    quiet: bool,
    print_config: bool = False,
) -> None:
    """Run one resolved case (unless kept) with its progress bar, and say where it went."""
    if print_config:
        _print_config(config)
        return
    with progress_bar(quiet) as bar:
        path = out or trace_path(results, exp.name, exp.case_of(config))
        _report_outcome(execute(exp, config, path, bar, force), quiet)


@app.command("list")
def list_experiments() -> None:
    """Experiments, their figure cases and the figures each case feeds."""
    for exp in EXPERIMENTS.values():
        typer.echo(f"{exp.name}: {exp.title}")
        for case in exp.cases:
            typer.echo(f"  {case:<16} -> {', '.join(exp.figures.get(case, ())) or '-'}")


@run_app.command("unobservable")
def run_unobservable(
    filter: Annotated[FilterName, typer.Option("--filter", help="State estimator.")],
    seed: Seed = None,
    steps: Steps = None,
    out: Out = None,
    results: Results = RESULTS_DIR,
    spec: SpecFile = None,
    set_: SetItems = None,
    print_config: PrintConfig = False,
    force: Force = False,
    quiet: Quiet = False,
) -> None:
    """Section 5.4: NMPC with an EKF, UKF or PF on x+ = x + (0.1x+1)u + w, y = x^3 + v."""
    exp = experiment("unobservable")
    overrides = {
        "estimator.filter": filter.value,
        "run.seed": seed,
        "run.steps": steps,
    }
    config = _resolve(exp, overrides, spec, set_)
    _run_one(exp, config, out, results, force, quiet, print_config)


@run_app.command("auv")
def run_auv(
    controller: Annotated[
        AuvController | None,
        typer.Option(help="MPC C1-C6 (section 3.3); C7: SQP nonlinear MPC (beyond the thesis)."),
    ] = None,
    offset: Offset = None,
    all_cases: Annotated[
        bool,
        typer.Option("--all", help="The 18 thesis runs C1-C6 and C7 x 20, 50, 100 m."),
    ] = False,
    seed: Seed = None,
    estimator: Annotated[
        AuvEstimator | None, typer.Option(help="EKF, or the true state (full state feedback).")
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option(help="Run length (s, in (0, 100000]).", callback=_finite_range(0, 1e5)),
    ] = None,
    out: Out = None,
    results: Results = RESULTS_DIR,
    spec: SpecFile = None,
    set_: SetItems = None,
    print_config: PrintConfig = False,
    force: Force = False,
    quiet: Quiet = False,
) -> None:
    """Chapter 3: AUV bottom following with MPC C1-C6 and an EKF (one case, or --all)."""
    exp = experiment("auv")
    common = {
        "run.seed": seed,
        "run.estimator": estimator and estimator.value,
        "run.duration_s": duration,
    }
    if all_cases:
        if controller is not None or offset is not None or out is not None:
            raise EmpcError(
                "--all runs the 21 registered cases: drop --controller, --offset, --out"
            )
        cases = list(exp.cases.values())
    elif controller is None or offset is None:
        raise EmpcError("give --controller and --offset, or --all")
    else:
        cases = [{"mpc.controller": controller.value, "run.offset_m": offset}]
    configs = [_resolve(exp, {**overrides, **common}, spec, set_) for overrides in cases]
    if print_config:
        for config in configs:
            _print_config(config)
        return
    with progress_bar(quiet) as bar:
        for config in configs:
            path = out or trace_path(results, exp.name, exp.case_of(config))
            _report_outcome(execute(exp, config, path, bar, force), quiet)


class PEModel(StrEnum):
    fir = "fir"
    ss = "ss"


@run_app.command("pe-mpc")
def run_pe_mpc(
    model: Annotated[PEModel, typer.Option("--model", help="FIR (4.3) or state space (4.4).")],
    scenario: Annotated[
        str,
        typer.Option(
            "--scenario",
            help="fir: regulation, setpoint, base, long-horizon, small-rho; "
            "ss: full-state, kalman (-arma: PE on the RLS regressor).",
        ),
    ],
    seed: Seed = None,
    steps: Steps = None,
    out: Out = None,
    results: Results = RESULTS_DIR,
    spec: SpecFile = None,
    set_: SetItems = None,
    print_config: PrintConfig = False,
    force: Force = False,
    quiet: Quiet = False,
) -> None:
    """Chapter 4: persistently exciting MPC with RLS adaptation (Figures 4.1-4.18)."""
    from empc_cli.runs.pe_mpc import SCENARIOS

    exp = experiment("pe-mpc")
    if scenario not in SCENARIOS[model.value]:
        choices = ", ".join(SCENARIOS[model.value])
        raise EmpcError(f"unknown scenario {scenario!r} for --model {model.value} ({choices})")
    overrides = {
        "run.model": model.value,
        "run.scenario": scenario,
        "run.seed": seed,
        f"{model.value}.{scenario}.steps": steps,
    }
    config = _resolve(exp, overrides, spec, set_)
    _run_one(exp, config, out, results, force, quiet, print_config)


class PbrMode(StrEnum):
    batch = "batch"
    continuous = "continuous"


PbrFilter = StrEnum("PbrFilter", {f: f for f in ("ekf", "ukf", "ukf-param", "pf", "pf-param")})


@run_app.command("pbr")
def run_pbr(
    mode: Annotated[PbrMode, typer.Option("--mode", help="Batch (Fig 5.2) or continuous.")],
    filter: Annotated[
        PbrFilter,
        typer.Option("--filter", help="EKF, UKF, particle filter; -param: also mu_max."),
    ],
    seed: Seed = None,
    data: Annotated[
        Path | None, typer.Option(help="CSV of measured data (continuous; default: surrogate).")
    ] = None,
    out: Out = None,
    results: Results = RESULTS_DIR,
    spec: SpecFile = None,
    set_: SetItems = None,
    print_config: PrintConfig = False,
    force: Force = False,
    quiet: Quiet = False,
) -> None:
    """Section 5.3: photobioreactor biomass from TIC (Figs 5.2-5.5, Table 5.3)."""
    from empc_cli.runs.pbr import with_data_hash

    exp = experiment("pbr")
    if data is not None and mode is PbrMode.batch:
        raise EmpcError("--data is for the continuous mode")
    overrides = {
        "run.mode": mode.value,
        "estimator.filter": filter.value,
        "run.seed": seed,
        "run.data": data and str(data),
    }
    config = with_data_hash(_resolve(exp, overrides, spec, set_))
    _run_one(exp, config, out, results, force, quiet, print_config)


data_app = typer.Typer(no_args_is_help=True, help="Data sets of the experiments.")
app.add_typer(data_app, name="data")


@data_app.command("export")
def data_export(
    name: Annotated[str, typer.Argument(metavar="EXPERIMENT", help="Only 'pbr'.")],
    out: Annotated[Path, typer.Option(help="CSV file to write.")],
    seed: Seed = None,
    mode: Annotated[PbrMode, typer.Option(help="Data set of this mode.")] = PbrMode.continuous,
    spec: SpecFile = None,
) -> None:
    """Write the synthetic surrogate data set of a seed as CSV (the --data format)."""
    from empc_cli.runs.pbr_data import surrogate, write_csv

    if name != "pbr":
        raise EmpcError(f"no data set to export for experiment {name!r} (only 'pbr')")
    config = resolve_config("pbr", {"run.seed": seed, "run.mode": mode.value}, spec)
    path = write_csv(surrogate(config, int(config["run"]["seed"])), out)
    typer.echo(f"{path}: synthetic surrogate, seed {config['run']['seed']}, {mode.value} mode")


@run_app.command("all")
def run_all(
    results: Results = RESULTS_DIR,
    force: Force = False,
    workers: Workers = None,
    scheduler: Scheduler = None,
    quiet: Quiet = False,
) -> None:
    """Every run the figures need, on the run engine; runs with the same config are kept."""
    start = time.perf_counter()
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        done, kept = _run_everything(results, force, engine, bar)
    typer.echo(f"runs: {done} done, {kept} kept, {time.perf_counter() - start:.1f} s")


def _engine(workers: int | None, scheduler: str | None) -> Engine:
    from empc_cli.runs.engine import Engine

    return Engine(workers, scheduler)


def _run_everything(
    results: Path,
    force: bool,
    engine: Engine,
    bar: Progress | None,
    extra: Sequence[Job] = (),
) -> tuple[int, int]:
    """Every registered case and the ``extra`` runs (the claims' seeds in ``empc all``), then
    each sweep figure's metrics table; (runs and rows done, kept). A trace is counted once."""
    from empc_cli.runs import case_jobs
    from empc_cli.runs.engine import job_tasks
    from empc_cli.runs.sweep import FIGURE_SWEEPS, MetricsSweep, default_points, figure_table

    jobs = [
        job
        for exp in EXPERIMENTS.values()
        for job in case_jobs(exp, tuple(exp.cases), results)[0].values()
    ]
    outcomes, tasks = job_tasks([*jobs, *extra], bar, "runs", force)
    sweeps = [
        MetricsSweep(name, default_points(name), figure_table(results, fig_id), bar)
        for fig_id, name in FIGURE_SWEEPS.items()
    ]
    try:  # one stream, dearest first: no batch ends on a tail with a worker idle
        engine.run([*tasks, *(t for s in sweeps for t in s.tasks)])
    finally:
        for s in sweeps:
            s.writer.flush()
    done = sum(not o.skipped for o in outcomes.values())
    kept = len(outcomes) - done
    for s in sweeps:
        ran, old, _ = s.counts()
        done, kept = done + ran, kept + old
    return done, kept


@app.command()
def sweep(
    name: Annotated[str, typer.Argument(metavar="EXPERIMENT", help="Any experiment of 'list'.")],
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            help="KEY=VALUES, repeatable: a dotted spec key or its unique leaf (offset, "
            "controller), values a,b,c or START:STOP:STEP (default: spec [sweep]).",
        ),
    ] = None,
    seeds: Annotated[
        int | None, typer.Option(help="Each grid point on seeds 0..N-1 (run.seed).")
    ] = None,
    controllers: Annotated[
        str | None, typer.Option(help="AUV: same as --grid controller=C1,C3,C4.")
    ] = None,
    offsets: Annotated[
        str | None, typer.Option(help="AUV: same as --grid offset=START:STOP:STEP.")
    ] = None,
    metrics_only: Annotated[
        bool,
        typer.Option(
            "--metrics-only",
            help="No traces: one row per run in one HDF5 table (resumes, failed rows kept).",
        ),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(help="Table of --metrics-only (default: <results>/sweeps/<name>.h5)."),
    ] = None,
    max_runs: Annotated[
        int,
        typer.Option(min=1, help=f"Refuse a grid of more runs than this (default {MAX_RUNS:,})."),
    ] = MAX_RUNS,
    workers: Workers = None,
    scheduler: Scheduler = None,
    results: Results = RESULTS_DIR,
    quiet: Quiet = False,
) -> None:
    """Sweep on Dask: traces in results/traces/<experiment>/sweep/, or one metrics table."""
    from empc_cli.runs.sweep import (
        auv_grid,
        check_size,
        default_points,
        parse_grid,
        parse_values,
        run_metrics_sweep,
        run_sweep,
        with_seeds,
    )
    from empc_cli.runs.sweep import grid as product

    experiment(name)
    axes = parse_grid(name, list(grid or []), max_runs)
    if controllers or offsets:
        if name != "auv" or axes:
            raise EmpcError("--controllers/--offsets are AUV options, not used with --grid")
        ctl = [c.strip() for c in controllers.split(",")] if controllers else None
        values = parse_values(offsets, max_runs) if offsets else None
        check_size([len(ctl or [1]), len(values or [1]), seeds or 1], max_runs)
        points = with_seeds(auv_grid(ctl, values), seeds)
    elif axes:
        check_size([*map(len, axes.values()), seeds or 1], max_runs)
        points = with_seeds(product(axes), seeds)
    else:
        points = default_points(name, seeds)  # the spec's sweep, its seeds unless --seeds
    for c in {p["mpc.controller"] for p in points if "mpc.controller" in p}:
        if c not in AuvController.__members__:
            raise EmpcError(f"unknown controller {c!r} (choose from C1..C7)")
    if min((p["run.offset_m"] for p in points if "run.offset_m" in p), default=1.0) <= 0:
        raise EmpcError("offsets must be positive")
    start = time.perf_counter()
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        if metrics_only:
            table = check_output_file(out or results / "sweeps" / f"{name}.h5")
            ran, kept, failed = run_metrics_sweep(name, points, table, engine, bar)
            summary = f"{ran} rows written ({failed} failed), {kept} kept; {table}"
        else:
            outcomes = run_sweep(name, points, results, engine, bar)
            kept = sum(o.skipped for o in outcomes)
            summary = f"{len(outcomes) - kept} done, {kept} kept"
    typer.echo(f"sweep {name}: {summary}, {time.perf_counter() - start:.1f} s")


@app.command()
def robustness(
    name: Annotated[str, typer.Argument(metavar="EXPERIMENT", help="auv, pbr or pe-mpc.")],
    samples: Annotated[
        int, typer.Option(min=1, help="Accepted parameter sets drawn from the priors.")
    ],
    seeds: Annotated[
        int, typer.Option(min=1, help="Seeds 0..K-1 per parameter set (run.seed).")
    ] = 1,
    thesis_like: Annotated[
        bool,
        typer.Option(
            "--thesis-like",
            help="Then rerun the chapter's thesis figures on the most thesis-like set "
            "(<results>/thesis-like/<experiment>/README.md).",
        ),
    ] = False,
    workers: Workers = None,
    scheduler: Scheduler = None,
    results: Results = RESULTS_DIR,
    quiet: Quiet = False,
) -> None:
    """Every claim of EXPERIMENT over parameter sets drawn from its spec's [priors] (Halton).

    One metrics-only row per (set, seed) in <results>/robustness/<experiment>.h5 (resumes);
    every call (also one stopped by Ctrl-C or kill) exports the study to
    <results>/robustness/<experiment>.csv and .json, which 'empc report', 'check' and 'all'
    read (the tables, labels and deciding parameters).
    """
    from empc_cli.runs.robustness import TABLE_IDS, describe, run_robustness

    experiment(name)
    start = time.perf_counter()
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        des, (ran, kept, failed) = run_robustness(name, samples, seeds, results, engine, bar)
        page = None
        if thesis_like:
            from empc_cli.report.robustness import draw_thesis_like

            page = draw_thesis_like(results, name, engine, bar)
    typer.echo(
        f"robustness {name}: {describe(des, seeds)}; {ran} rows written ({failed} failed), "
        f"{kept} kept, {time.perf_counter() - start:.1f} s; 'empc report' writes "
        f"{TABLE_IDS[name]}" + (f"; thesis-like figures: {page}" if page else "")
    )


@app.command()
def report(
    results: Results = RESULTS_DIR,
    out: Annotated[Path | None, typer.Option(help="Output folder (default: --results).")] = None,
    only: Annotated[list[str] | None, typer.Option(help="Draw only this figure id.")] = None,
) -> None:
    """Draw figures (results/figures/), tables (results/tables/), the gallery index.html and
    the reproduction report REPORT.md."""
    from empc_cli.report import draw_figures, write_tables
    from empc_cli.report.records import write_documents

    if not results.is_dir():  # a mistyped folder must not look like success
        raise EmpcError(f"results folder {results} does not exist; 'empc run all' fills it")
    target = out or results
    written, skipped, kept = draw_figures(results, target, only)
    if not any((results / "traces").glob("*/*.h5")) and not any(results.glob("sweeps/*.h5")):
        typer.echo(f"report: no traces in {results / 'traces'} yet; 'empc run all' fills it")
    typer.echo(
        f"figures: {len(written) // 2} written, {len(kept)} up to date in {target / 'figures'}"
    )
    if skipped:
        typer.echo(
            f"figures: {len(skipped)} skipped, traces not run yet ({', '.join(skipped)}); "
            "'empc run all' runs them"
        )
    if not only:
        tables = write_tables(results, target)
        typer.echo(f"tables: {len({p.stem for p in tables})} written to {target / 'tables'}")
        gallery, report = write_documents(results, target)
        typer.echo(f"gallery: {gallery}\nreport: {report}")


BaselineFile = Annotated[
    Path, typer.Option("--baseline-file", help="Baseline of run metrics (empc baseline).")
]


@app.command()
def check(
    seeds: Annotated[
        int, typer.Option(min=1, max=10_000, help="Seeds for claims that rest on noise (1-10000).")
    ] = 50,
    results: Results = RESULTS_DIR,
    json_out: Annotated[
        bool, typer.Option("--json", help="Also write the ledger to <results>/claims.json.")
    ] = False,
    baseline: Annotated[
        bool, typer.Option("--baseline", help="Also compare run metrics with the baseline.")
    ] = False,
    baseline_file: BaselineFile = BASELINE_FILE,
    workers: Workers = None,
    scheduler: Scheduler = None,
    quiet: Quiet = False,
) -> None:
    """Evaluate the thesis claims on traces (missing runs run on the engine); exit 1 on a FAIL.

    With --baseline, exit 1 also when a run's config hash or a metric drifted.
    """
    from empc_cli.claims.ledger import (
        TOLERANCE_TEXT,
        baseline_jobs,
        claim_jobs,
        compare,
        current_metrics,
        evaluate_claims,
        flat_jobs,
        read_baseline,
        write_claims,
    )
    from empc_cli.runs.engine import run_jobs

    reference = read_baseline(baseline_file) if baseline else None
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        # the claim and baseline runs in one stream (no batch ends on a tail with a worker idle)
        extra = list(baseline_jobs(results).values()) if reference is not None else []
        run_jobs([*flat_jobs(claim_jobs(results, seeds)), *extra], engine, bar, "runs")
        rows = evaluate_claims(results, seeds, engine, bar)
        current = current_metrics(results, engine, bar) if reference is not None else None
    counts = _print_claims(rows, _robustness(results), results)
    if json_out:
        typer.echo(f"ledger: {write_claims(rows, results / CLAIMS_FILE)}")
    failing = counts["fail"] > 0
    if reference is not None and current is not None:
        drifts = compare(reference, current)
        for d in drifts:
            typer.echo(str(d))
        bad = sum(d.failing for d in drifts)
        typer.echo(
            f"baseline: {len(current)} runs compared with {baseline_file}, {bad} drifts "
            f"({TOLERANCE_TEXT})"
        )
        failing = failing or bad > 0
    if failing:
        raise typer.Exit(1)


def _robustness(results: Path) -> dict[str, dict[str, object]]:
    from empc_cli.runs.robustness import robustness_labels

    return robustness_labels(results)


def _print_claims(
    rows: list[ClaimResult],
    robust: dict[str, dict[str, object]] | None = None,
    results: Path | None = None,
) -> dict[str, int]:
    """One line per claim and the totals line; returns the counts by verdict. A FINDING with
    a robustness result (``empc robustness``) carries its label and share of sets."""
    typer.echo(f"{'id':<28} {'figure':<14} {'verdict':<8} {'measured':<36} threshold  statement")
    for r in rows:
        c = r.claim
        rule = c.threshold + (f" in >= {c.min_fraction:.0%} of seeds" if c.seeded else "")
        typer.echo(
            f"{c.id:<28} {c.figure:<14} {r.verdict:<8} {r.measured:<36} "
            f"{rule}  {c.statement} [{c.statistic}]" + _robust_note(r, robust or {})
        )
    counts = {v: sum(r.verdict == v.upper() for r in rows) for v in ("pass", "fail", "finding")}
    if results is not None:
        from empc_cli.runs.robustness import study_lines

        for line in study_lines(results):
            typer.echo(line)
    typer.echo(
        f"claims: {counts['pass']} pass, {counts['fail']} fail, {counts['finding']} findings"
    )
    return counts


def _robust_note(result: ClaimResult, robust: dict[str, dict[str, object]]) -> str:
    """The robustness label of a FINDING: label, share of parameter sets on which the
    thesis's statement holds with its Wilson interval, or why it has none."""
    from empc_cli.runs.robustness import not_studied

    if result.verdict != "FINDING":
        return ""
    found = robust.get(result.claim.id)
    if found is None:
        why = not_studied(result.claim) or "its study has not run ('make robustness')"
        return f" [robustness: not studied, {why}]"
    share, sets, (lo, hi) = found["share"], found["sets"], found["ci95"]
    return (
        f" [robustness: {found['label']}, thesis holds on {share:.0%} "
        f"({lo:.0%}-{hi:.0%}) of {sets} sets]"
    )


@app.command("baseline")
def write_baseline_cmd(
    results: Results = RESULTS_DIR,
    out: BaselineFile = BASELINE_FILE,
    workers: Workers = None,
    scheduler: Scheduler = None,
    quiet: Quiet = False,
) -> None:
    """Write the metric baseline of every registered run (missing runs are run first).

    Generate it from fresh traces (make baseline: an empty build/baseline-runs) and commit it.
    """
    from empc_cli.claims.ledger import write_baseline

    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        path = write_baseline(results, out, engine, bar)
    typer.echo(f"baseline: {path}")


@app.command("all")
def all_cmd(
    seeds: Annotated[
        int, typer.Option(min=1, max=10_000, help="Seeds for claims that rest on noise (1-10000).")
    ] = 50,
    results: Results = RESULTS_DIR,
    force: Force = False,
    workers: Workers = None,
    scheduler: Scheduler = None,
    quiet: Quiet = False,
) -> None:
    """Every run, every figure and table, the claim ledger, the gallery and the report; one
    summary line.

    Exit 1 when an expected claim fails (after everything is written).
    """
    from empc_cli.claims.ledger import claim_jobs, evaluate_claims, flat_jobs, write_claims
    from empc_cli.report import draw_figures, write_tables
    from empc_cli.report.records import write_documents

    start = time.perf_counter()
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        claim_runs = flat_jobs(claim_jobs(results, seeds))
        done, kept = _run_everything(results, force, engine, bar, claim_runs)
        rows = evaluate_claims(results, seeds, engine, bar)
        # the figures on the same workers (measured break-even: docs/performance.md)
        written, skipped, up_to_date = draw_figures(results, results, engine=engine)
    tables = write_tables(results, results)
    counts = _print_claims(rows, _robustness(results), results)
    write_claims(rows, results / CLAIMS_FILE)
    gallery, report = write_documents(results, results)
    typer.echo(
        f"all: runs {done} done, {kept} skipped (same config); figures {len(written) // 2} "
        f"written, {len(up_to_date)} up to date, {len(skipped)} not drawn; "
        f"tables {len({p.stem for p in tables})}; claims "
        f"{counts['pass']} passed, {counts['fail']} failed, {counts['finding']} findings; "
        f"{gallery}, {report}; wall time {time.perf_counter() - start:.1f} s"
    )
    if counts["fail"]:
        raise typer.Exit(1)


@bench_app.command("auv")
def bench_auv(
    steps: Annotated[
        int, typer.Option(min=1, max=STEPS_MAX, help="Closed-loop steps per controller.")
    ] = 500,
    offset: Annotated[
        float,
        typer.Option(help="Initial offset (m, in (0, 1000]).", callback=_finite_range(0, 1e3)),
    ] = 100.0,
    spec: SpecFile = None,
) -> None:
    """Per-step median times of C1-C7 and the EKF (linearise, assemble, solve, whole step)."""
    from empc_cli.runs.auv import benchmark

    delta = resolve_config("auv", {}, spec)["mpc"]["sample_time_s"]
    overrides = {"run.offset_m": offset, "run.duration_s": steps * delta}
    typer.echo(benchmark(resolve_config("auv", overrides, spec)))


@bench_app.command("pbr")
def bench_pbr(seed: Seed = None, spec: SpecFile = None) -> None:
    """Per-step median times of the PBR filters (EKF, UKF, UKF + mu_max, PF, PF + mu_max)."""
    from empc_cli.runs.bench_filters import PBR_FILTERS, filter_table

    overrides = {"run.mode": "continuous"} | ({} if seed is None else {"run.seed": seed})
    typer.echo(filter_table("pbr", PBR_FILTERS, overrides, spec))


@bench_app.command("unobservable")
def bench_unobservable(
    steps: Annotated[
        int, typer.Option(min=1, max=STEPS_MAX, help="Closed-loop steps per filter.")
    ] = 50,
    seed: Seed = None,
    spec: SpecFile = None,
) -> None:
    """Per-step median times of the section 5.4 filters (EKF, UKF, PF) and of the NMPC."""
    from empc_cli.runs.bench_filters import UNOBSERVABLE_FILTERS, filter_table

    overrides: dict[str, object] = {"run.steps": steps}
    if seed is not None:
        overrides["run.seed"] = seed
    typer.echo(filter_table("unobservable", UNOBSERVABLE_FILTERS, overrides, spec))


@app.command()
def diff(
    a: Annotated[Path, typer.Argument(metavar="A.h5", help="First trace.")],
    b: Annotated[Path, typer.Argument(metavar="B.h5", help="Second trace.")],
) -> None:
    """Two traces side by side: the config keys that differ, every metric and B/A."""
    from empc_cli.api import diff as diff_traces

    keys, metrics = diff_traces(a, b)
    typer.echo(f"A: {a}\nB: {b}")
    typer.echo(f"config: {len(keys)} {'key differs' if len(keys) == 1 else 'keys differ'}")
    for key, row in keys.iterrows():
        typer.echo(f"  {key}: {row['a']} -> {row['b']}")
    typer.echo("metrics:" if len(metrics) else "metrics: none")
    if len(metrics):
        typer.echo(metrics.to_string(float_format=lambda v: f"{v:.6g}", na_rep="-"))


@app.command()
def version() -> None:
    """Print the empc version."""
    typer.echo(__version__)


def main() -> None:
    """Console entry point: one-line errors, exit code 2 for bad input."""
    command = typer.main.get_command(app)
    try:
        code = command.main(prog_name="empc", standalone_mode=False)
    except NoArgsIsHelpError as exc:  # bare ``empc`` or ``empc run``: show the help
        typer.echo(exc.format_message())
        code = 0
    except typer.Exit as exc:
        code = exc.exit_code
    except typer.TyperException as exc:  # usage errors: unknown option, bad choice, ...
        message = " ".join(exc.format_message().split())
        typer.echo(f"empc: error: {message}", err=True)
        code = 2
    except EmpcError as exc:
        typer.echo(f"empc: error: {exc}", err=True)
        code = 2
    except RunFailed as exc:
        typer.echo(f"empc: run failed: {exc}", err=True)
        code = 1
    except typer.Abort:
        typer.echo("empc: interrupted", err=True)
        code = 130
    sys.exit(code if isinstance(code, int) else 0)

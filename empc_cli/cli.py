"""The ``empc`` command line (Typer). Bad input ends with one line on stderr and exit code 2."""

from __future__ import annotations

import copy
import inspect
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from enum import StrEnum
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Annotated, Any

import typer
from typer.core import TyperGroup

from empc_cli.core.config import BASELINE_FILE, CLAIMS_FILE, get
from empc_cli.core.files import check_folder, check_output_file, probe_folder
from empc_cli.core.options import Option, plain_cases
from empc_cli.core.runner import (
    EXPERIMENTS,
    RESULTS_DIR,
    Experiment,
    compile_notice,
    execute,
    experiment,
    progress_bar,
    resolve_config,
    trace_path,
)
from empc_cli.core.schema import SEED_MAX, STEPS_MAX
from empc_cli.errors import EmpcError, RunFailed, interrupted

MAX_RUNS = 1_000_000  # runs of one sweep grid unless --max-runs raises it

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rich.progress import Progress

    from empc_cli.claims import ClaimResult
    from empc_cli.core.engine import Engine
    from empc_cli.core.runner import Job


def _help_without_command(ctx: typer.Context) -> None:
    """A bare ``empc`` or ``empc run``: the group's help, exit 0."""
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(0)


def _group(help_text: str, **options: object) -> typer.Typer:
    # rich_markup_mode None: a help text is printed as written ("[sweep]" is not markup)
    options = {"callback": _help_without_command, **options}
    return typer.Typer(
        invoke_without_command=True, help=help_text, rich_markup_mode=None, **options
    )


def _print_version(value: bool) -> None:
    if value:
        from empc_cli import __version__  # looked up here: no other command needs it

        typer.echo(f"empc {__version__}")
        raise typer.Exit(0)


def _root(
    ctx: typer.Context,
    version: Annotated[
        bool,
        typer.Option(
            "--version", is_eager=True, callback=_print_version, help="Print the version, exit."
        ),
    ] = False,
) -> None:
    _help_without_command(ctx)


app = _group(
    "Reproduce Marafioti (NTNU 2010), Enhanced MPC, from closed-loop runs.",
    pretty_exceptions_enable=False,
    callback=_root,
)


class _Made(Mapping[str, Any]):
    """Subcommands made (click commands from the Typer ones, their flags plain) when first
    looked up: a command converts only the subcommands it runs, not every option of every
    command (start-up, docs/performance.md); listing them (help, docs) makes them all."""

    def __init__(self) -> None:
        self._made: dict[str, Any] = {}

    def _names(self) -> list[str]:
        raise NotImplementedError

    def _has(self, name: str) -> bool:
        return name in self._names()

    def _make(self, name: str) -> Any:
        raise NotImplementedError

    def __getitem__(self, name: str) -> Any:
        if name not in self._made:
            if not self._has(name):
                raise KeyError(name)
            self._made[name] = _plain_tree(self._make(name))
        return self._made[name]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and (name in self._made or self._has(name))

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())


class _RootCommands(_Made):
    """The subcommands of ``empc``: ``app``'s commands, then its groups, as Typer orders them."""

    def __init__(self, typer_app: typer.Typer) -> None:
        super().__init__()
        self._commands = {
            info.name or info.callback.__name__.lower().replace("_", "-"): info
            for info in typer_app.registered_commands
            if info.callback is not None
        }
        self._groups = {info.name: info for info in typer_app.registered_groups if info.name}

    def _names(self) -> list[str]:
        return [*self._commands, *self._groups]

    def _has(self, name: str) -> bool:
        return name in self._commands or name in self._groups

    def _make(self, name: str) -> Any:
        one = typer.Typer(add_completion=False, rich_markup_mode=None)
        if name in self._commands:
            one.registered_commands.append(self._commands[name])
            return typer.main.get_command(one)
        one.registered_groups.append(self._groups[name])
        return typer.main.get_command(one).commands[name]  # type: ignore[attr-defined]


class _RunCommands(_Made):
    """The subcommands of ``empc run``: ``run <study>`` for every study (its options read
    and converted when it is looked up: ``empc run auv`` looks up no other study, not even
    the installed plug-ins), then the group's own."""

    def __init__(self, own: Mapping[str, Any]) -> None:
        super().__init__()
        self._own = list(own)
        self._made.update({name: _plain_tree(cmd) for name, cmd in own.items()})

    def _names(self) -> list[str]:
        return [*(n for n in EXPERIMENTS if n not in self._own), *self._own]

    def _has(self, name: str) -> bool:
        return name in self._own or name in EXPERIMENTS

    def _make(self, name: str) -> Any:
        one = typer.Typer(add_completion=False, rich_markup_mode=None)
        one.command(name)(_run_command(name, EXPERIMENTS.study(name)))
        return typer.main.get_command(one)


class _RunGroup(TyperGroup):
    """``empc run``: its study commands made on first use (:class:`_RunCommands`)."""

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.commands = _RunCommands(self.commands)  # type: ignore[assignment]


run_app = _group("Run one experiment case and write its trace.", cls=_RunGroup)
app.add_typer(run_app, name="run")
bench_app = _group("Step-time benchmarks.")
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


def _seed_range(value: int | None) -> int | None:
    """Typer callback: a seed in 0..2^63-1 (checked here: Typer's range text would print
    the 19 digits of 2^63-1 in every help)."""
    if value is not None and not 0 <= value <= SEED_MAX:
        raise typer.BadParameter(f"{value} is not in 0 to 2^63-1")
    return value


Seed = Annotated[
    int | None,
    typer.Option(callback=_seed_range, help="Seed of the run's Generator (0 to 2^63-1)."),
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
    typer.Option(
        "--print-config",
        help="Print the resolved config as JSON (its hash on stderr) and run nothing; an "
        "option left out takes the spec's value.",
    ),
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
Scheduler = Annotated[
    str | None,
    typer.Option(help="Address of an existing Dask scheduler, e.g. tcp://HOST:8786."),
]


def _report_outcome(outcome, quiet: bool) -> None:
    if not quiet:
        what = "kept (same config hash)" if outcome.skipped else f"{outcome.seconds:.2f} s"
        typer.echo(f"{outcome.path}: {what}")


def _resolve(
    exp: Experiment,
    overrides: dict,
    spec: Path | None,
    sets: list[str] | None,
    given: dict[str, str] | None = None,
) -> dict:
    """The spec with the command's options and its ``--set KEY=VALUE`` items applied;
    ``given`` names the option that set a key (``{"mpc.controller": "--controller C4"}``)."""
    from empc_cli.core.overrides import parse_set

    extra = parse_set(exp.name, list(sets or []), resolve_config(exp.name, {}, spec))
    for key, value in extra.items():
        if overrides.get(key) is not None and overrides[key] != value:
            other = (given or {}).get(key, "another option of the command")
            raise EmpcError(f"--set {key}={value} contradicts {other}")
    return resolve_config(exp.name, {**overrides, **extra}, spec)


def _given(options: tuple[Option, ...], values: dict[str, Any], case: dict) -> dict[str, str]:
    """Which option set each key of ``case``: the option with that key, else the one whose
    value is the key's value (a study's ``run_cases`` maps --controller to mpc.controller)."""
    named: dict[str, str] = {}
    for key, value in case.items():
        if value is None:
            continue
        if key == "run.seed":
            named[key] = f"--seed {value}"
            continue
        for option in options:
            given = values.get(option.name)
            if given is None or option.kind is bool:
                continue
            if option.key == key or (option.key is None and str(given) == str(value)):
                named[key] = f"{option.flag or '--' + option.name.replace('_', '-')} {given}"
                break
    return named


def _print_config(configs: list[dict]) -> None:
    """One JSON document on stdout (the config, or a list of configs); each hash on stderr."""
    import json

    from empc_cli.core.config import config_sha256

    document = configs[0] if len(configs) == 1 else configs
    typer.echo(json.dumps(document, indent=2, sort_keys=True))
    for config in configs:
        typer.echo(f"config_sha256: {config_sha256(config)}", err=True)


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
        _print_config([config])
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


def _option(option: Option) -> inspect.Parameter:
    """The Typer parameter of one declared option: choices become an enum (click's 'is not
    one of' error), int ranges min/max, float ranges a finite (low, high] check."""
    kind: object = option.kind
    if option.choices is not None:
        kind = StrEnum(f"{option.name}_choices", {c: c for c in option.choices})
    extra: dict[str, object] = {}
    if option.minimum is not None or option.maximum is not None:
        extra = {"min": option.minimum, "max": option.maximum}
    if option.within is not None:
        extra = {"callback": _finite_range(*option.within)}
    flag = option.flag or "--" + option.name.replace("_", "-")
    default = False if option.kind is bool else None
    if option.kind is not bool:
        kind = kind | None  # a required option is checked by the command (--print-config)
    if option.required:
        extra["help"] = f"{option.help} Required (except with --print-config)."
    return inspect.Parameter(
        option.name,
        inspect.Parameter.KEYWORD_ONLY,
        default=default,
        annotation=Annotated[kind, typer.Option(flag, **{"help": option.help, **extra})],
    )


COMMON_OPTIONS = {  # every 'empc run <study>' command has these after the study's own
    "seed": (Seed, None),
    "out": (Out, None),
    "results": (Results, RESULTS_DIR),
    "spec": (SpecFile, None),
    "set_": (SetItems, None),
    "print_config": (PrintConfig, False),
    "force": (Force, False),
    "quiet": (Quiet, False),
}


def _run_command(name: str, study: ModuleType) -> Callable[..., None]:
    """``empc run <name>``: the study's declared options (``OPTIONS``, ``run_cases``) and
    the common ones; each case is resolved, checked and run (or printed)."""

    options: tuple[Option, ...] = getattr(study, "OPTIONS", ())

    def command(**values: object) -> None:
        values = {k: v.value if isinstance(v, StrEnum) else v for k, v in values.items()}
        exp = experiment(name)
        spec, sets = values["spec"], values["set_"]
        for option in options:  # required, unless --print-config: then the spec's value
            if not option.required or values[option.name] is not None:
                continue
            flag = option.flag or "--" + option.name.replace("_", "-")
            if not values["print_config"]:
                raise EmpcError(f"missing option {flag}")
            if option.key is not None:
                values[option.name] = get(resolve_config(name, {}, spec), option.key)
        cases_of = getattr(study, "run_cases", None)
        if cases_of is None:
            cases = plain_cases(options, values)
        else:
            cases = cases_of(values, exp)
        configs = [
            _resolve(
                exp,
                {**case, "run.seed": values["seed"]},
                spec,
                sets,
                _given(options, values, {**case, "run.seed": values["seed"]}),
            )
            for case in cases
        ]
        if exp.prepare is not None:
            configs = [exp.prepare(config) for config in configs]
        if values["print_config"]:
            _print_config(configs)
            return
        compile_notice(name)
        with progress_bar(values["quiet"]) as bar:
            for config in configs:
                path = values["out"] or trace_path(values["results"], name, exp.case_of(config))
                _report_outcome(execute(exp, config, path, bar, values["force"]), values["quiet"])

    params = [_option(o) for o in options]
    params += [
        inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=d, annotation=a)
        for n, (a, d) in COMMON_OPTIONS.items()
    ]
    command.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
    command.__doc__ = getattr(study, "HELP", study.TITLE)
    command.__name__ = f"run_{name.replace('-', '_')}"
    return command


data_app = _group("Data sets of the experiments.")
app.add_typer(data_app, name="data")


DataMode = StrEnum("DataMode", {m: m for m in EXPERIMENTS.study("pbr").MODES})


@data_app.command("export")
def data_export(
    name: Annotated[str, typer.Argument(metavar="EXPERIMENT", help="Only 'pbr'.")],
    out: Annotated[Path, typer.Option(help="CSV file to write.")],
    seed: Seed = None,
    mode: Annotated[DataMode, typer.Option(help="Data set of this mode.")] = DataMode.continuous,  # type: ignore[attr-defined]
    spec: SpecFile = None,
) -> None:
    """Write the synthetic surrogate data set of a seed as CSV (the --data format)."""
    export = experiment(name).export_data
    if export is None:
        have = [n for n in EXPERIMENTS if EXPERIMENTS[n].export_data is not None]
        raise EmpcError(
            f"no data set to export for experiment {name!r} (only {', '.join(map(repr, have))})"
        )
    config = resolve_config(name, {"run.seed": seed, "run.mode": mode.value}, spec)
    path = export(config, out)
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


def _engine(workers: int | None, scheduler: str | None, quiet: bool = True) -> Engine:
    """The run engine; unless ``quiet``, it says on stderr where the runs go (and why)."""
    from empc_cli.core.engine import Engine

    say = None if quiet else lambda text: typer.echo(f"empc: {text}", err=True)
    return Engine(workers, scheduler, say)


def _run_everything(
    results: Path,
    force: bool,
    engine: Engine,
    bar: Progress | None,
    extra: Sequence[Job] = (),
) -> tuple[int, int]:
    """Every registered case and the ``extra`` runs (the claims' seeds in ``empc all``), then
    each sweep figure's metrics table; (runs and rows done, kept). A trace is counted once."""
    from empc_cli.core.config import config_sha256
    from empc_cli.core.engine import job_tasks
    from empc_cli.core.runner import case_jobs
    from empc_cli.core.sweep import MetricsSweep, default_points, figure_sweeps, figure_table

    jobs = [
        job
        for exp in EXPERIMENTS.values()
        for job in case_jobs(exp, tuple(exp.cases), results)[0].values()
    ]
    outcomes, tasks = job_tasks([*jobs, *extra], bar, "runs", force)
    running: dict[str, dict[str, Path]] = {}  # experiment -> config hash -> trace run now
    for job in [*jobs, *extra]:
        if job.path not in outcomes:
            running.setdefault(job.experiment, {}).setdefault(config_sha256(job.config), job.path)
    sweeps = [
        MetricsSweep(name, default_points(name), figure_table(results, fig_id), bar)
        for fig_id, name in figure_sweeps().items()
    ]
    for s in sweeps:  # a sweep row that is also a trace run here is made from that trace
        s.reuse(running.get(s.name, {}))
    try:  # one stream, dearest first: no batch ends on a tail with a worker idle
        engine.run([*tasks, *(t for s in sweeps for t in s.tasks)])
        for s in sweeps:
            s.fill(lambda path: outcomes[path].seconds)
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
            metavar="KEY=VALUES",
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
    from empc_cli.core.sweep import (
        auv_grid,
        check_size,
        check_table,
        default_points,
        parse_grid,
        parse_values,
        run_metrics_sweep,
        run_sweep,
        with_seeds,
    )
    from empc_cli.core.sweep import grid as product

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
        if c not in EXPERIMENTS.study("auv").OPTIONS[0].choices:
            raise EmpcError(f"unknown controller {c!r} (choose from C1..C7)")
    if min((p["run.offset_m"] for p in points if "run.offset_m" in p), default=1.0) <= 0:
        raise EmpcError("offsets must be positive")
    start = time.perf_counter()
    with _engine(workers, scheduler, quiet) as engine, progress_bar(quiet) as bar:
        if metrics_only:
            table = check_table(out or results / "sweeps" / f"{name}.h5")
            ran, kept, failed = run_metrics_sweep(name, points, table, engine, bar)
            summary = f"{ran} rows written ({failed} failed), {kept} kept; {table}"
        else:
            outcomes = run_sweep(name, points, results, engine, bar)
            kept = sum(o.skipped for o in outcomes)
            summary = f"{len(outcomes) - kept} done, {kept} kept"
    typer.echo(f"sweep {name}: {summary}, {time.perf_counter() - start:.1f} s")


@app.command()
def robustness(
    name: Annotated[
        str, typer.Argument(metavar="EXPERIMENT", help="auv, pbr, pe-mpc or unobservable.")
    ],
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
    """Every claim of EXPERIMENT over parameter sets drawn from its spec's priors (Halton).

    One metrics-only row per (set, seed) in <results>/robustness/<experiment>.h5 (resumes);
    every call (also one stopped by Ctrl-C or kill) exports the study to
    <results>/robustness/<experiment>.csv and .json, which 'empc report', 'check' and 'all'
    read (the tables, labels and deciding parameters).
    """
    from empc_cli.core.robustness import TABLE_IDS, describe, run_robustness

    experiment(name)
    if samples * seeds > MAX_RUNS:  # before a design of that size is drawn
        raise EmpcError(
            f"--samples {samples:,} x --seeds {seeds:,} = {samples * seeds:,} runs, more than "
            f"the limit of {MAX_RUNS:,}"
        )
    start = time.perf_counter()
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        des, (ran, kept, failed) = run_robustness(name, samples, seeds, results, engine, bar)
        page = None
        if thesis_like:
            from empc_cli.report.thesis_like import draw_thesis_like

            page = draw_thesis_like(results, name, engine, bar)
    typer.echo(
        f"robustness {name}: {describe(des, seeds)}; {ran} rows written ({failed} failed), "
        f"{kept} kept, {time.perf_counter() - start:.1f} s; 'empc report' writes "
        f"{TABLE_IDS[name]}" + (f"; thesis-like figures: {page}" if page else "")
    )


def _look(formats: str, dpi: int | None, style: str | None, no_title: bool) -> Any:
    """The figures' :class:`~empc_cli.report.style.Look` from the report's options."""
    from empc_cli.report import style as figure_style

    chosen = tuple(dict.fromkeys(f.strip().lower() for f in formats.split(",") if f.strip()))
    unknown = [f for f in chosen if f not in figure_style.FORMATS]
    if unknown or not chosen:
        raise EmpcError(
            f"--format {formats!r}: choose from {', '.join(figure_style.FORMATS)} "
            "(comma-separated, e.g. png,pdf)"
        )
    return figure_style.Look(
        formats=chosen,
        dpi=figure_style.DPI if dpi is None else dpi,
        style=None if style is None else figure_style.check_style(style),
        title=not no_title,
    )


@app.command()
def report(
    trace: Annotated[
        Path | None,
        typer.Argument(
            metavar="[TRACE.h5]",
            help="Draw only the figures this one trace feeds, into --out (default: the "
            "trace's folder).",
            show_default=False,
        ),
    ] = None,
    results: Results = RESULTS_DIR,
    out: Annotated[Path | None, typer.Option(help="Output folder (default: --results).")] = None,
    only: Annotated[
        list[str] | None, typer.Option(metavar="FIG_ID", help="Draw only this figure id.")
    ] = None,
    formats: Annotated[
        str,
        typer.Option("--format", help="Figure files, comma-separated: png, pdf and/or svg."),
    ] = "png,pdf",
    dpi: Annotated[
        int | None,
        typer.Option(min=50, max=2400, help="PNG resolution, dots per inch (default: 150)."),
    ] = None,
    style: Annotated[
        str | None,
        typer.Option(
            metavar="FILE_OR_NAME",
            help="A matplotlib style over the default look: a style name "
            "(seaborn-v0_8-paper) or a .mplstyle file; rcParams of a matplotlibrc are "
            "honoured too.",
        ),
    ] = None,
    no_title: Annotated[
        bool,
        typer.Option("--no-title", help="No 'Figure N: ...' title (a paper has its caption)."),
    ] = False,
) -> None:
    """Draw figures (results/figures/), tables (results/tables/), the gallery index.html and
    the reproduction report REPORT.md; or, given TRACE.h5, the figures of that one trace."""
    from empc_cli.core.trace import scan_traces
    from empc_cli.report.catalogue import draw_figures, draw_trace, write_tables
    from empc_cli.report.documents import write_documents

    look = _look(formats, dpi, style, no_title)
    if trace is not None:
        if only:
            raise EmpcError("--only draws from --results; with TRACE.h5 drop --only")
        target = check_folder(out or trace.parent, "--out")
        written, needs_more = draw_trace(trace, target, look)
        typer.echo(f"figures: {len(written)} files written to {target}")
        for fig_id, cases in needs_more.items():
            typer.echo(f"figures: {fig_id} not drawn, it reads the runs {', '.join(cases)}")
        if not written and not needs_more:
            typer.echo(f"figures: {trace} feeds no figure (see 'empc list' for the cases)")
        return
    if not results.is_dir():  # a mistyped folder must not look like success
        raise EmpcError(f"results folder {results} does not exist; 'empc run all' fills it")
    target = probe_folder(out or results, "--out")  # read-only, full, not a folder: now
    written, skipped, kept, failed = draw_figures(results, target, only, look=look)
    if not any((results / "traces").glob("*/*.h5")) and not any(results.glob("sweeps/*.h5")):
        typer.echo(f"report: no traces in {results / 'traces'} yet; 'empc run all' fills it")
    typer.echo(
        f"figures: {len(written) // len(look.formats)} written, {len(kept)} up to date in "
        f"{target / 'figures'}"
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
    foreign = scan_traces(results)
    if foreign:
        typer.echo(f"report: skipped {len(foreign)} trace(s) that are not valid:")
        for path, why in foreign:
            typer.echo(f"  {path}: {why.removeprefix(f'trace {path}').lstrip(': ')}")
    if failed:
        shown = "; ".join(f"{fig}: {why}" for fig, why in failed[:3])
        more = f"; and {len(failed) - 3} more" if len(failed) > 3 else ""
        raise EmpcError(f"{len(failed)} figure(s) not drawn: {shown}{more}")


BaselineFile = Annotated[
    Path, typer.Option("--baseline-file", help="Baseline of run metrics (empc baseline).")
]


QUICK_SEEDS = 5  # empc check --quick: a first look; NOT RESOLVED where 5 seeds cannot tell


@app.command()
def check(
    seeds: Annotated[
        int | None,
        typer.Option(
            min=1, max=10_000, help="Seeds for claims that rest on noise (1-10000; default 50)."
        ),
    ] = None,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            help=f"A first look: {QUICK_SEEDS} seeds (a seeded claim those cannot resolve is "
            "NOT RESOLVED, not FAIL).",
        ),
    ] = False,
    only: Annotated[
        list[str] | None,
        typer.Option(
            "--experiment", metavar="EXPERIMENT", help="Only the claims of this experiment."
        ),
    ] = None,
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

    A seeded claim that misses its share of seeds while the Wilson 95 % interval of the
    share still contains that share is NOT RESOLVED (too few seeds; exit 0). With
    --baseline, exit 1 also when a run's config hash or a metric drifted.
    """
    from empc_cli.core.machine import describe as describe_machine
    from empc_cli.core.machine import machine
    from empc_cli.report.ledger import (
        TOLERANCE_TEXT,
        baseline_jobs,
        baseline_platform,
        claim_jobs,
        compare,
        current_metrics,
        evaluate_claims,
        flat_jobs,
        read_baseline,
        write_claims,
    )

    if quick and seeds is not None and seeds != QUICK_SEEDS:
        raise EmpcError(f"--quick ({QUICK_SEEDS} seeds) contradicts --seeds {seeds}")
    seeds = QUICK_SEEDS if quick else (50 if seeds is None else seeds)
    reference = read_baseline(baseline_file) if baseline else None
    extra = list(baseline_jobs(results).values()) if reference is not None else []
    per_claim = claim_jobs(results, seeds, only)
    jobs = [*flat_jobs(per_claim), *extra]
    typer.echo(_plan(jobs, seeds, results, json_out))
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        # the claim and baseline runs in one stream (no batch ends on a tail with a worker
        # idle), each claim evaluated here as soon as its runs are in (no tail of claims)
        rows = evaluate_claims(
            results, seeds, engine, bar, only, extra=extra, label="runs", per_claim=per_claim
        )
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
        if bad:  # where each side was computed: a drift on another computer names both
            typer.echo(f"baseline platform: {describe_machine(baseline_platform(baseline_file))}")
            typer.echo(f"this platform:     {describe_machine(machine())}")
        failing = failing or bad > 0
    if failing:
        raise typer.Exit(1)


def _plan(jobs: list[Job], seeds: int, results: Path, json_out: bool) -> str:
    """What a check will do, said before it starts: runs to make, runs kept, where."""
    from empc_cli.core.config import config_sha256
    from empc_cli.core.trace import stored_config_sha256

    unique = {job.path: job for job in jobs}
    kept = sum(stored_config_sha256(j.path) == config_sha256(j.config) for j in unique.values())
    ledger = f", the ledger to {results / CLAIMS_FILE}" if json_out else ""
    return (
        f"check: {len(unique)} runs at {seeds} seeds, {len(unique) - kept} to run and {kept} "
        f"kept; traces in {results / 'traces'}{ledger}"
    )


def _robustness(results: Path) -> dict[str, dict[str, object]]:
    from empc_cli.core.robustness import robustness_labels

    return robustness_labels(results)


def _print_claims(
    rows: list[ClaimResult],
    robust: dict[str, dict[str, object]] | None = None,
    results: Path | None = None,
) -> dict[str, int]:
    """One line per claim and the totals line; returns the counts by verdict. A FINDING with
    a robustness result (``empc robustness``) carries its label and share of sets."""
    width = max((len(r.verdict) for r in rows), default=13)
    typer.echo(
        f"{'id':<28} {'figure':<14} {'verdict':<{width}} {'measured':<36} threshold  statement"
    )
    for r in rows:
        c = r.claim
        rule = c.threshold + (f" in >= {c.min_fraction:.0%} of seeds" if c.seeded else "")
        said = "ours, not in the thesis: " if c.hypothesis else ""
        typer.echo(
            f"{c.id:<28} {c.figure:<14} {r.verdict:<{width}} {r.measured:<36} "
            f"{rule}  {said}{c.statement} [{c.statistic}]" + _robust_note(r, robust or {})
        )
    counts = {v: sum(r.verdict == v.upper() for r in rows) for v in ("pass", "finding")}
    counts["fail"] = sum(r.failing for r in rows)  # FAIL, or an expected hypothesis not holding
    counts["not resolved"] = sum(r.verdict == "NOT RESOLVED" for r in rows)
    counts["holds"] = sum(r.verdict == "HOLDS" for r in rows)
    counts["does not hold"] = sum(r.verdict == "DOES NOT HOLD" for r in rows)
    if results is not None:
        from empc_cli.core.robustness import study_lines

        for line in study_lines(results):
            typer.echo(line)
    unresolved = (
        f", {counts['not resolved']} not resolved (the 95 % interval of the share of seeds "
        "contains the required share: more --seeds resolve them)"
        if counts["not resolved"]
        else ""
    )
    typer.echo(
        f"claims: {counts['pass']} pass, {counts['fail']} fail, {counts['finding']} findings"
        + unresolved
        + f"; our hypotheses (not in the thesis): {counts['holds']} hold, "
        f"{counts['does not hold']} do not"
    )
    return counts


def _robust_note(result: ClaimResult, robust: dict[str, dict[str, object]]) -> str:
    """The robustness label of a FINDING: label, share of parameter sets on which the
    thesis's statement holds with its Wilson interval, or why it has none."""
    from empc_cli.core.robustness import not_studied

    if result.verdict != "FINDING":
        return ""
    found = robust.get(result.claim.id)
    if found is None:
        why = not_studied(result.claim) or (
            f"its study has not run ('empc robustness {result.claim.experiment} --samples N')"
        )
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

    Generate it from fresh traces (an empty --results folder) and commit it.
    """
    from empc_cli.report.ledger import write_baseline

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
    from empc_cli.report.catalogue import draw_figures, write_tables
    from empc_cli.report.documents import write_documents
    from empc_cli.report.ledger import claim_jobs, evaluate_claims, flat_jobs, write_claims

    start = time.perf_counter()
    with _engine(workers, scheduler) as engine, progress_bar(quiet) as bar:
        claim_runs = flat_jobs(claim_jobs(results, seeds))
        done, kept = _run_everything(results, force, engine, bar, claim_runs)
        # every claim run was in that stream: the claims (reading the traces) and the tables
        # are worked out here while the workers draw the figures (docs/performance.md)
        side: dict[str, Any] = {}

        def claims_and_tables() -> None:
            from empc_cli.core.trace import shared_reads

            with shared_reads():  # a trace the claims read is not read again for a table
                side["rows"] = evaluate_claims(results, seeds, engine, bar)
                side["tables"] = write_tables(results, results)

        written, skipped, up_to_date, failed = draw_figures(
            results, results, engine=engine, meanwhile=claims_and_tables
        )
        if failed:
            skipped = [*skipped, *(fig for fig, _ in failed)]
        rows, tables = side["rows"], side["tables"]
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
    typer.echo(experiment("auv").benchmark({"run.offset_m": offset, "run.steps": steps}, spec))


@bench_app.command("pbr")
def bench_pbr(seed: Seed = None, spec: SpecFile = None) -> None:
    """Per-step median times of the PBR filters (EKF, UKF, UKF + mu_max, PF, PF + mu_max)."""
    overrides = {"run.mode": "continuous"} | ({} if seed is None else {"run.seed": seed})
    typer.echo(experiment("pbr").benchmark(overrides, spec))


@bench_app.command("unobservable")
def bench_unobservable(
    steps: Annotated[
        int, typer.Option(min=1, max=STEPS_MAX, help="Closed-loop steps per filter.")
    ] = 50,
    seed: Seed = None,
    spec: SpecFile = None,
) -> None:
    """Per-step median times of the section 5.4 filters (EKF, UKF, PF) and of the NMPC."""
    overrides: dict[str, object] = {"run.steps": steps}
    if seed is not None:
        overrides["run.seed"] = seed
    typer.echo(experiment("unobservable").benchmark(overrides, spec))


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
def warm(quiet: Quiet = False) -> None:
    """Compile ahead what a first run would compile (~1 min per study otherwise).

    Runs once every figure case of the studies with numba kernels (traces discarded), fills
    the studies' own caches (AUV: its runs' CasADi functions as compiled C) and matplotlib's
    font cache. The kernels are kept where numba keeps them ($NUMBA_CACHE_DIR if set, else
    beside the installed sources); the CasADi functions in $EMPC_CACHE_DIR/casadi if set,
    else beside the AUV model. Run it once after installing or upgrading empc.
    """
    from empc_cli.api import run
    from empc_cli.report import style  # noqa: F401  (imports matplotlib: its font cache)

    start = time.perf_counter()
    studies = [exp for exp in EXPERIMENTS.values() if exp.numba_kernels]
    jobs = [(exp.name, case) for exp in studies for case in exp.cases]
    with progress_bar(quiet) as bar:
        task = bar.add_task("warm: compiled kernels", total=len(jobs)) if bar else None
        for name, case in jobs:
            run(name, case)
            if bar is not None:
                bar.advance(task)
    for exp in EXPERIMENTS.values():
        if exp.warm is not None:
            exp.warm()
    if not quiet:
        from empc_cli.core.compiled import numba_cache_dir

        where = sorted(
            {str(numba_cache_dir(Path(EXPERIMENTS.study(exp.name).__file__))) for exp in studies}
        )
        typer.echo(
            f"warm: {len(jobs)} runs, {time.perf_counter() - start:.1f} s; numba kernels in "
            f"{', '.join(where)}"
        )


@app.command()
def version() -> None:
    """Print the empc version."""
    from empc_cli import __version__

    typer.echo(__version__)


def _plain_tree(cmd: Any) -> Any:
    """``cmd`` and its subcommands with no value placeholder on a flag (Typer's
    ``<bool>``); those of a :class:`_Made` mapping are made so."""
    help_option = cmd.get_help_option(typer.Context(cmd, info_name=cmd.name))
    for param in [*cmd.params, help_option]:
        if getattr(param, "is_flag", False):
            param.metavar = ""
    commands = getattr(cmd, "commands", {})
    if not isinstance(commands, _Made):
        for sub in commands.values():
            _plain_tree(sub)
    return cmd


def command() -> Any:
    """The command tree of ``app`` as printed by ``--help`` (and docs/cli.md); each
    subcommand is made when it is looked up (:class:`_Made`: the ``commands`` of the root
    and of ``empc run`` are mappings that make them)."""
    shell = copy.copy(app)  # the root group alone: its options, callback and help
    shell.registered_commands, shell.registered_groups = [], []
    root = typer.main.get_command(shell)
    root.commands = _RootCommands(app)  # type: ignore[attr-defined]
    return _plain_tree(root)


def _flush_stdout() -> str:
    """Flush standard output; why it failed ("" when it did not: also when closed)."""
    try:
        sys.stdout.flush()
    except (OSError, ValueError) as exc:
        try:  # the exit's own flush must not print a second error
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return getattr(exc, "strerror", None) or str(exc)
    return ""


def _after_interrupt() -> None:
    """The one line of a Ctrl-C, with SIGINT ignored while it is printed: a signal that
    tripped inside compiled code (numba) can be raised a second time at the next bytecode,
    which escaped ``main`` and ended the process by SIGINT (rc -2)."""
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
    try:
        typer.echo("empc: interrupted", err=True)
        sys.stderr.flush()
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def main() -> None:
    """Console entry point: one line on stderr for every error; exit 2 for bad input (also
    an unwritable file or standard output), 1 for a failed run, 130 for Ctrl-C."""
    for stream in (sys.stdout, sys.stderr):  # a path the terminal's encoding cannot show
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    if sys.stdout is None:  # started with stdout closed (empc list >&-)
        typer.echo("empc: error: standard output is closed", err=True)
        sys.exit(2)
    try:
        code = command().main(prog_name="empc", standalone_mode=False)
    except typer.Exit as exc:
        code = 130 if interrupted(exc) else exc.exit_code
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
    except OSError as exc:  # a write the guarded paths did not foresee: still one line
        where = f"{exc.filename}: " if exc.filename else ""
        typer.echo(f"empc: error: {where}{exc.strerror or exc}", err=True)
        code = 2
    except BaseException as exc:
        if not interrupted(exc):
            raise
        code = 130
    if code == 130:
        _after_interrupt()
    elif reason := _flush_stdout():
        typer.echo(f"empc: error: cannot write to standard output: {reason}", err=True)
        code = 2
    sys.exit(code if isinstance(code, int) else 0)

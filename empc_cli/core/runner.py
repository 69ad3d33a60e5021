"""Run wiring: experiment registry, spec resolution, resumable execution with progress.

Each experiment family registers its run function, its figure cases (CLI overrides that
make the case) and the figures each case feeds. Execution skips a run whose trace already
exists with the same config hash, so an interrupted ``empc run all`` resumes.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import itertools
import pickle
import pkgutil
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, NamedTuple

from empc_cli.core.config import SPEC_FILES, config_sha256, load_spec, resolve, spec_path
from empc_cli.core.files import SPEC_MAX, probe_writable, read_bytes, safe_name
from empc_cli.core.schema import validate_config, validate_overrides, validate_priors
from empc_cli.errors import EmpcError, note

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure
    from rich.progress import Progress

    from empc_cli.claims import Claim
    from empc_cli.core.loop import StepHook
    from empc_cli.core.trace import Trace

RESULTS_DIR = Path("results")


@dataclass(frozen=True)
class FigureSpec:
    """One figure a study offers: the traces it reads and how it is drawn."""

    fig_id: str
    experiment: str  # "" for a drawing (no trace)
    cases: tuple[str, ...]
    draw: Callable[..., Figure]  # called with one Trace per case, in order
    table: bool = False  # draw(rows): reads the rows of its sweep table, not traces
    # draw(rows_of(results)): rows from another source (robustness summaries), None = not run
    rows_of: Callable[[Path], pd.DataFrame | None] | None = None
    source: Callable[[Path], Path] | None = None  # the file rows_of reads (for the stamp)


def _no_tables(results: Path, out: Path) -> list[Path]:
    return []


@dataclass(frozen=True)
class Experiment:
    """What one study offers: how to run it, its cases, figures, tables and claims."""

    name: str
    title: str
    run: Callable[[dict[str, Any], list[StepHook] | None], Trace]
    case_of: Callable[[dict[str, Any]], str]  # case name of a resolved config
    cases: dict[str, dict[str, Any]]  # figure case -> overrides
    figures: dict[str, tuple[str, ...]]  # figure case -> figure ids it feeds
    steps_of: Callable[[dict[str, Any]], int]  # closed-loop steps, for the progress bar
    figure_specs: Callable[[], dict[str, FigureSpec]] = dict  # figure id -> how to draw it
    tables: Callable[[Path, Path], list[Path]] = _no_tables  # (results, out) -> files written
    claims: Callable[[], list[Claim]] = list  # its thesis claims, in thesis order
    sweep_points: Callable[[int | None], list[dict[str, Any]]] | None = None  # spec's sweep
    sweep_figure: str | None = None  # figure drawn from the rows of that sweep
    prepare: Callable[[dict[str, Any]], dict[str, Any]] | None = None  # after resolve
    benchmark: Callable[[dict[str, Any], Path | None], str] | None = None  # 'empc bench'
    export_data: Callable[[dict[str, Any], Path], Path] | None = None  # 'empc data export'
    captions: Callable[[], dict[str, str]] = dict  # figure id -> caption made from its cases
    # (results, figure id) -> a sentence the caption adds, measured on that folder's runs
    caption_note: Callable[[Path, str], str] | None = None
    # 'empc robustness': values derived from drawn ones, and why a drawn set is implausible
    derive: Callable[[dict[str, Any]], dict[str, Any]] | None = None
    invalid: Callable[[dict[str, Any]], str] | None = None
    # its runs compile numba kernels into their on-disk cache: 'empc warm' runs its figure cases
    numba_kernels: bool = False
    # 'empc warm': fills the study's other once-per-machine caches (AUV: its runs' compiled C)
    warm: Callable[[], None] | None = None


STUDIES_PACKAGE = "empc_cli.studies"
# An installed distribution adds a study by an entry point of this group whose value is its
# study package, e.g. in its pyproject.toml: [project.entry-points."empc.studies"]
# mystudy = "my_package.mystudy" (docs/architecture.md, "Adding an experiment").
PLUGIN_GROUP = "empc.studies"


def _plugin_studies() -> list[ModuleType]:
    """The study packages of the installed distributions' ``empc.studies`` entry points; one
    that fails to import is left out with a note naming it (the built-in studies still work)."""
    from importlib.metadata import entry_points

    found = []
    for point in entry_points(group=PLUGIN_GROUP):
        try:
            module = point.load()
            for attribute in ("NAME", "TITLE", "ORDER", "experiment"):
                if not hasattr(module, attribute):
                    raise AttributeError(f"the study package declares no {attribute}")
        except Exception as exc:  # a broken plug-in must not break every command
            note(f"study plug-in {point.name!r} ({point.value}) not loaded: {exc}")
            continue
        found.append(module)
    return found


class _Registry(Mapping[str, Experiment]):
    """The studies by name, in thesis order. A study is a package under ``empc_cli/studies/``
    found by its folder (the library imports no study by name) whose ``__init__`` declares
    ``NAME``, ``TITLE``, ``ORDER`` (thesis section, for the order) and ``experiment()``;
    ``register`` adds one from elsewhere (a test, a script); an installed distribution adds
    one through the entry-point group :data:`PLUGIN_GROUP`. A study's ``experiment()``
    (its run, metrics and figure modules) is imported on first use, so ``empc --help`` or
    ``empc version`` import no solver (start-up, docs/performance.md)."""

    def __init__(self) -> None:
        self._modules: dict[str, ModuleType] | None = None
        self._plugins_found = False
        self._loaded: dict[str, Experiment] = {}

    def _built_in(self) -> dict[str, ModuleType]:
        """The studies by name: the packages under ``empc_cli/studies/`` and the registered
        ones (the installed plug-ins once :meth:`_found` added them)."""
        if self._modules is None:
            spec = importlib.util.find_spec(STUDIES_PACKAGE)
            folders = spec.submodule_search_locations if spec else []
            found = [
                importlib.import_module(f"{STUDIES_PACKAGE}.{m.name}")
                for m in pkgutil.iter_modules(folders)
                if m.ispkg
            ]
            self._modules = {}
            for module in sorted(found, key=_order):
                self.register(module)
        return self._modules

    def _found(self) -> dict[str, ModuleType]:
        """Every study: :meth:`_built_in` and the installed plug-ins (their entry points are
        read on the first call: ~10 ms, only when a name is not a built-in one or all are
        listed)."""
        modules = self._built_in()
        if not self._plugins_found:
            self._plugins_found = True
            for module in sorted(_plugin_studies(), key=_order):
                if module.NAME in modules:
                    note(f"study plug-in {module.__name__} not loaded: {module.NAME!r} exists")
                    continue
                self.register(module)
        return modules

    def _module(self, name: str) -> ModuleType:
        """The study package ``name`` (KeyError if none), the plug-ins read only if needed."""
        modules = self._built_in()
        return modules[name] if name in modules else self._found()[name]

    def register(self, module: ModuleType) -> None:
        """Add a study package (``NAME``, ``TITLE``, ``ORDER``, ``experiment()``)."""
        modules = self._built_in()
        modules[module.NAME] = module
        self._loaded.pop(module.NAME, None)
        if getattr(module, "SPEC", None) is not None:  # a spec outside experiments/
            SPEC_FILES[module.NAME] = Path(module.SPEC)

    def unregister(self, name: str) -> None:
        self._found().pop(name, None)
        SPEC_FILES.pop(name, None)
        self._loaded.pop(name, None)

    def study(self, name: str) -> ModuleType:
        """The study's declaration module (light: no run module imported)."""
        return self._module(name)

    def __getitem__(self, name: str) -> Experiment:
        if name not in self._loaded:
            self._loaded[name] = self._module(name).experiment()
        return self._loaded[name]

    def __contains__(self, name: object) -> bool:  # without importing the study's run
        return name in self._built_in() or name in self._found()

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._found()))

    def __len__(self) -> int:
        return len(self._found())


def _order(module: ModuleType) -> tuple[int, ...]:
    return tuple(int(part) for part in str(module.ORDER).split("."))


EXPERIMENTS = _Registry()


def claims(experiments: list[str] | None = None) -> list[Claim]:
    """Every claim of every study (of ``experiments`` only, when given), in thesis order
    (what ``empc check`` evaluates)."""
    wanted = None if experiments is None else {experiment(n).name for n in experiments}
    names = [n for n in EXPERIMENTS if wanted is None or n in wanted]
    return [claim for name in names for claim in EXPERIMENTS[name].claims()]


def compile_notice(name: str) -> None:
    """Before the first run of a study with numba kernels in this process: one line on
    stderr when its kernels are not compiled yet (``core/compiled.py``)."""
    if experiment(name).numba_kernels:
        from empc_cli.core.compiled import say_compiling

        say_compiling(name, Path(EXPERIMENTS.study(name).__file__).parent)


def experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise EmpcError(f"unknown experiment {name!r} (choose from {', '.join(EXPERIMENTS)})")
    return EXPERIMENTS[name]


def resolve_config(
    name: str, overrides: dict[str, Any], spec_file: Path | None = None
) -> dict[str, Any]:
    """Spec of experiment ``name`` with CLI ``overrides`` applied, validated against the
    experiment's schema (:mod:`empc_cli.core.schema`) before any run starts.

    A ``[sweep]`` table describes a sweep over runs and a ``[priors]`` table plausible ranges
    of chosen values: neither is a run parameter, both are left out of the config (and its
    hash); the priors' keys and ranges are validated.
    """
    path = spec_file or spec_path(name)
    # the key holds the spec text's digest: an edited spec is parsed and validated again
    digest: bytes | None = hashlib.sha256(read_bytes(path, "spec", SPEC_MAX)).digest()
    key = None if digest is None else (name, str(path), digest, repr(list(overrides.items())))
    if key is not None and key in _RESOLVED:
        return pickle.loads(_RESOLVED[key])
    seed = overrides.get("run.seed")
    if seed is not None:
        # A seed run: the config of the same overrides without the seed (resolved and
        # validated once, then from the cache) with run.seed set. No relation of the schema
        # reads run.seed, so validating the whole config again per seed (~2 ms, 1,300 claim
        # runs per build) would check nothing the seed's own check does not.
        validate_overrides(name, overrides)
        rest = {k: v for k, v in overrides.items() if k != "run.seed"}
        config = resolve_config(name, rest, spec_file)
        if isinstance(config.get("run"), dict) and "seed" in config["run"]:
            config["run"]["seed"] = seed
            return config
    spec = _parsed_spec(name, path, digest)
    validate_overrides(name, overrides)
    config = resolve(spec, overrides)
    validate_config(name, config, f"spec {path}")
    if key is not None:
        if len(_RESOLVED) >= _RESOLVED_MAX:
            _RESOLVED.clear()
        _RESOLVED[key] = pickle.dumps(config)
    return config


# Resolved configs of this process by (experiment, spec file, sha256 of the spec text,
# overrides), and the parsed specs by that digest (a key holds 32 bytes, not the ~11 kB
# text): parsing and validating the TOML spec took ~5 ms per call, and `empc all --seeds 50`
# resolves ~4,600 claim runs (1,300 distinct) and ~1,000 sweep points several times
# (claim_jobs alone took 82 s under load before; docs/performance.md). Stored pickled: each
# caller gets its own copy (pickle.loads is far faster than copy.deepcopy here).
_RESOLVED: dict[tuple[str, str, bytes, str], bytes] = {}
_RESOLVED_MAX = 20_000
_SPECS: dict[tuple[str, str, bytes], bytes] = {}


def _parsed_spec(name: str, path: Path, digest: bytes | None) -> dict[str, Any]:
    """The spec at ``path`` without its [sweep] and [priors] tables (the priors validated)."""
    key = None if digest is None else (name, str(path), digest)
    if key is not None and key in _SPECS:
        return pickle.loads(_SPECS[key])
    spec = load_spec(path)
    spec.pop("sweep", None)
    validate_priors(name, spec.pop("priors", {}), f"spec {path}")
    if key is not None:
        _SPECS[key] = pickle.dumps(spec)
    return spec


# Set while a run is made for its metrics alone (a sweep row: its trace is not kept).
_METRICS_ONLY: ContextVar[bool] = ContextVar("empc_metrics_only", default=False)


@contextmanager
def metrics_only() -> Iterator[None]:
    """Runs started inside are made for their metrics alone (``core.sweep.metric_row``): a
    study's run may then leave out per-step diagnostics that none of its metrics reads (the
    AUV's cond(H) after the transient); its metrics stay the same numbers."""
    token = _METRICS_ONLY.set(True)
    try:
        yield
    finally:
        _METRICS_ONLY.reset(token)


def for_metrics_only() -> bool:
    """Inside :func:`metrics_only`: the run's trace will not be kept, only its metrics."""
    return _METRICS_ONLY.get()


def trace_path(results: Path, name: str, case: str, seed: int | None = None) -> Path:
    """``results/traces/<experiment>/<case>.h5``; seed sweeps go to ``.../seeds/``."""
    safe_name(case, "case name")
    folder = results / "traces" / name
    if seed is None:
        return folder / f"{case}.h5"
    return folder / "seeds" / f"{case}-seed{seed}.h5"


@dataclass(frozen=True)
class Outcome:
    path: Path
    skipped: bool
    seconds: float


class Job(NamedTuple):
    """One run to make: experiment name, resolved config, trace path."""

    experiment: str
    config: dict[str, Any]
    path: Path


def trace_is_current(out: Path, config: dict[str, Any]) -> bool:
    """A trace exists at ``out`` with the config hash of ``config`` (the run can be skipped)."""
    from empc_cli.core.trace import stored_config_sha256

    return out.exists() and stored_config_sha256(out) == config_sha256(config)


@contextmanager
def progress_bar(quiet: bool) -> Iterator[Progress | None]:
    """One rich progress display for a command; ``None`` when quiet."""
    if quiet:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (  # a description is a name (a trace's, a sweep's), never markup
        TextColumn("{task.description}", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, transient=False) as bar:
        yield bar


def execute(
    exp: Experiment,
    config: dict[str, Any],
    out: Path,
    progress: Progress | None = None,
    force: bool = False,
    sync: bool = True,
) -> Outcome:
    """Run one case and write its trace, unless a trace with the same config hash exists.
    ``sync`` False: the trace is not fsynced (the engine syncs once after its batch)."""
    from empc_cli.core.trace import stored_config_sha256, write_trace

    if not force and trace_is_current(out, config):
        return Outcome(out, True, 0.0)
    probe_writable(out)  # a read-only or blocked location fails now, not after the run
    if out.is_file() and stored_config_sha256(out) is None:
        note(f"{out} is not a readable trace (corrupt or foreign): rerun to replace it")
    hooks: list[StepHook] = []
    task = None
    if progress is not None:
        task = progress.add_task(f"{exp.name} {out.stem}", total=exp.steps_of(config))
        hooks.append(lambda k, rec: progress.update(task, completed=k + 1))
    start = time.perf_counter()
    trace = exp.run(config, hooks)
    write_trace(out, trace, sync=sync)
    return Outcome(out, False, time.perf_counter() - start)


def case_jobs(
    exp: Experiment, cases: tuple[str, ...], results: Path, seeds: int | None = None
) -> list[dict[str, Job]]:
    """Runs of ``cases``: the figure runs (one dict), or one dict per seed 0..seeds-1.

    Each case is resolved and validated once; a seed's config is that one with ``run.seed``
    set (the seed checked as an override: no other value depends on it), the same config as
    ``resolve_config(name, {**case, "run.seed": seed})`` for a fraction of its cost (50
    seeds of every claim: ~4,600 configs)."""
    resolved = {case: resolve_config(exp.name, dict(exp.cases[case])) for case in cases}
    if seeds is None:
        return [
            {
                case: Job(exp.name, resolved[case], trace_path(results, exp.name, case))
                for case in cases
            }
        ]
    return [
        {
            case: Job(
                exp.name,
                seeded(exp.name, resolved[case], seed),
                trace_path(results, exp.name, case, seed),
            )
            for case in cases
        }
        for seed in range(seeds)
    ]


def seeded(name: str, config: dict[str, Any], seed: int) -> dict[str, Any]:
    """A copy of the resolved ``config`` of experiment ``name`` run with ``seed``."""
    validate_overrides(name, {"run.seed": seed})
    return resolve(config, {"run.seed": seed})


def seed_traces(results: Path, name: str, cases: tuple[str, ...]) -> list[dict[str, Trace]]:
    """The claims' seed runs of ``cases``: seeds 0, 1, ... as long as every case's seed trace
    exists with the current config (``empc check`` / ``empc all`` write them)."""
    from empc_cli.core.trace import read_trace

    exp, batches = EXPERIMENTS[name], []
    resolved = {case: resolve_config(name, dict(exp.cases[case])) for case in cases}
    for seed in itertools.count():
        paths = {}
        for case in cases:
            config = seeded(name, resolved[case], seed)
            path = trace_path(results, name, case, seed)
            if not trace_is_current(path, config):
                return batches
            paths[case] = path
        batches.append({case: read_trace(path) for case, path in paths.items()})
    return batches

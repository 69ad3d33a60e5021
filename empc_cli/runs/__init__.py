"""Run wiring: experiment registry, spec resolution, resumable execution with progress.

Each experiment family registers its run function, its figure cases (CLI overrides that
make the case) and the figures each case feeds. Execution skips a run whose trace already
exists with the same config hash, so an interrupted ``empc run all`` resumes.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from empc_cli.config import config_sha256, load_spec, resolve, spec_path
from empc_cli.core.files import probe_writable
from empc_cli.errors import EmpcError, note
from empc_cli.schema import validate_config, validate_overrides, validate_priors

if TYPE_CHECKING:
    from rich.progress import Progress

    from empc_cli.core.loop import StepHook
    from empc_cli.core.trace import Trace

RESULTS_DIR = Path("results")


@dataclass(frozen=True)
class Experiment:
    """One experiment family: how to run it and which cases the figures need."""

    name: str
    title: str
    run: Callable[[dict[str, Any], list[StepHook] | None], Trace]
    case_of: Callable[[dict[str, Any]], str]  # case name of a resolved config
    cases: dict[str, dict[str, Any]]  # figure case -> overrides
    figures: dict[str, tuple[str, ...]]  # figure case -> figure ids it feeds
    steps_of: Callable[[dict[str, Any]], int]  # closed-loop steps, for the progress bar


def _receding() -> Experiment:
    from empc_cli.runs import receding

    return Experiment(
        name="receding",
        title="Receding-horizon principle on a two-lag plant, condensed-QP MPC (Figure 2.1)",
        run=receding.run,
        case_of=lambda c: "horizon",
        cases={"horizon": {}},
        figures={"horizon": ("fig2_01",)},
        steps_of=lambda c: int(c["run"]["steps"]),
    )


def _unobservable() -> Experiment:
    from empc_cli.runs import unobservable

    return Experiment(
        name="unobservable",
        title="Weakly unobservable system, EKF vs UKF vs PF in an NMPC loop (section 5.4)",
        run=unobservable.run,
        case_of=lambda c: c["estimator"]["filter"],
        cases={f: {"estimator.filter": f} for f in unobservable.FILTERS},
        figures={"ekf": ("fig5_06",), "ukf": ("fig5_07",)},
        steps_of=lambda c: int(c["run"]["steps"]),
    )


def _auv() -> Experiment:
    from empc_cli.runs import auv

    return Experiment(
        name="auv",
        title="AUV bottom following, MPC C1-C6 with state-dependent input weight (chapter 3)",
        run=auv.run,
        case_of=auv.case_of,
        cases={**auv.thesis_cases(), **auv.nmpc_cases()},
        figures=auv.FIGURES,
        steps_of=auv.steps_of,
    )


def _pe_mpc() -> Experiment:
    from empc_cli.runs import pe_mpc

    return Experiment(
        name="pe-mpc",
        title="Persistently exciting MPC with RLS adaptation, FIR and state space (chapter 4)",
        run=pe_mpc.run,
        case_of=pe_mpc.case_name,
        cases=pe_mpc.CASES,
        figures=pe_mpc.FIGURES,
        steps_of=pe_mpc.steps_of,
    )


def _pbr() -> Experiment:
    from empc_cli.runs import pbr

    return Experiment(
        name="pbr",
        title="Photobioreactor biomass, EKF vs UKF (+ mu_max) vs particle filter (section 5.3)",
        run=pbr.run,
        case_of=pbr.case_of,
        cases=pbr.CASES,
        figures=pbr.FIGURES,
        steps_of=pbr.steps_of,
    )


class _Registry(Mapping[str, Experiment]):
    """The experiment families by name; a family's run module is imported on first use, so
    ``empc --help`` or ``empc version`` import none of them (start-up, docs/performance.md)."""

    _builders: dict[str, Callable[[], Experiment]] = {
        "receding": _receding,
        "unobservable": _unobservable,
        "auv": _auv,
        "pe-mpc": _pe_mpc,
        "pbr": _pbr,
    }

    def __init__(self) -> None:
        self._loaded: dict[str, Experiment] = {}

    def __getitem__(self, name: str) -> Experiment:
        if name not in self._loaded:
            self._loaded[name] = self._builders[name]()
        return self._loaded[name]

    def __contains__(self, name: object) -> bool:  # without importing the family
        return name in self._builders

    def __iter__(self) -> Iterator[str]:
        return iter(self._builders)

    def __len__(self) -> int:
        return len(self._builders)


EXPERIMENTS: Mapping[str, Experiment] = _Registry()


def experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise EmpcError(f"unknown experiment {name!r} (choose from {', '.join(EXPERIMENTS)})")
    return EXPERIMENTS[name]


def resolve_config(
    name: str, overrides: dict[str, Any], spec_file: Path | None = None
) -> dict[str, Any]:
    """Spec of experiment ``name`` with CLI ``overrides`` applied, validated against the
    experiment's schema (:mod:`empc_cli.schema`) before any run starts.

    A ``[sweep]`` table describes a sweep over runs and a ``[priors]`` table plausible ranges
    of chosen values: neither is a run parameter, both are left out of the config (and its
    hash); the priors' keys and ranges are validated.
    """
    path = spec_file or spec_path(name)
    try:  # the key holds the spec's text: an edited spec is parsed and validated again
        text = path.read_bytes()
    except OSError:  # load_spec says why
        text = None
    key = None if text is None else (name, str(path), text, repr(list(overrides.items())))
    if key is not None and key in _RESOLVED:
        return pickle.loads(_RESOLVED[key])
    spec = _parsed_spec(name, path, text)
    validate_overrides(name, overrides)
    config = resolve(spec, overrides)
    validate_config(name, config, f"spec {path}")
    if key is not None:
        if len(_RESOLVED) >= _RESOLVED_MAX:
            _RESOLVED.clear()
        _RESOLVED[key] = pickle.dumps(config)
    return config


# Resolved configs of this process by (experiment, spec file, spec text, overrides), and the
# parsed specs by text: parsing and validating the TOML spec took ~5 ms per call, and `empc
# all --seeds 50` resolves ~4,600 claim runs (1,300 distinct) and ~1,000 sweep points several
# times (claim_jobs alone took 82 s under load before; docs/performance.md). Stored pickled:
# each caller gets its own copy (pickle.loads is far faster than copy.deepcopy here).
_RESOLVED: dict[tuple[str, str, bytes, str], bytes] = {}
_RESOLVED_MAX = 20_000
_SPECS: dict[tuple[str, str, bytes], bytes] = {}


def _parsed_spec(name: str, path: Path, text: bytes | None) -> dict[str, Any]:
    """The spec at ``path`` without its [sweep] and [priors] tables (the priors validated)."""
    key = None if text is None else (name, str(path), text)
    if key is not None and key in _SPECS:
        return pickle.loads(_SPECS[key])
    spec = load_spec(path)
    spec.pop("sweep", None)
    validate_priors(name, spec.pop("priors", {}), f"spec {path}")
    if key is not None:
        _SPECS[key] = pickle.dumps(spec)
    return spec


def trace_path(results: Path, name: str, case: str, seed: int | None = None) -> Path:
    """``results/traces/<experiment>/<case>.h5``; seed sweeps go to ``.../seeds/``."""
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

    columns = (
        TextColumn("{task.description}"),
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
) -> Outcome:
    """Run one case and write its trace, unless a trace with the same config hash exists."""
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
    write_trace(out, trace)
    return Outcome(out, False, time.perf_counter() - start)


def case_jobs(
    exp: Experiment, cases: tuple[str, ...], results: Path, seeds: int | None = None
) -> list[dict[str, Job]]:
    """Runs of ``cases``: the figure runs (one dict), or one dict per seed 0..seeds-1."""
    seed_list: list[int | None] = [None] if seeds is None else list(range(seeds))
    batches = []
    for seed in seed_list:
        jobs = {}
        for case in cases:
            overrides = dict(exp.cases[case])
            if seed is not None:
                overrides["run.seed"] = seed
            config = resolve_config(exp.name, overrides)
            jobs[case] = Job(exp.name, config, trace_path(results, exp.name, case, seed))
        batches.append(jobs)
    return batches

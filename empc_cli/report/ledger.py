"""The claim ledger (``<results>/claims.json``) and the metric baseline (regression check).

The ledger is one record per claim as ``empc check`` evaluated it. The baseline
(``results/baseline/metrics.json``, committed, written by ``empc baseline``) holds, for every
registered run (each experiment's figure and claim cases), its config hash and every scalar
metric of its trace. ``empc check --baseline`` reruns the current code's traces where needed
and reports every difference:

- a config hash that changed (a spec value or a default was edited);
- a numeric metric differing by more than ``RELATIVE_TOL`` of the baseline value plus
  ``ABSOLUTE_TOL`` (the runs are deterministic: same spec + seed + code = same numbers, so
  the tolerance only absorbs floating-point noise); booleans, integers and strings must be
  equal; NaN equals NaN;
- a metric or run that disappeared.

Wall-clock metrics (names ending in ``solve_time_s`` or ``step_time_s``) are neither stored
nor compared: they depend on the machine.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.progress import Progress

from empc_cli import __version__
from empc_cli.claims import ClaimResult, evaluate
from empc_cli.core.config import BASELINE_FILE, CLAIMS_FILE  # noqa: F401 (their home is config)
from empc_cli.core.engine import Engine, run_jobs
from empc_cli.core.machine import machine
from empc_cli.core.runner import EXPERIMENTS, Job, case_jobs, experiment
from empc_cli.core.trace import Trace, read_trace
from empc_cli.errors import EmpcError

BASELINE_SCHEMA = "empc-baseline/1"
RELATIVE_TOL = 1e-6
ABSOLUTE_TOL = 1e-9
WALLCLOCK_SUFFIXES = ("solve_time_s", "step_time_s")
TOLERANCE_TEXT = (
    f"|current - baseline| <= {RELATIVE_TOL:g} |baseline| + {ABSOLUTE_TOL:g} for numbers; "
    "equal for booleans, integers and strings; wall-clock metrics (*solve_time_s, "
    "*step_time_s) not stored, not compared"
)
_FIGURES = re.compile(r"^(fig|table)(S?\d+)_(\d+)((?:[-,]\d+)*)$")


def figure_ids(text: str) -> list[str]:
    """Ids in a claim's figure field: ``fig3_03``, ``fig3_02-05``, ``fig3_15,19``, ``table5_3``,
    ``figS5_2``: thesis figures have two-digit numbers (the registered ``fig3_02``), tables and
    supplementary figures one (``table5_3``, ``figS5_2``). Groups of different kinds are
    joined by ``;``: ``table5_3;fig5_04`` (a table's claim that a figure shows too)."""
    if ";" in text:
        return [i for part in text.split(";") for i in figure_ids(part)]
    match = _FIGURES.match(text.strip())
    if not match:
        raise EmpcError(f"malformed claim figure {text!r} (want e.g. fig3_02, fig3_02-05)")
    kind, chapter, first, rest = match.groups()
    numbers = [int(first)]
    for sep, num in re.findall(r"([-,])(\d+)", rest):
        numbers += range(numbers[-1] + 1, int(num) + 1) if sep == "-" else [int(num)]
    width = 2 if kind == "fig" and not chapter.startswith("S") else 1
    return [f"{kind}{chapter}_{n:0{width}d}" for n in numbers]


def claim_jobs(
    results: Path, seeds: int, experiments: list[str] | None = None
) -> list[list[dict[str, Job]]]:
    """The runs of every registered claim (of ``experiments`` only, when given): per claim,
    one {case: job} per seed (one when unseeded), traces under ``results``."""
    from empc_cli.core import runner

    CLAIMS = runner.claims(experiments)
    return [
        case_jobs(experiment(c.experiment), c.cases, results, seeds if c.seeded else None)
        for c in CLAIMS
    ]


def flat_jobs(per_claim: list[list[dict[str, Job]]]) -> list[Job]:
    return [job for batches in per_claim for batch in batches for job in batch.values()]


def evaluate_claims(
    results: Path,
    seeds: int,
    engine: Engine,
    progress: Progress | None,
    experiments: list[str] | None = None,
    extra: Sequence[Job] = (),
    label: str = "claim runs",
    per_claim: list[list[dict[str, Job]]] | None = None,
) -> list[ClaimResult]:
    """Every registered claim (of ``experiments`` only, when given) on the traces under
    ``results``; missing runs run on ``engine`` (with the ``extra`` jobs, in one stream, one
    progress bar ``label``). Each claim is evaluated as soon as its last trace is in, in
    this process while the engine runs the others (no serial tail of claims after the
    runs); the claims whose traces were all kept, with the first arrival (or at once).
    ``per_claim``: :func:`claim_jobs` of the same arguments, if the caller has it."""
    from empc_cli.core import runner
    from empc_cli.core.engine import job_tasks

    CLAIMS = runner.claims(experiments)
    if per_claim is None:
        per_claim = claim_jobs(results, seeds, experiments)
    cache: dict[Path, Trace] = {}  # each trace is read once, however many claims use it

    def load(path: Path) -> Trace:
        if path not in cache:
            cache[path] = read_trace(path, lazy=True)  # per-step data read if used
        return cache[path]

    rows: list[ClaimResult | None] = [None] * len(CLAIMS)
    missing: dict[int, set[Path]] = {}  # per claim, its traces not in yet

    def evaluate_now(i: int) -> None:
        batches = per_claim[i]
        rows[i] = evaluate(
            CLAIMS[i], [{case: load(j.path) for case, j in b.items()} for b in batches]
        )

    def arrived(paths: list[Path]) -> None:
        for i, left in list(missing.items()):
            left.difference_update(paths)
            if not left:
                del missing[i]
                evaluate_now(i)

    outcomes, tasks = job_tasks([*flat_jobs(per_claim), *extra], progress, label, arrived=arrived)
    for i, batches in enumerate(per_claim):
        missing[i] = {j.path for b in batches for j in b.values()} - set(outcomes)
    arrived([])  # the claims whose traces are all in
    engine.run(tasks)
    for i in sorted(missing):  # none expected (a failed run raises in engine.run): never
        evaluate_now(i)  # a claim left out; a trace that is missing raises here
    return [row for row in rows if row is not None]


def _number(value: float) -> float | None:
    return value if math.isfinite(value) else None  # JSON has no NaN / inf


def claim_record(result: ClaimResult) -> dict[str, Any]:
    """One ledger entry (JSON-ready)."""
    c = result.claim
    return {
        "id": c.id,
        "figure": c.figure,
        "figures": figure_ids(c.figure),
        "statement": c.statement,
        "statistic": c.statistic,
        "threshold": c.threshold,
        "min_fraction": c.min_fraction if c.seeded else None,
        "value": _number(result.value),
        "fraction": result.fraction,
        "fraction_ci95": None if result.interval is None else list(result.interval),
        "seeds": result.seeds if c.seeded else None,
        "seed_values": [_number(v) for v in result.values] if c.seeded else None,
        "pass": result.passed,
        "expected": c.expected,
        "hypothesis": c.hypothesis,
        "verdict": result.verdict,
        "measured": result.measured,
        "here": result.here,
        "experiment": c.experiment,
        "cases": list(c.cases),
    }


def write_claims(rows: list[ClaimResult], path: Path) -> Path:
    """Write the ledger as JSON (a list of :func:`claim_record` entries, each with the
    claim's ``robustness`` (label, share, ci95, sets) when ``empc robustness`` has rows
    under the ledger's folder, else null, and its ``readings`` (:func:`claim_readings`))."""
    from empc_cli.core.robustness import robustness_labels

    robust = robustness_labels(path.parent)  # label and share over parameter sets, if run
    readings = claim_readings(path.parent)  # the readings under which it holds, if tabled
    records = [
        claim_record(r)
        | {"robustness": robust.get(r.claim.id), "readings": readings.get(r.claim.id)}
        for r in rows
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records, indent=1) + "\n")
    return path


def claim_readings(results: Path) -> dict[str, str]:
    """{claim id: the readings of the thesis's equations under which it holds} from the
    ``tables/*.readings.json`` a study writes beside its readings table (chapter 3:
    tableS3_6); empty when there is none."""
    labels: dict[str, str] = {}
    for path in sorted((results / "tables").glob("*.readings.json")):
        try:
            labels |= json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise EmpcError(f"readings file {path} is not JSON: {exc}") from None
    return labels


def read_claims(path: Path) -> list[dict[str, Any]]:
    """The ledger at ``path``; an empty list when there is none, an error when malformed."""
    if not path.is_file():
        return []
    try:
        records = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise EmpcError(f"claim ledger {path} is not JSON: {exc}") from None
    if not isinstance(records, list) or not all(
        isinstance(r, dict) and {"id", "figures", "verdict"} <= set(r) for r in records
    ):
        raise EmpcError(f"claim ledger {path} is not a list of claim records")
    return records


def registered_runs() -> list[tuple[str, str]]:
    """(experiment, case) of every registered run, in registry order."""
    return [(exp.name, case) for exp in EXPERIMENTS.values() for case in exp.cases]


def baseline_jobs(results: Path) -> dict[str, Job]:
    """The job of every registered run by ``experiment/case``, traces under ``results``."""
    return {
        f"{name}/{case}": case_jobs(EXPERIMENTS[name], (case,), results)[0][case]
        for name, case in registered_runs()
    }


def current_metrics(
    results: Path, engine: Engine, progress: Progress | None
) -> dict[str, dict[str, Any]]:
    """Config hash and metrics (not wall-clock) of every registered run; missing ones run."""
    jobs = baseline_jobs(results)
    run_jobs(list(jobs.values()), engine, progress, "baseline runs")
    runs: dict[str, dict[str, Any]] = {}
    for run, job in jobs.items():
        trace = read_trace(job.path)
        runs[run] = {
            "config_sha256": trace.config_sha256,
            "seed": trace.seed,
            "metrics": {
                k: _json_scalar(v)
                for k, v in sorted(trace.metrics.items())
                if not k.endswith(WALLCLOCK_SUFFIXES)
            },
        }
    return runs


def _json_scalar(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # "nan", "inf": JSON has no such numbers
    return value


def write_baseline(results: Path, path: Path, engine: Engine, progress: Progress | None) -> Path:
    """Write the baseline of the current code's runs under ``results`` to ``path``."""
    doc = {
        "schema": BASELINE_SCHEMA,
        "written_by": "empc baseline",
        "empc_version": __version__,
        "tolerance": TOLERANCE_TEXT,
        "platform": machine(),
        "runs": current_metrics(results, engine, progress),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return path


def read_baseline(path: Path) -> dict[str, dict[str, Any]]:
    """The runs of a baseline file; a one-line error when missing or malformed."""
    return _baseline_doc(path)["runs"]


def baseline_platform(path: Path) -> dict[str, Any] | None:
    """The platform a baseline was written on (None for one written before it was kept)."""
    return _baseline_doc(path).get("platform")


def _baseline_doc(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise EmpcError(f"cannot read baseline {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise EmpcError(f"baseline {path} is not JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("schema") != BASELINE_SCHEMA:
        raise EmpcError(f"baseline {path}: not an {BASELINE_SCHEMA} file")
    return doc


@dataclass(frozen=True)
class Drift:
    """One difference between the baseline and the current runs."""

    run: str
    item: str  # "config_sha256", a metric name, or "run"
    baseline: Any
    current: Any
    failing: bool  # False: reported only (a new run or metric, not in the baseline)

    def __str__(self) -> str:
        kind = "DRIFT" if self.failing else "note"
        return f"{kind:<5} {self.run}: {self.item} baseline {self.baseline!r} -> {self.current!r}"


def _equal(old: Any, new: Any) -> bool:
    if type(old) is float and type(new) in (float, int):
        return abs(new - old) <= RELATIVE_TOL * abs(old) + ABSOLUTE_TOL
    return type(old) is type(new) and old == new


def compare(baseline: dict[str, dict[str, Any]], current: dict[str, dict[str, Any]]) -> list[Drift]:
    """Every difference between two run tables (see the module docstring for the rules)."""
    drifts: list[Drift] = []
    for run in sorted(set(baseline) | set(current)):
        old, new = baseline.get(run), current.get(run)
        if old is None or new is None:
            state = ("present" if old else "absent", "present" if new else "absent")
            drifts.append(Drift(run, "run", *state, failing=new is None))
            continue
        if old["config_sha256"] != new["config_sha256"]:
            hashes = old["config_sha256"][:12], new["config_sha256"][:12]
            drifts.append(Drift(run, "config_sha256", *hashes, failing=True))
        for name in sorted(set(old["metrics"]) | set(new["metrics"])):
            a, b = old["metrics"].get(name), new["metrics"].get(name)
            if name not in new["metrics"] or name not in old["metrics"]:
                drifts.append(Drift(run, name, a, b, name not in new["metrics"]))
            elif not _equal(a, b):
                drifts.append(Drift(run, name, a, b, True))
    return drifts

"""Robustness of the claims over the values the thesis does not give (``empc robustness``).

Every chosen value of a spec (``# provenance: ... chosen``) that could plausibly be
otherwise has a prior in the spec's ``[priors]`` table: a ``[low, high]`` range (uniform;
an integer default gives integer draws) or a list of options (one drawn uniformly). Keys are
dotted spec keys, with ``[i]`` indices into list values (``plant.damping_matrix[2][1]``).
Values the thesis gives stay fixed.

The command draws parameter sets from the priors with a scrambled Halton sequence
(``scipy.stats.qmc``, seeded by ``DESIGN_SEED``; not Sobol: the first binary digit of
every Sobol coordinate is the same function of the point index, so an outcome that flips
at the median of one parameter flips at the median of every parameter, and the rank
correlation cannot tell which decides it; test_robustness plants such a dependence),
recomputes the values derived from the drawn
ones (:func:`derive`), rejects the sets that break a validity rule of the experiment
(:func:`invalid`), and takes the first ``N`` accepted sets in sequence order, so a larger
``N`` keeps the sets of a smaller one. Each accepted set runs on seeds 0..K-1: one task
per (set, seed) runs every case the experiment's claims read and evaluates each claim's
predicate on those traces, giving one row of a metrics-only table
(``<results>/robustness/<experiment>.h5``, resumable like ``empc sweep --metrics-only``).

Per claim (:func:`summarise`), a set supports the thesis's statement when the claim passes
on it by the claim's own rule (a seeded claim: its share of seeds reaches ``min_fraction``;
an unseeded one: its predicate holds on seed 0). For a FINDING (``expected = False``) the
thesis's statement is the predicate too, so the share is always "sets on which the thesis
is right". The share gets a Wilson 95 % interval and a label (``LABELS``), and the
parameters with the largest Spearman rank correlation between their value and the
claim's per-set outcome (share of seeds holding) are named as the ones that decide it.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import re
import signal
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from empc_cli.claims import Claim, wilson
from empc_cli.core.config import config_sha256, load_priors, resolve
from empc_cli.core.engine import Engine, run_cost
from empc_cli.core.files import atomic_write
from empc_cli.core.runner import Job, experiment, resolve_config
from empc_cli.core.schema import validate_config
from empc_cli.core.sweep import (
    ERROR_CHARS,
    MAX_CHUNK_ROWS,
    _TableWriter,
    read_table,
    run_metrics_sweep,
)
from empc_cli.errors import EmpcError

DESIGN_SEED = 20101  # seed of the scrambled Halton sequence (fixed: same sets on every machine)
MAX_DRAWS_PER_SET = 16  # give up when fewer than 1 in 16 draws is valid
HOLDS_ROBUSTLY, STRUCTURAL = 0.9, 0.1  # label thresholds on the share of sets
LABELS = ("holds robustly", "calibration-dependent", "structural finding")
TOP_PARAMETERS = 2  # parameters named per claim
# Experiments with priors, and the cases their robustness runs make. Left out: C7 from 20 m
# (AUV), whose only claim is a machine-dependent timing (C7 vs C4); C7 from 50 and 100 m
# decides the section-3.5 finding (auv-c4-most-of-nlp-benefit) and runs. The PBR particle
# filters run: three FINDINGs compare them (the PF-vs-UKF timing claim stays outside).
ROBUST_CASES: dict[str, tuple[str, ...]] = {
    "auv": (
        *(f"{c}-offset{o}" for c in ("C1", "C2", "C3", "C4", "C5", "C6") for o in (20, 50, 100)),
        "C7-offset50",
        "C7-offset100",
    ),
    "pbr": (
        "batch-ukf",
        "continuous-ekf",
        "continuous-ukf",
        "continuous-ukf-param",
        "continuous-pf",
        "continuous-pf-param",
    ),
    "pe-mpc": (
        "fir-regulation",
        "fir-setpoint",
        "fir-base",
        "fir-long-horizon",
        "fir-small-rho",
        "ss-full-state",
        "ss-kalman",
        "ss-full-state-arma",
        "ss-kalman-arma",
    ),
    "unobservable": ("ekf", "ukf", "pf"),
}
# Claims on the study's cases that it leaves out: a machine-dependent timing (rows run on
# shared cores, in parallel).
TIMING_CLAIMS = frozenset({"pbr-pf-costlier-than-ukf"})
TABLE_IDS = {
    "auv": "tableS3_3",
    "pe-mpc": "tableS4_1",
    "pbr": "tableS5_4",
    "unobservable": "tableS5_6",
}
FIGURE_IDS = {"auv": "figS3_3", "pe-mpc": "figS4_1", "pbr": "figS5_4", "unobservable": "figS5_5"}
THESIS_LIKE_IDS = {
    "auv": "tableS3_4",
    "pe-mpc": "tableS4_2",
    "pbr": "tableS5_5",
    "unobservable": "tableS5_7",
}
_KEY = re.compile(r"^([A-Za-z_][\w.\-]*?)((?:\[\d+\])*)$")


@dataclass(frozen=True)
class Prior:
    """One prior: a dotted key (with optional list indices) and a range or options."""

    key: str
    low: float | None = None
    high: float | None = None
    options: tuple[Any, ...] = ()

    def draw(self, unit: float, default: Any) -> Any:
        """The value at ``unit`` in [0, 1) of the prior, typed like the spec's ``default``."""
        if self.options:
            return self.options[min(int(unit * len(self.options)), len(self.options) - 1)]
        assert self.low is not None and self.high is not None
        value = self.low + unit * (self.high - self.low)
        if isinstance(default, int) and not isinstance(default, bool):
            return int(round(value))
        return float(value)

    def code(self, value: Any) -> float:
        """A number for rank correlation: the value, or the option's index."""
        return float(self.options.index(value)) if self.options else float(value)


def priors(name: str) -> list[Prior]:
    """The experiment's priors (``[priors]`` of its spec), checked against the spec."""
    table = load_priors(name)
    if not table:
        raise EmpcError(f"experiment {name!r} has no [priors] table in its spec")
    base = resolve_config(name, {})
    out = []
    for key, value in table.items():
        if not _KEY.match(key):
            raise EmpcError(f"malformed prior key {key!r} (want e.g. plant.mass_kg or a.b[1][2])")
        default = _get(base, key)
        if not isinstance(value, list) or not value:
            raise EmpcError(f"prior {key}: want [low, high] or a list of options")
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if len(value) == 2 and numeric:
            if not value[0] < value[1]:
                raise EmpcError(f"prior {key}: low must be below high, got {value}")
            if not value[0] <= default <= value[1]:
                raise EmpcError(f"prior {key}: range {value} leaves out the spec value {default}")
            out.append(Prior(key, float(value[0]), float(value[1])))
        else:
            if default not in value:
                raise EmpcError(f"prior {key}: options {value} leave out the spec value")
            out.append(Prior(key, options=tuple(value)))
    return out


def _path(key: str) -> tuple[str, list[int]]:
    match = _KEY.match(key)
    if match is None:
        raise EmpcError(f"malformed prior key {key!r}")
    return match.group(1), [int(i) for i in re.findall(r"\[(\d+)\]", match.group(2))]


def _get(config: Mapping[str, Any], key: str) -> Any:
    dotted, indices = _path(key)
    node: Any = config
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise EmpcError(f"prior {key}: the spec has no key {dotted}")
        node = node[part]
    for i in indices:
        if not isinstance(node, list) or i >= len(node):
            raise EmpcError(f"prior {key}: index {i} out of range")
        node = node[i]
    return node


def _set(config: dict[str, Any], key: str, value: Any) -> None:
    dotted, indices = _path(key)
    *parents, leaf = dotted.split(".")
    node: Any = config
    for part in parents:
        node = node[part]
    if not indices:
        node[leaf] = value
        return
    node = node[leaf]
    for i in indices[:-1]:
        node = node[i]
    node[indices[-1]] = value


def sample_config(name: str, point: Mapping[str, Any]) -> dict[str, Any]:
    """The resolved config of one robustness point (prior values and ``run.seed``), with the
    derived values recomputed (:func:`derive`)."""
    config = copy.deepcopy(resolve_config(name, {}))
    for key, value in point.items():
        _set(config, key, value)
    return derive(name, config)


# ---- derived values and validity rules (stated in docs/robustness.md) ----


def derive(name: str, config: dict[str, Any]) -> dict[str, Any]:
    """Values the spec derives from drawn ones, recomputed for the drawn set by the study
    (``Experiment.derive``: the AUV's propeller speed and EKF variances, the PE-MPC runs
    that are "as the base example"); unchanged for a study without such values."""
    rule = experiment(name).derive
    return rule(config) if rule is not None else config


def invalid(name: str, config: dict[str, Any]) -> str:
    """Why the set is not a plausible instance of the thesis's system ("" when it is), by
    the study's validity rule (``Experiment.invalid``: AUV stable trim, thrust balance and a
    non-minimum-phase zero; PBR no washout; PE-MPC set-points the input bound can follow)."""
    try:  # the schema's ranges and rules between parameters first, as for every run
        validate_config(name, config, "drawn set")
    except EmpcError as exc:
        return f"outside the parameter schema ({str(exc).split(': ', 1)[-1].split(' = ')[0]})"
    rule = experiment(name).invalid
    return rule(config) if rule is not None else ""


# ---- design ----


@dataclass(frozen=True)
class Design:
    """The accepted parameter sets of a robustness study and what was rejected."""

    name: str
    priors: list[Prior]
    sets: list[dict[str, Any]]  # accepted prior values, in sequence order
    drawn: int
    rejected: dict[str, int]  # reason -> count

    def points(self, seeds: int) -> list[dict[str, Any]]:
        return [{**s, "run.seed": k} for s in self.sets for k in range(seeds)]


@functools.lru_cache(maxsize=8)
def design(name: str, samples: int) -> Design:
    """The first ``samples`` valid sets of the scrambled Halton sequence over the priors."""
    from scipy.stats import qmc

    if samples < 1:
        raise EmpcError(f"--samples must be at least 1, got {samples}")
    plist = priors(name)
    base = resolve_config(name, {})
    sampler = qmc.Halton(len(plist), scramble=True, seed=DESIGN_SEED)
    sets: list[dict[str, Any]] = []
    rejected: dict[str, int] = {}
    drawn = 0
    while len(sets) < samples:
        if drawn >= MAX_DRAWS_PER_SET * samples:
            raise EmpcError(
                f"{name}: only {len(sets)} valid sets in {drawn} draws ({rejected}); "
                "the priors or the validity rules leave too little"
            )
        block = sampler.random(max(8, samples))
        for unit in block:
            drawn += 1
            values = {
                p.key: p.draw(float(u), _get(base, p.key)) for p, u in zip(plist, unit, strict=True)
            }
            why = invalid(name, sample_config(name, values))
            if why:
                rejected[why] = rejected.get(why, 0) + 1
            else:
                sets.append(values)
            if len(sets) == samples:
                break
    return Design(name, plist, sets, drawn, rejected)


# ---- one task: every claim on one (set, seed) ----


def experiment_claims(name: str) -> list[Claim]:
    """The claims of ``name`` whose cases the robustness runs make."""
    from empc_cli.core import runner

    CLAIMS = runner.claims()
    cases = set(ROBUST_CASES[name])
    return [
        c
        for c in CLAIMS
        if c.experiment == name and set(c.cases) <= cases and c.id not in TIMING_CLAIMS
    ]


def claim_row(name: str, point: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """Run every robustness case of ``config`` (no traces kept) and evaluate the claims: one
    row of the point's values, ``holds:<claim>`` (1/0, NaN when the predicate raised) and
    ``value:<claim>``. A run that raises makes the row ``failed``."""
    exp = experiment(name)
    row: dict[str, Any] = {
        **point,
        "config_sha256": config_sha256(config),
        "cases": cases_digest(name),
    }
    start, cpu = time.perf_counter(), time.process_time()
    try:
        traces = {
            case: exp.run(resolve(config, exp.cases[case]), None) for case in ROBUST_CASES[name]
        }
        row.update(status="ok", error="")
    except Exception as exc:  # a failed set is a row, the study goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:ERROR_CHARS])
        row["wall_s"], row["cpu_s"] = time.perf_counter() - start, time.process_time() - cpu
        return row
    for claim in experiment_claims(name):
        try:
            holds, value = claim.predicate({c: traces[c] for c in claim.cases})
            row[f"holds:{claim.id}"], row[f"value:{claim.id}"] = float(holds), float(value)
        except Exception:  # noqa: BLE001 - a predicate that cannot be evaluated on this set
            row[f"holds:{claim.id}"], row[f"value:{claim.id}"] = math.nan, math.nan
    # cpu_s: this process's CPU time, ~ the row's wall time on an idle core (one BLAS thread)
    row["wall_s"], row["cpu_s"] = time.perf_counter() - start, time.process_time() - cpu
    return row


def row_cost(name: str, config: dict[str, Any]) -> float:
    """Expected seconds of one :func:`claim_row`: its cases' runs (the engine's batches)."""
    exp = experiment(name)
    return sum(
        run_cost(Job(name, resolve(config, exp.cases[case]), Path())) for case in ROBUST_CASES[name]
    )


def cases_digest(name: str) -> str:
    """The first 16 hex digits of the SHA-256 of the study's cases: a row's ``cases`` column,
    so that a row evaluated on other cases (the study gained a case) is rerun, not kept."""
    import hashlib

    return hashlib.sha256(" ".join(ROBUST_CASES[name]).encode()).hexdigest()[:16]


def on_current_cases(frame: pd.DataFrame, name: str) -> pd.Series:
    """Per row: it evaluated the study's current cases. Its ``cases`` is the current digest;
    a row written before rows carried one (blank ``cases``) counts when it has a value for
    every claim of the study (the cases were the same)."""
    digest = (
        frame["cases"].astype(object).fillna("")
        if "cases" in frame
        else pd.Series("", index=frame.index)
    )
    columns = [f"holds:{c.id}" for c in experiment_claims(name)]
    complete = (
        frame[columns].notna().all(axis=1)
        if set(columns) <= set(frame.columns)
        else pd.Series(False, index=frame.index)
    )
    return (digest == cases_digest(name)) | ((digest == "") & complete)


def _outdated(results: Path, name: str) -> frozenset[str]:
    """Config hashes of the working table's ``ok`` rows not run on the current cases: the
    sweep reruns them. Until then their values serve the claims they have (the runs of a
    case are the same for the same config), and a set counts for a claim only where every
    seed has a value for it (:func:`outcomes`)."""
    table = table_path(results, name)
    if not table.exists():
        return frozenset()
    frame = read_table(table)
    old = frame[(frame["status"] == "ok") & ~on_current_cases(frame, name)]
    return frozenset(old["config_sha256"])


# ---- files ----
#
# <results>/robustness/<name>.h5 is the working table (resumable, never committed);
# <name>.csv (its rows of the current design, one per (set, seed)) and <name>.json (the
# study: design, rejections, command, commit, date, wall times) are the study's output,
# written by every ``empc robustness`` call (also an interrupted one). results/robustness/
# is committed (and shipped in the wheel as empc_cli/shipped/robustness): a plain build
# (``empc all``, ``report``, ``check``) reads it when its results folder has no study of its
# own (:func:`recorded`), and never reruns the study (``empc robustness`` does).


def _shipped_root() -> Path:
    """The results folder whose ``robustness/`` holds the committed studies: the checkout's
    ``results/``, else the copy the wheel ships (``empc_cli/shipped/robustness``)."""
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "results" / "robustness").is_dir():
        return root / "results"
    return Path(__file__).resolve().parents[1] / "shipped"


def recorded(results: Path, name: str) -> Path:
    """Where the study ``name`` is read from: ``results`` when it holds the study (its CSV
    and record), else the committed studies (so a pip user's FINDINGs carry their label)."""
    if rows_path(results, name).is_file() and meta_path(results, name).is_file():
        return results
    shipped = _shipped_root()
    if rows_path(shipped, name).is_file() and meta_path(shipped, name).is_file():
        return shipped
    return results


def recorded_rows(results: Path, name: str) -> Path:
    """The CSV the study ``name`` is read from (:func:`recorded`)."""
    return rows_path(recorded(results, name), name)


def table_path(results: Path, name: str) -> Path:
    return results / "robustness" / f"{name.replace('-', '_')}.h5"


def rows_path(results: Path, name: str) -> Path:
    return results / "robustness" / f"{name.replace('-', '_')}.csv"


def meta_path(results: Path, name: str) -> Path:
    return results / "robustness" / f"{name.replace('-', '_')}.json"


def fingerprint(name: str, samples: int, seeds: int) -> str:
    """SHA-256 of what decides the study's config hashes: the spec's resolved config, the
    priors, the design constants and the code that draws, derives and rejects. Equal
    fingerprints: the recorded rows are current without recomputing every set's hash."""
    import hashlib
    import inspect

    exp = experiment(name)  # the study's rules (its robustness.py), whole
    rules = [inspect.getmodule(f) for f in (exp.derive, exp.invalid) if f is not None]
    code = [derive, invalid, *dict.fromkeys(rules), design, Prior.draw]
    text = json.dumps(
        {
            "config": config_sha256(resolve_config(name, {})),
            "priors": load_priors(name),
            "design": [DESIGN_SEED, MAX_DRAWS_PER_SET, samples, seeds],
            "code": [inspect.getsource(f) for f in code],
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _commit() -> str:
    """The git commit of the working tree ("-dirty" with uncommitted changes), or "unknown"."""
    import subprocess

    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=40"],
            capture_output=True,
            text=True,
            timeout=30,
            cwd=Path(__file__).parent,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def export(results: Path, name: str, des: Design, seeds: int, invocation: dict[str, Any]) -> Path:
    """Write the study's rows (``<name>.csv``, the design's (set, seed) rows of the working
    table, in design order) and its record (``<name>.json``, with this call appended to
    ``invocations``)."""
    points = des.points(seeds)
    hashes = [config_sha256(sample_config(name, p)) for p in points]
    table = table_path(results, name)
    frame = read_table(table) if table.exists() else pd.DataFrame({"config_sha256": []})
    frame = frame.set_index("config_sha256")
    keep = [i for i, h in enumerate(hashes) if h in frame.index]
    rows = frame.loc[[hashes[i] for i in keep]].reset_index()
    rows.insert(0, "set", [i // seeds for i in keep])
    if "cpu_s" not in rows:
        rows["cpu_s"] = np.nan
    value_columns = [c for c in rows.columns if c.startswith(("holds:", "value:"))]
    fixed = ["set", "run.seed", *(p.key for p in des.priors), *FIXED]
    rows = rows.reindex(columns=fixed + sorted(value_columns))
    rows["run.seed"] = [points[i]["run.seed"] for i in keep]
    atomic_write(rows_path(results, name), rows.to_csv(index=False).encode())
    old = read_meta(results, name) or {}
    ok = rows[rows["status"] == "ok"]
    meta = {
        "experiment": name,
        "command": f"empc robustness {name} --samples {len(des.sets)} --seeds {seeds}",
        "samples": len(des.sets),
        "seeds": seeds,
        "fingerprint": fingerprint(name, len(des.sets), seeds),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "commit": _commit(),
        "rows_ok": len(ok),
        "rows_failed": int((rows["status"] != "ok").sum()),
        "row_wall_s": {
            "sum": float(ok["wall_s"].sum()),
            "median": float(ok["wall_s"].median()) if len(ok) else None,
            "max": float(ok["wall_s"].max()) if len(ok) else None,
        },
        "design": "scrambled Halton (scipy.stats.qmc)",
        "design_seed": DESIGN_SEED,
        "drawn": des.drawn,
        "rejected": des.rejected,
        "priors": [p.__dict__ | {"options": list(p.options)} for p in des.priors],
        "cases": list(ROBUST_CASES[name]),
        "invocations": [*old.get("invocations", []), invocation],
    }
    path = meta_path(results, name)
    atomic_write(path, (json.dumps(meta, indent=1) + "\n").encode())
    return path


FIXED = ("config_sha256", "cases", "status", "error", "wall_s", "cpu_s")


def run_robustness(
    name: str, samples: int, seeds: int, results: Path, engine: Engine, progress: Any
) -> tuple[Design, tuple[int, int, int]]:
    """Draw the design, run its missing rows into the working table, then export the study
    (also when interrupted: the rows finished so far)."""
    if name not in ROBUST_CASES:
        raise EmpcError(f"no robustness study for {name!r} (choose from {', '.join(ROBUST_CASES)})")
    if seeds < 1:
        raise EmpcError(f"--seeds must be at least 1, got {seeds}")
    des = design(name, samples)
    table_path(results, name).parent.mkdir(parents=True, exist_ok=True)
    _seed_table(results, name)
    redo = _outdated(results, name)
    start, counts = time.perf_counter(), (0, 0, 0)
    previous = _stop_on_sigterm()
    try:
        counts = run_metrics_sweep(
            name,
            des.points(seeds),
            table_path(results, name),
            engine,
            progress,
            task=claim_row,
            flush_every=1,
            resolve_point=sample_config,
            redo=redo,
            cost=row_cost,
        )
    finally:
        invocation = {
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "commit": _commit(),
            "wall_s": round(time.perf_counter() - start, 1),
            "rows_written": counts[0],  # 0 when interrupted: see rows_ok of the study
            "scheduler": engine.scheduler or f"local, workers {engine.workers}",
        }
        export(results, name, des, seeds, invocation)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return des, counts


def _seed_table(results: Path, name: str) -> None:
    """Without a working table but with exported rows (a fresh clone of the committed
    study), start the table from those rows: the study resumes instead of rerunning."""
    table, rows = table_path(results, name), rows_path(results, name)
    if table.exists() or not rows.is_file():
        return
    frame = _read_rows(rows).drop(columns="set")
    frame["error"] = frame["error"].fillna("")
    writer = _TableWriter(table, [c for c in frame.columns if c not in FIXED])
    for start in range(0, len(frame), MAX_CHUNK_ROWS):  # bounded chunks, as a sweep appends
        for row in frame.iloc[start : start + MAX_CHUNK_ROWS].to_dict("records"):
            writer.add(row)
        writer.flush()


def _stop_on_sigterm() -> Any:
    """Make SIGTERM stop a study like Ctrl-C (finished rows flushed, the study exported):
    a long study is often stopped by ``kill``, and a background job ignores SIGINT. Returns
    the previous handler (None off the main thread, where handlers cannot be set)."""

    def stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, stop)


# ---- analysis ----


def read_meta(results: Path, name: str) -> dict[str, Any] | None:
    """The study's record, None when the study (record and rows) is not there."""
    path = meta_path(results, name)
    if not path.is_file() or not rows_path(results, name).is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise EmpcError(f"robustness record {path} is not JSON: {exc}") from None


@dataclass(frozen=True)
class Status:
    """How much of a recorded study the analysis uses: sets of the design finished (every
    seed ``ok`` and current), sets whose rows are stale (config hash no longer what the
    current spec, priors and code give), the design's size, and finished sets with rows run
    on earlier cases (they count for the claims those rows evaluated)."""

    finished: int
    stale: int
    samples: int
    seeds: int
    earlier_cases: int = 0

    def text(self, name: str) -> str:
        stale = (
            f"; {self.stale} sets STALE (config hash differs from the current spec/priors: "
            f"left out, rerun 'empc robustness {name}')"
            if self.stale
            else ""
        )
        earlier = (
            f"; {self.earlier_cases} of them with rows run on earlier cases (counted for "
            f"the claims those rows evaluated; 'empc robustness {name}' reruns them)"
            if self.earlier_cases
            else ""
        )
        return (
            f"{self.finished} of {self.samples} sets x {self.seeds} seeds finished{earlier}{stale}"
        )


def label(share: float) -> str:
    if share >= HOLDS_ROBUSTLY:
        return LABELS[0]
    if share <= STRUCTURAL:
        return LABELS[2]
    return LABELS[1]


@functools.lru_cache(maxsize=16)
def _design_hashes(name: str, samples: int, seeds: int) -> tuple[str, ...]:
    return tuple(config_sha256(sample_config(name, p)) for p in design(name, samples).points(seeds))


def _read_rows(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path, dtype={"config_sha256": str, "status": str, "error": str})
    except (OSError, ValueError) as exc:
        raise EmpcError(f"robustness rows {path} are not readable: {exc}") from None


@functools.lru_cache(maxsize=16)
def _outcomes(
    results: Path, name: str, stamp: tuple[int, int]
) -> tuple[Design, pd.DataFrame | None, Status] | None:
    meta = read_meta(results, name)
    if meta is None:
        return None
    samples, seeds = int(meta["samples"]), int(meta["seeds"])
    des = design(name, samples)
    frame = _read_rows(rows_path(results, name))
    current = meta.get("fingerprint") == fingerprint(name, samples, seeds)
    stale = 0
    if not current:  # the spec, priors or design code changed: check every row's hash
        where = {h: i // seeds for i, h in enumerate(_design_hashes(name, samples, seeds))}
        is_fresh = frame["config_sha256"].isin(where)
        stale = int(frame.loc[~is_fresh, "set"].nunique())
        frame = frame[is_fresh].copy()
        frame["set"] = frame["config_sha256"].map(where)  # its index in the current design
    ok = frame[frame["status"] == "ok"].sort_values(["set", "run.seed"])
    complete = ok.groupby("set")["run.seed"].nunique()
    sets = sorted(int(i) for i in complete[complete == seeds].index)
    earlier = ok.loc[ok["set"].isin(sets) & ~on_current_cases(ok, name), "set"].nunique()
    status = Status(len(sets), stale, samples, seeds, int(earlier))
    records = []
    claims = [c for c in experiment_claims(name) if f"holds:{c.id}" in ok]
    for index, mine in ok[ok["set"].isin(sets)].groupby("set"):
        for claim in claims:
            holds = mine[f"holds:{claim.id}"].to_numpy(dtype=float)
            holds = holds if claim.seeded else holds[:1]
            if np.isnan(holds).any():
                continue  # the predicate could not be evaluated on this set
            fraction = float(holds.mean())
            passed = fraction >= claim.min_fraction if claim.seeded else bool(holds[0])
            records.append(
                {"set": int(index), "claim": claim.id, "fraction": fraction, "passed": passed}
            )
    return des, (pd.DataFrame(records) if records else None), status


def study_status(results: Path, name: str) -> Status | None:
    """How much of the recorded study is used (None: no study recorded)."""
    found = _outcomes_of(results, name)
    return None if found is None else found[2]


def _stamp(results: Path, name: str) -> tuple[Path, tuple[int, int]] | None:
    """The folder the study's rows are read from and the rows file's (size, mtime): the
    memos' key (None: no study recorded)."""
    results = recorded(results, name)
    path = rows_path(results, name)
    if not path.is_file():
        return None
    stat = path.stat()
    return results, (stat.st_size, stat.st_mtime_ns)


def _outcomes_of(results: Path, name: str) -> tuple[Design, pd.DataFrame | None, Status] | None:
    key = _stamp(results, name)
    return None if key is None else _outcomes(key[0], name, key[1])


def outcomes(results: Path, name: str) -> tuple[Design, pd.DataFrame] | None:
    """Per (finished set, claim): ``set`` (index in the design), ``claim``, ``fraction`` (share
    of seeds where the predicate holds; an unseeded claim: seed 0, as ``empc check``) and
    ``passed`` (the claim's own rule); None until the study has a finished set.

    The rows are the study's CSV (``rows_path``). Only the sets of the design whose every
    seed has a current ``ok`` row count (a partial study gives the sets finished so far);
    rows whose config hash the current spec and priors no longer give are stale and left out
    (:func:`study_status` counts them); a claim whose predicate could not be evaluated on a
    set leaves that set out for that claim."""
    found = _outcomes_of(results, name)
    if found is None or found[1] is None:
        return None
    return found[0], found[1]


def summarise(results: Path, name: str) -> pd.DataFrame | None:
    """One row per claim: sets evaluated, share of sets where the thesis's statement holds,
    Wilson 95 % interval, label, deciding parameters; None until the study has rows.

    Worked out once per rows file (its size and modification time), a copy returned:
    ``empc all`` asks for it for the figure, the table and the ledger's labels."""
    key = _stamp(results, name)
    frame = None if key is None else _summary(key[0], name, key[1])
    return None if frame is None else frame.copy()


@functools.lru_cache(maxsize=16)
def _summary(results: Path, name: str, stamp: tuple[int, int]) -> pd.DataFrame | None:
    from scipy.stats import spearmanr

    found = _outcomes(results, name, stamp)
    if found is None or found[1] is None:
        return None
    des, long = found[0], found[1]
    rows = []
    for claim in experiment_claims(name):
        mine = long[long["claim"] == claim.id]
        n, hits = len(mine), int(mine["passed"].sum())
        if n == 0:
            continue
        lo, hi = wilson(hits, n)
        deciding = []
        if 0 < hits < n:
            for prior in des.priors:
                x = [prior.code(des.sets[i][prior.key]) for i in mine["set"]]
                if len(set(x)) < 2:
                    continue
                test = spearmanr(x, mine["fraction"])
                rho, p_value = float(test.statistic), float(test.pvalue)
                if math.isfinite(rho):
                    deciding.append((abs(rho), prior.key, rho, p_value))
        deciding.sort(reverse=True)
        rows.append(
            {
                "claim": claim.id,
                "figure": claim.figure,
                "default verdict": default_verdict(claim),
                "sets": n,
                "share": hits / n,
                "ci95_low": lo,
                "ci95_high": hi,
                "label": label(hits / n),
                "deciding parameters": "; ".join(
                    f"{key} (rho {rho:+.2f}, p {p:.2g})"
                    for _, key, rho, p in deciding[:TOP_PARAMETERS]
                ),
            }
        )
    return pd.DataFrame(rows)


def thesis_like(results: Path, name: str) -> tuple[pd.DataFrame, str] | None:
    """The most thesis-like finished set (the most claims on which the thesis's statement
    holds; the first in sequence order on a tie) against the spec: one row per prior (key,
    spec value, the set's value), and a one-line description; None until the study has rows.
    An alternative calibration to report, not a replacement of the spec's."""
    found = outcomes(results, name)
    if found is None:
        return None
    des, long = found
    counts = long.groupby("set")["passed"].agg(["sum", "count"])
    best = thesis_like_index(long)
    base = resolve_config(name, {})
    rows = [
        {
            "parameter": p.key,
            "spec value": _get(base, p.key),
            "thesis-like set": des.sets[best][p.key],
        }
        for p in des.priors
    ]
    holds = long[(long["set"] == best) & long["passed"]]["claim"].tolist()
    text = (
        f"set {best} of {len(counts)} finished: the thesis's statement holds for "
        f"{int(counts.loc[best, 'sum'])} of {int(counts.loc[best, 'count'])} claims "
        f"({', '.join(holds)})"
    )
    return pd.DataFrame(rows), text


def thesis_like_index(long: pd.DataFrame) -> int:
    """The set (of ``outcomes``' rows) on which the most claims pass; the first in sequence
    order on a tie."""
    counts = long.groupby("set")["passed"].sum()
    return int(counts.idxmax())  # idxmax: the first maximum, i.e. sequence order


def thesis_like_config(results: Path, name: str) -> tuple[int, dict[str, Any]] | None:
    """The most thesis-like finished set (its index) and its resolved config (derived
    values recomputed; the spec's run seed), None until the study has rows."""
    found = outcomes(results, name)
    if found is None:
        return None
    des, long = found
    best = thesis_like_index(long)
    return best, sample_config(name, des.sets[best])


def robustness_labels(results: Path) -> dict[str, dict[str, Any]]:
    """Claim id -> {label, share, ci95, sets} of every robustness study under ``results``."""
    out: dict[str, dict[str, Any]] = {}
    for name in ROBUST_CASES:
        frame = summarise(results, name)
        if frame is None:
            continue
        for r in frame.to_dict("records"):
            out[r["claim"]] = {
                "label": r["label"],
                "share": r["share"],
                "ci95": [r["ci95_low"], r["ci95_high"]],
                "sets": int(r["sets"]),
            }
    return out


def default_verdict(claim: Claim) -> str:
    """The claim on the spec's own calibration: "reproduces" or "FINDING" for the thesis's
    claims, "holds" or "does not hold" for our hypotheses (claims the thesis never made)."""
    if claim.hypothesis:
        return "holds" if claim.expected else "does not hold"
    return "reproduces" if claim.expected else "FINDING"


def not_studied(claim: Claim) -> str:
    """Why a claim has no robustness result ("" when a study evaluates it)."""
    if claim.experiment not in ROBUST_CASES:
        return f"no priors for {claim.experiment}"
    if claim.id in TIMING_CLAIMS:
        return "a machine-dependent timing"
    if not set(claim.cases) <= set(ROBUST_CASES[claim.experiment]):
        return "its cases are outside the study (a timing or beyond-the-thesis comparison)"
    return ""


def study_lines(results: Path) -> list[str]:
    """One line per recorded study: how much of it the labels rest on (stale sets named)."""
    lines = []
    for name in ROBUST_CASES:
        status = study_status(results, name)
        if status is not None:
            where = rows_path(recorded(results, name), name)
            lines.append(f"robustness {name}: {status.text(name)} ({where})")
    return lines


def describe(des: Design, seeds: int) -> str:
    """One line about a design (for the command's summary)."""
    rejected = ", ".join(f"{n} {why}" for why, n in sorted(des.rejected.items())) or "none"
    return (
        f"{len(des.sets)} sets x {seeds} seeds from {des.drawn} Halton draws over "
        f"{len(des.priors)} priors (rejected: {rejected})"
    )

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
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from empc_cli.claims import Claim, wilson
from empc_cli.core.config import config_sha256, load_priors, resolve
from empc_cli.core.engine import Engine
from empc_cli.core.runner import experiment, resolve_config
from empc_cli.core.sweep import ERROR_CHARS, read_table, run_metrics_sweep
from empc_cli.errors import EmpcError

DESIGN_SEED = 20101  # seed of the scrambled Halton sequence (fixed: same sets on every machine)
MAX_DRAWS_PER_SET = 16  # give up when fewer than 1 in 16 draws is valid
HOLDS_ROBUSTLY, STRUCTURAL = 0.9, 0.1  # label thresholds on the share of sets
LABELS = ("holds robustly", "calibration-dependent", "structural finding")
TOP_PARAMETERS = 2  # parameters named per claim
# Experiments with priors, and the cases their robustness runs make. Cases left out: the
# particle filters (PBR) and C7 from 20 m (AUV), whose claims are a machine-dependent
# timing (C7 vs C4, PF vs UKF) or beyond the thesis; C7 from 50 and 100 m decides the
# section-3.5 finding (auv-c4-most-of-nlp-benefit) and runs.
ROBUST_CASES: dict[str, tuple[str, ...]] = {
    "auv": (
        *(f"{c}-offset{o}" for c in ("C1", "C2", "C3", "C4", "C5", "C6") for o in (20, 50, 100)),
        "C7-offset50",
        "C7-offset100",
    ),
    "pbr": ("batch-ukf", "continuous-ekf", "continuous-ukf", "continuous-ukf-param"),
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
}
TABLE_IDS = {"auv": "tableS3_3", "pe-mpc": "tableS4_1", "pbr": "tableS5_4"}
FIGURE_IDS = {"auv": "figS3_3", "pe-mpc": "figS4_1", "pbr": "figS5_4"}
THESIS_LIKE_IDS = {"auv": "tableS3_4", "pe-mpc": "tableS4_2", "pbr": "tableS5_5"}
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
    return [c for c in CLAIMS if c.experiment == name and set(c.cases) <= cases]


def claim_row(name: str, point: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """Run every robustness case of ``config`` (no traces kept) and evaluate the claims: one
    row of the point's values, ``holds:<claim>`` (1/0, NaN when the predicate raised) and
    ``value:<claim>``. A run that raises makes the row ``failed``."""
    exp = experiment(name)
    row: dict[str, Any] = {**point, "config_sha256": config_sha256(config)}
    start = time.perf_counter()
    try:
        traces = {
            case: exp.run(resolve(config, exp.cases[case]), None) for case in ROBUST_CASES[name]
        }
        row.update(status="ok", error="")
    except Exception as exc:  # a failed set is a row, the study goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:ERROR_CHARS])
        row["wall_s"] = time.perf_counter() - start
        return row
    for claim in experiment_claims(name):
        try:
            holds, value = claim.predicate({c: traces[c] for c in claim.cases})
            row[f"holds:{claim.id}"], row[f"value:{claim.id}"] = float(holds), float(value)
        except Exception:  # noqa: BLE001 - a predicate that cannot be evaluated on this set
            row[f"holds:{claim.id}"], row[f"value:{claim.id}"] = math.nan, math.nan
    row["wall_s"] = time.perf_counter() - start
    return row


# ---- files ----


def table_path(results: Path, name: str) -> Path:
    return results / "robustness" / f"{name.replace('-', '_')}.h5"


def meta_path(results: Path, name: str) -> Path:
    return results / "robustness" / f"{name.replace('-', '_')}.json"


def run_robustness(
    name: str, samples: int, seeds: int, results: Path, engine: Engine, progress: Any
) -> tuple[Design, tuple[int, int, int]]:
    """Draw the design, record it (``<name>.json``) and run its missing rows."""
    if name not in ROBUST_CASES:
        raise EmpcError(f"no robustness study for {name!r} (choose from {', '.join(ROBUST_CASES)})")
    if seeds < 1:
        raise EmpcError(f"--seeds must be at least 1, got {seeds}")
    des = design(name, samples)
    meta = {
        "experiment": name,
        "samples": samples,
        "seeds": seeds,
        "design": "scrambled Halton (scipy.stats.qmc)",
        "design_seed": DESIGN_SEED,
        "drawn": des.drawn,
        "rejected": des.rejected,
        "priors": [p.__dict__ | {"options": list(p.options)} for p in des.priors],
        "cases": list(ROBUST_CASES[name]),
    }
    path = meta_path(results, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(meta, indent=1) + "\n")
    counts = run_metrics_sweep(
        name,
        des.points(seeds),
        table_path(results, name),
        engine,
        progress,
        task=claim_row,
        flush_every=1,
        resolve_point=sample_config,
    )
    return des, counts


# ---- analysis ----


def read_meta(results: Path, name: str) -> dict[str, Any] | None:
    path = meta_path(results, name)
    if not path.is_file() or not table_path(results, name).is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise EmpcError(f"robustness record {path} is not JSON: {exc}") from None


def label(share: float) -> str:
    if share >= HOLDS_ROBUSTLY:
        return LABELS[0]
    if share <= STRUCTURAL:
        return LABELS[2]
    return LABELS[1]


def outcomes(results: Path, name: str) -> tuple[Design, pd.DataFrame] | None:
    """Per (finished set, claim): ``set`` (index in the design), ``claim``, ``fraction`` (share
    of seeds where the predicate holds; an unseeded claim: seed 0, as ``empc check``) and
    ``passed`` (the claim's own rule); None until the study has a finished set.

    Only the sets of the recorded design whose every seed has an ``ok`` row count (a partial
    table gives the sets finished so far); a claim whose predicate could not be evaluated on
    a set leaves that set out for that claim."""
    meta = read_meta(results, name)
    if meta is None:
        return None
    seeds = int(meta["seeds"])
    des = design(name, int(meta["samples"]))
    frame = read_table(table_path(results, name))
    frame = frame[frame["status"] == "ok"].set_index("config_sha256")
    records = []
    claims = experiment_claims(name)
    for index, values in enumerate(des.sets):
        hashes = [
            config_sha256(sample_config(name, {**values, "run.seed": k})) for k in range(seeds)
        ]
        if not all(h in frame.index for h in hashes):
            continue
        rows_k = frame.loc[hashes]
        for claim in claims:
            column = f"holds:{claim.id}"
            if column not in rows_k:
                continue
            holds = rows_k[column].to_numpy(dtype=float)
            holds = holds if claim.seeded else holds[:1]
            if np.isnan(holds).any():
                continue
            fraction = float(holds.mean())
            passed = fraction >= claim.min_fraction if claim.seeded else bool(holds[0])
            records.append(
                {"set": index, "claim": claim.id, "fraction": fraction, "passed": passed}
            )
    if not records:
        return None
    return des, pd.DataFrame(records)


def summarise(results: Path, name: str) -> pd.DataFrame | None:
    """One row per claim: sets evaluated, share of sets where the thesis's statement holds,
    Wilson 95 % interval, label, deciding parameters; None until the study has rows."""
    from scipy.stats import spearmanr

    found = outcomes(results, name)
    if found is None:
        return None
    des, long = found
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
                "default verdict": "reproduces" if claim.expected else "FINDING",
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
    best = int(counts["sum"].idxmax())  # idxmax: the first maximum, i.e. sequence order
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


def describe(des: Design, seeds: int) -> str:
    """One line about a design (for the command's summary)."""
    rejected = ", ".join(f"{n} {why}" for why, n in sorted(des.rejected.items())) or "none"
    return (
        f"{len(des.sets)} sets x {seeds} seeds from {des.drawn} Halton draws over "
        f"{len(des.priors)} priors (rejected: {rejected})"
    )

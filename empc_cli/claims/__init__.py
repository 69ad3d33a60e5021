"""Thesis claims as code: a statistic computed from traces, a threshold, PASS or FAIL.

A claim resting on noise is evaluated on one trace per seed (seeds 0..N-1) and reports the
fraction of seeds where it holds; it passes when that fraction reaches ``min_fraction``.
A claim with ``expected = False`` is a documented finding: the thesis says it, our model
does not show it, and its FAIL does not fail ``empc check``. An expected seeded claim that
misses its share of seeds while the Wilson 95 % interval of that share still contains the
required share is NOT RESOLVED: too few seeds to tell a failure from noise (it does not fail
``empc check``; more seeds resolve it).

A claim the thesis never made (``hypothesis = True``: a comparison beyond the thesis, a
particle filter, a structural bound) is our hypothesis: its verdict words are HOLDS and DOES
NOT HOLD, never PASS/FAIL/FINDING, and nothing prints it as the thesis's statement. One that
is expected to hold (``expected = True``) and does not (resolved) still fails ``empc check``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from empc_cli.core.trace import Trace

# per-trace (or per-seed) predicate: traces by case -> (holds, measured value)
Predicate = Callable[[dict[str, Trace]], tuple[bool, float]]
# the same traces with each estimate replaced by a trivial estimator (see trivial_estimate)
Trivialiser = Callable[[dict[str, Trace]], dict[str, Trace]]


@dataclass(frozen=True)
class Claim:
    id: str
    figure: str
    statement: str  # what the thesis says
    statistic: str  # what is measured, in words
    threshold: str  # the rule applied to the statistic
    experiment: str
    cases: tuple[str, ...]  # traces the predicate reads
    predicate: Predicate
    seeded: bool = False  # evaluated over --seeds runs
    min_fraction: float = 0.9  # seeded claims: share of seeds that must hold
    expected: bool = True  # False: a known finding (the thesis claim does not reproduce)
    # Estimation claims: the traces with x_hat replaced by a trivial estimator. The test
    # suite checks that the predicate FAILS on them, so the claim cannot pass by accident.
    trivial: Trivialiser | None = None
    hypothesis: bool = False  # True: the thesis never made this claim (ours, beyond it)
    # What the traces show, in words and numbers (the figure run, or seed 0 of a seeded
    # claim): the "Here: ..." of a card where the value alone would mislead.
    here: Callable[[dict[str, Trace]], str] | None = None


@dataclass(frozen=True)
class ClaimResult:
    claim: Claim
    passed: bool
    fraction: float  # share of seeds (1 or 0 for an unseeded claim)
    value: float  # median of the measured statistic over seeds
    seeds: int
    values: tuple[float, ...] = ()  # the statistic per seed 0..seeds-1 (seed ranks of figures)
    here: str = ""  # Claim.here of the first traces ("on seed 0, ..." when seeded)

    @property
    def interval(self) -> tuple[float, float] | None:
        """Wilson 95 % interval of the share of seeds where the claim holds (seeded only)."""
        if not self.claim.seeded:
            return None
        return wilson(round(self.fraction * self.seeds), self.seeds)

    @property
    def measured(self) -> str:
        if self.interval is not None:
            lo, hi = self.interval
            return (
                f"{self.fraction:.0%} of {self.seeds} seeds (95 % CI {lo:.0%}-{hi:.0%}, "
                f"median {self.value:.4g})"
            )
        return f"{self.value:.4g}"

    @property
    def resolved(self) -> bool:
        """False for a seeded claim whose Wilson interval contains its required share."""
        if self.interval is None:
            return True
        lo, hi = self.interval
        return not lo <= self.claim.min_fraction <= hi

    @property
    def verdict(self) -> str:
        return verdict_word(self.passed, self.claim.expected, self.claim.hypothesis, self.resolved)

    @property
    def failing(self) -> bool:
        """Does not hold although expected to, and the seeds resolve it: ``empc check`` exits 1."""
        return not self.passed and self.claim.expected and self.resolved


# Verdict words: a thesis claim's, then a hypothesis's (a claim the thesis never made), then
# the word for too few seeds to tell.
THESIS_VERDICTS = ("PASS", "FAIL", "FINDING")
HYPOTHESIS_VERDICTS = ("HOLDS", "DOES NOT HOLD")
UNRESOLVED = "NOT RESOLVED"
VERDICTS = THESIS_VERDICTS + HYPOTHESIS_VERDICTS + (UNRESOLVED,)


def verdict_word(passed: bool, expected: bool, hypothesis: bool, resolved: bool = True) -> str:
    """PASS / FAIL / FINDING for a thesis claim, HOLDS / DOES NOT HOLD for a hypothesis; NOT
    RESOLVED for an expected claim that misses while its seeds cannot tell (``resolved``)."""
    if not passed and expected and not resolved:
        return UNRESOLVED
    if hypothesis:
        return "HOLDS" if passed else "DOES NOT HOLD"
    if passed:
        return "PASS"
    return "FAIL" if expected else "FINDING"


def wilson(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default ``z``)."""
    if trials < 1:
        raise ValueError("the Wilson interval needs at least one trial")
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z / (1 + z * z / trials) * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials**2))
    lo = 0.0 if successes == 0 else centre - half  # exact ends: no rounding below 0 / above 1
    hi = 1.0 if successes == trials else centre + half
    return lo, hi


def evaluate(claim: Claim, per_seed: list[dict[str, Trace]]) -> ClaimResult:
    """Apply the claim's predicate to each seed's traces (one entry when unseeded)."""
    outcomes = [claim.predicate(traces) for traces in per_seed]
    holds = np.array([h for h, _ in outcomes], dtype=bool)
    values = np.array([v for _, v in outcomes], dtype=float)
    fraction = float(holds.mean())
    need = claim.min_fraction if claim.seeded else 1.0
    here = claim.here(per_seed[0]) if claim.here is not None else ""
    if here and claim.seeded:
        here = f"on seed 0, {here}"
    return ClaimResult(
        claim,
        fraction >= need,
        fraction,
        float(np.median(values)),
        len(outcomes),
        tuple(float(v) for v in values),
        here,
    )


def run_metrics(trace: Trace, compute: Callable[[Trace], dict[str, Any]]) -> dict[str, Any]:
    """The metrics ``compute`` gives for ``trace``: those its run recorded (the run stores
    ``compute(trace)`` as the trace's ``metrics``), read without the per-step data of a
    :class:`~empc_cli.core.trace.LazyTrace`; computed from the trace when it has none (a
    trivialised trace: :func:`trivial_estimate` empties them). A change to a metric's code
    therefore needs the traces run again (``--force``), as ``empc check --baseline`` does."""
    return trace.metrics if trace.metrics else compute(trace)


def trivial_estimate(cases: tuple[str, ...], kind: str = "zero") -> Trivialiser:
    """A :data:`Trivialiser` replacing ``x_hat`` of ``cases`` by a trivial estimator.

    ``kind = "zero"``: x_hat = 0; ``kind = "prior"``: x_hat held at its first row (the
    prior mean) for the whole run.
    """
    if kind not in ("zero", "prior"):
        raise ValueError(f"unknown trivial estimator {kind!r} (zero, prior)")

    def trivialise(traces: dict[str, Trace]) -> dict[str, Trace]:
        out = dict(traces)
        for case in cases:
            trace = traces[case]
            if trace.x_hat is None:
                raise ValueError(f"trace {case} has no x_hat to replace")
            values = trace.x_hat.values
            flat = (
                np.zeros_like(values)
                if kind == "zero"
                else np.broadcast_to(values[:1], values.shape).copy()
            )
            x_hat = replace(trace.x_hat, values=flat)
            out[case] = replace(trace, x_hat=x_hat, metrics={})
        return out

    return trivialise

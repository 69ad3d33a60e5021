"""Adding an experiment is one study folder plus its spec: the example study of
tests/example_study/ is registered, run, drawn and its claim checked, without any other file."""

from __future__ import annotations

import pytest

from empc_cli.claims import evaluate
from empc_cli.core.runner import EXPERIMENTS, execute, resolve_config, trace_path
from empc_cli.core.trace import read_trace
from empc_cli.report.catalogue import draw_figures, figure_specs
from empc_cli.report.ledger import claim_jobs

from . import example_study


@pytest.fixture
def registered():
    EXPERIMENTS.register(example_study)
    yield EXPERIMENTS["example"]
    EXPERIMENTS.unregister("example")


def test_the_example_study_is_registered_run_drawn_and_checked(registered, tmp_path):
    assert "example" in EXPERIMENTS and list(EXPERIMENTS)[-1] == "example"
    assert "figX_01" in figure_specs() and "figX_01" in registered.captions()
    config = resolve_config("example", registered.cases["step"])
    out = trace_path(tmp_path, "example", "step")
    assert not execute(registered, config, out).skipped
    assert execute(registered, config, out).skipped  # same config hash: kept
    drawn = draw_figures(tmp_path, tmp_path, only=["figX_01"])
    assert [p.name for p in drawn.written] == ["figX_01.png", "figX_01.pdf"]
    (claim,) = registered.claims()
    result = evaluate(claim, [{"step": read_trace(out)}])
    assert result.passed and abs(result.value - 1 / 6) < 0.05
    jobs = [job for per_claim in claim_jobs(tmp_path, 1) for b in per_claim for job in b.values()]
    assert any(job.experiment == "example" for job in jobs)


def test_the_example_claim_can_fail(registered, tmp_path):
    """With the controller's gain halved the offset is 1/3: the claim must fail."""
    config = resolve_config("example", {"controller.gain": 2.5})
    (claim,) = registered.claims()
    result = evaluate(claim, [{"step": registered.run(config, None)}])
    assert not result.passed


def test_unregistered_again(registered):
    EXPERIMENTS.unregister("example")
    assert "example" not in EXPERIMENTS
    EXPERIMENTS.register(example_study)

"""Shared fixtures: a short unobservable-system run, traced to a temporary folder."""

from __future__ import annotations

import pytest

from empc_cli.core.runner import EXPERIMENTS, resolve_config


@pytest.fixture(scope="session")
def short_unobservable_trace():
    exp = EXPERIMENTS["unobservable"]
    config = resolve_config("unobservable", {"estimator.filter": "ukf", "run.steps": 30})
    return exp.run(config, None)

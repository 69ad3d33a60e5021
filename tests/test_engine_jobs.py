"""The engine's job list: a run shared by several trace paths runs once (its trace copied)."""

from __future__ import annotations

import empc_cli.core.engine as engine_mod
from empc_cli.core.engine import Engine, run_jobs
from empc_cli.core.runner import Job, resolve_config
from empc_cli.core.trace import read_trace


def _jobs(tmp_path):
    config = resolve_config("unobservable", {"estimator.filter": "ekf", "run.steps": 5})
    return [
        Job("unobservable", config, tmp_path / "ekf.h5"),
        Job("unobservable", config, tmp_path / "seeds" / "ekf-seed1.h5"),
    ]


def test_same_config_runs_once_and_is_copied(tmp_path, monkeypatch):
    calls = []
    original = engine_mod._execute

    def counting(job, force):
        calls.append(job.path)
        return original(job, force)

    monkeypatch.setattr(engine_mod, "_execute", counting)
    jobs = _jobs(tmp_path)
    with Engine(workers=0) as engine:
        outcomes = run_jobs(jobs, engine, None, "runs")
    assert len(calls) == 1
    assert all(not outcomes[j.path].skipped for j in jobs)
    first, second = (j.path.read_bytes() for j in jobs)
    assert first == second  # the same run: the same trace, checksum included
    assert read_trace(jobs[1].path).config == jobs[0].config
    calls.clear()
    jobs[1].path.unlink()  # one path lost: copied from the other, nothing runs
    with Engine(workers=0) as engine:
        outcomes = run_jobs(jobs, engine, None, "runs")
    assert calls == [] and outcomes[jobs[0].path].skipped and not outcomes[jobs[1].path].skipped
    assert jobs[1].path.read_bytes() == first
    with Engine(workers=0) as engine:  # both current: kept
        outcomes = run_jobs(jobs, engine, None, "runs")
    assert calls == [] and all(o.skipped for o in outcomes.values())
    with Engine(workers=0) as engine:  # force: one run again, copied
        run_jobs(jobs, engine, None, "runs", force=True)
    assert len(calls) == 1 and jobs[0].path.read_bytes() == jobs[1].path.read_bytes()

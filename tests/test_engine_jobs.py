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


def test_sweep_row_made_from_the_same_trace_run(tmp_path):
    """A metrics-only sweep point that is also a trace run of the command: its row comes from
    that trace and equals the row its own run makes (wall-clock metrics aside)."""
    import pandas as pd

    from empc_cli.core.config import config_sha256
    from empc_cli.core.engine import job_tasks
    from empc_cli.core.sweep import MetricsSweep, metric_row, read_table
    from empc_cli.report.ledger import WALLCLOCK_SUFFIXES

    points = [{"estimator.filter": f, "run.steps": 5} for f in ("ekf", "ukf")]
    job = Job("unobservable", resolve_config("unobservable", points[0]), tmp_path / "ekf.h5")
    outcomes, tasks = job_tasks([job], None, "runs")
    sweep = MetricsSweep("unobservable", points, tmp_path / "t.h5", None)
    sweep.reuse({config_sha256(job.config): job.path})
    assert len(sweep.tasks) == 1  # only the ukf point runs as a sweep task
    with Engine(workers=0) as engine:
        engine.run([*tasks, *sweep.tasks])
    sweep.fill(lambda path: outcomes[path].seconds)
    sweep.writer.flush()
    rows = read_table(tmp_path / "t.h5").set_index("estimator.filter")
    own = metric_row("unobservable", points[0], job.config)
    assert rows.loc["ekf", "wall_s"] == outcomes[job.path].seconds > 0
    assert list(own)[: len(points[0]) + 3] == [*points[0], "config_sha256", "status", "error"]
    for key, value in own.items():
        if key in ("wall_s", "estimator.filter") or key.endswith(WALLCLOCK_SUFFIXES):
            continue
        assert rows.loc["ekf", key] == value or (pd.isna(value) and pd.isna(rows.loc["ekf", key]))
    assert rows.loc["ukf", "status"] == "ok"


def test_seeded_case_jobs_are_the_resolved_seed_configs(tmp_path):
    """case_jobs resolves each case once and sets run.seed: the same configs as resolving
    the case with the seed override, for every claim's cases."""
    from empc_cli.core.runner import EXPERIMENTS, case_jobs, claims

    for claim in claims():
        exp = EXPERIMENTS[claim.experiment]
        for seed, batch in enumerate(case_jobs(exp, claim.cases, tmp_path, 3)):
            for case, job in batch.items():
                want = resolve_config(exp.name, {**exp.cases[case], "run.seed": seed})
                assert job.config == want, (claim.id, case, seed)
                assert job.path.name == f"{case}-seed{seed}.h5"


def test_batches_carry_the_batch_cost_and_unknown_costs_go_alone():
    from empc_cli.core.engine import Task, TaskQueue

    def cut(costs, seconds, workers=1):
        queue = TaskQueue([Task(str, (i,), print, c) for i, c in enumerate(costs)])
        out = []
        while group := queue.take_batch(seconds, workers):
            out.append([t.args[0] for t in group])
        return out

    costs = (0.6, 0.5, 0.3, 0.0, 0.3, 0.9, 2.0, 2.0)
    assert cut(costs, 1.0) == [[0, 1], [2], [3], [4, 5], [6], [7]]  # a costless task alone
    assert cut(costs, 0.1) == [[i] for i in range(8)]


def test_batches_shrink_as_the_work_left_runs_short():
    """The last batches carry a quarter of the work left per worker (at least MIN_BATCH_S),
    so both workers end close together; each task once, in order."""
    from empc_cli.core.engine import MIN_BATCH_S, Task, TaskQueue

    queue = TaskQueue([Task(str, (i,), print, 0.05) for i in range(80)])  # 4 s of work
    sizes, order = [], []
    while group := queue.take_batch(1.0, 2):
        sizes.append(sum(t.cost for t in group))
        order += [t.args[0] for t in group]
    assert order == list(range(80))
    assert sizes[0] >= 1.0 - 1e-9 and sizes == sorted(sizes, reverse=True)
    assert MIN_BATCH_S - 0.05 < sizes[-2] < 0.5  # short ones at the end, not 1 s


def test_a_failing_call_fails_its_own_result_only():
    from empc_cli.core.engine import run_batch

    class Unpicklable(Exception):
        def __reduce__(self):
            raise TypeError("no")

    def bad():
        raise Unpicklable("lost")

    out = run_batch([(int, ("3",)), (int, ("x",)), (bad, ()), (str, (4,))])
    assert [ok for ok, _ in out] == [True, False, False, True]
    assert out[0][1] == 3 and out[3][1] == "4" and isinstance(out[1][1], ValueError)
    assert isinstance(out[2][1], RuntimeError) and "Unpicklable: lost" in str(out[2][1])


def test_workers_are_warmed_with_each_study_run_module():
    """A study declares its run lazily (studies/<name>/__init__.py imports .run on the first
    call), so the worker warm-up and the forkserver preload must name the run module itself."""
    from empc_cli.core.warm import study_modules

    modules = study_modules(["auv", "pbr", "pe-mpc", "unobservable"])
    for package in ("auv", "pbr", "pe_mpc", "unobservable"):
        assert f"empc_cli.studies.{package}.run" in modules


def test_a_deferred_study_callable_ships_by_its_names():
    """A study's run or claims (core/deferred.py) pickles by module and attribute name, also
    after a call (not the imported function), names its module for the warm-up, and a fresh
    process that unpickles it imports that module on the first call only."""
    import pickle
    import subprocess
    import sys

    from empc_cli.core.engine import run_batch
    from empc_cli.core.runner import EXPERIMENTS

    exp = EXPERIMENTS["unobservable"]
    assert (exp.run.__module__, exp.claims.__module__) == (
        "empc_cli.studies.unobservable.run",
        "empc_cli.studies.unobservable.claims",
    )
    shipped = pickle.dumps((exp.claims, ()))
    ids = [claim.id for claim in exp.claims()]
    assert pickle.dumps((exp.claims, ())) == shipped  # the call cached nothing that ships
    [(ok, claims)] = run_batch([pickle.loads(shipped)])
    assert ok and [claim.id for claim in claims] == ids and claims is not exp.claims()
    code = (
        "import pickle, sys\n"
        f"fn, _ = pickle.loads({shipped!r})\n"
        f"before = {exp.claims.__module__!r} in sys.modules\n"
        "print(before, len(fn()), fn.__module__ in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.split() == ["False", str(len(ids)), "True"], out.stderr


def test_a_deferred_naming_a_missing_module_or_attribute_is_one_line():
    """A plug-in's Deferred naming a module or attribute it lacks: empc's one-line error
    naming it (exit code 2), not an ImportError's traceback; the callable it names works."""
    import pytest

    from empc_cli.core.deferred import Deferred
    from empc_cli.errors import EmpcError

    for module, name, missing in (
        ("empc_cli.studies.unobservable.nowhere", "run", "No module named"),
        ("empc_cli.studies.unobservable.claims", "NOPE", "has no attribute 'NOPE'"),
    ):
        with pytest.raises(EmpcError, match=f"{module}.{name} cannot be loaded: .*{missing}"):
            Deferred(module, name)()
    assert Deferred("empc_cli.studies.unobservable.claims", "CLAIMS", list)()

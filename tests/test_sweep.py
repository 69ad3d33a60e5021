"""Sweep grid parsing, errors and a tiny parallel sweep that resumes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pandas as pd
import pytest
from distributed import Client

from empc_cli.core.config import spec_path
from empc_cli.core.engine import Engine
from empc_cli.core.runner import experiment, resolve_config
from empc_cli.core.sweep import (
    _read_rows,
    _TableWriter,
    auv_grid,
    grid,
    metric_row,
    parse_grid,
    parse_values,
    read_table,
    run_metrics_sweep,
    run_sweep,
    sweep_path,
    with_seeds,
)
from empc_cli.core.trace import read_trace
from empc_cli.errors import EmpcError
from tests.helpers import empc


def test_parse_values():
    assert parse_values("10:30:10") == [10.0, 20.0, 30.0]
    assert parse_values("20,50,100") == [20.0, 50.0, 100.0]
    assert parse_values("5:5:1") == [5.0]


@pytest.mark.parametrize("text", ["10:5:1", "1:2:0", "a:b:c", "1:2", "x,y"])
def test_malformed_ranges(text):
    with pytest.raises(EmpcError, match="malformed range"):
        parse_values(text)


def test_grid_is_the_product():
    points = auv_grid(["C1", "C4"], [20.0, 50.0, 100.0])
    assert len(points) == 6
    assert {"mpc.controller": "C4", "run.offset_m": 50.0} in points


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["sweep", "auv", "--controllers", "C9"], "unknown controller 'C9'"),
        (["sweep", "auv", "--offsets", "10:5:1"], "malformed range"),
        (["sweep", "auv", "--offsets", "-10,20"], "offsets must be positive"),
        (["sweep", "unobservable"], "no sweep defined"),
    ],
)
def test_sweep_bad_input(args, fragment):
    res = empc(*args)
    assert res.returncode == 2 and fragment in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def cluster():
    """One real 2-worker LocalCluster shared by the tests of this module."""
    with Engine(2) as engine:
        yield engine


def test_small_parallel_sweep_resumes(tmp_path, cluster):
    points = [{**p, "run.duration_s": 4.0} for p in auv_grid(["C1", "C5"], [20.0])]
    first = run_sweep("auv", points, tmp_path, cluster, None)
    assert [o.skipped for o in first] == [False, False]
    trace = read_trace(sweep_path(tmp_path, "auv", "C5-offset20"))
    assert trace.config["mpc"]["controller"] == "C5" and trace.steps == 20
    sweep_path(tmp_path, "auv", "C1-offset20").unlink()
    again = run_sweep("auv", points, tmp_path, cluster, None)
    assert sorted(o.skipped for o in again) == [False, True]


def _same_metrics(a: dict, b: dict) -> bool:
    """Equal bit for bit (repr: exact for floats, NaN equals NaN), wall-clock metrics aside."""
    wall = ("solve_time_s", "step_time_s")
    return {k: repr(v) for k, v in a.items() if not k.endswith(wall)} == {
        k: repr(v) for k, v in b.items() if not k.endswith(wall)
    }


def test_two_worker_cluster_matches_a_sequential_loop(tmp_path, cluster):
    """24 short runs on a real 2-worker LocalCluster give a plain loop's metrics, bit for bit."""
    points = [
        {**p, "run.duration_s": 3.0, "run.seed": seed}
        for p in auv_grid(["C1", "C4"], [20.0, 60.0, 100.0])
        for seed in range(4)
    ]
    outcomes = run_sweep("auv", points, tmp_path, cluster, None)
    assert len(outcomes) == 24 and not any(o.skipped for o in outcomes)
    exp = experiment("auv")
    for point in points:
        config = resolve_config("auv", point)
        loop = exp.run(config, None).metrics
        seed = point["run.seed"]
        swept = read_trace(sweep_path(tmp_path, "auv", exp.case_of(config), seed)).metrics
        assert _same_metrics(swept, loop)


def _dies_on_c5(name, point, config):
    """A task whose worker process dies on C5 points (a crashed worker, not an exception);
    in the test's own process (the engine's overlap runs tasks here while the cluster
    starts) it raises instead, so the test fails rather than killing pytest."""
    if point["mpc.controller"] == "C5":
        from distributed import get_worker

        try:
            get_worker()
        except ValueError:  # not on a Dask worker
            raise RuntimeError("the dying task ran in the test's own process") from None
        os._exit(1)
    return metric_row(name, point, config)


BROKEN = "broken"  # a valid config whose run raises: heave mass m - Z_wdot = 0 (singular)


def _short(controllers, seeds=2):
    points = [
        {
            "mpc.controller": "C1" if c == BROKEN else c,
            "plant.added_mass_heave_kg": 180.0 if c == BROKEN else -170.0,
            "run.offset_m": 20.0,
            "run.duration_s": 2.0,
        }
        for c in controllers
    ]
    return with_seeds(points, seeds)


def _broken(rows):
    return rows["plant.added_mass_heave_kg"] == 180.0


def test_metrics_table_failed_rows_and_resume(tmp_path, cluster):
    table = tmp_path / "auv.h5"
    points = _short(["C1", BROKEN, "C4"])
    assert run_metrics_sweep("auv", points, table, cluster, None, flush_every=2) == (6, 0, 2)
    rows = read_table(table)
    assert len(rows) == 6 and set(rows.columns) >= {"run.seed", "config_sha256", "wall_s"}
    bad = rows[_broken(rows)]
    assert (bad["status"] == "failed").all() and bad["error"].str.contains("mass").all()
    good = rows[rows["status"] == "ok"]
    assert len(good) == 4 and good["input_total_variation"].notna().all()
    # resume: only the failed rows run again, the finished ones are kept
    assert run_metrics_sweep("auv", points, table, cluster, None) == (2, 4, 2)
    assert len(read_table(table)) == 6


def test_killed_worker_is_a_failed_row(tmp_path, cluster):
    # a worker of the shared cluster dies (its nanny starts a new one; the tests above that
    # compare metrics have run, and a later one would get the restarted worker)
    table = tmp_path / "auv.h5"
    points = _short(["C1", "C5"], seeds=1)
    cluster.start(["auv"])  # up first: no task of this stream runs in this process
    ran, kept, failed = run_metrics_sweep("auv", points, table, cluster, None, task=_dies_on_c5)
    rows = read_table(table).set_index("mpc.controller")
    assert (ran, kept) == (2, 0) and failed >= 1
    assert rows.loc["C5", "status"] == "failed" and "Killed" in rows.loc["C5", "error"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--grid", "offset=10:5:1"], "malformed range"),
        (["--grid", "offset"], "malformed grid"),
        (["--grid", "speed_of_light=3"], "unknown key 'speed_of_light'"),
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--grid", "controller=C1,C99"], "'C99' must be one of"),
    ],
)
def test_grid_and_seed_errors(args, fragment, tmp_path):
    res = empc("sweep", "auv", *args, "--metrics-only", "--results", str(tmp_path))
    assert res.returncode == 2 and fragment in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_grid_keys_resolve_to_the_spec():
    axes = parse_grid("auv", ["controller=C1,C3", "offset=10:30:10", "run.seed=1,2"])
    assert axes == {
        "mpc.controller": ["C1", "C3"],
        "run.offset_m": [10.0, 20.0, 30.0],
        "run.seed": [1, 2],
    }
    assert len(with_seeds(grid(axes), 3)) == 36


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A Dask scheduler and one worker process started apart from empc (as on a cluster)."""
    info = tmp_path_factory.mktemp("dask") / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([*dask, "--port", "0", "--scheduler-file", str(info)], **QUIET)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        worker = [sys.executable, "-m", "distributed.cli.dask_worker", "--nthreads", "1"]
        procs.append(subprocess.Popen([*worker, "--scheduler-file", str(info)], **QUIET))
        address = json.loads(info.read_text())["address"]
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=30)


QUIET = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}


def test_sweep_on_a_separately_started_scheduler(tmp_path, scheduler):
    """--scheduler: the same rows as a sequential loop, from a cluster empc did not start."""
    table = tmp_path / "auv.h5"
    points = _short(["C1", "C4"])
    res = empc(
        "sweep", "auv", "--grid", "controller=C1,C4", "--grid", "offset=20",
        "--grid", "duration=2", "--seeds", "2", "--metrics-only", "--out", str(table),
        "--scheduler", scheduler, "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    rows = read_table(table)
    assert len(rows) == 4 and (rows["status"] == "ok").all()
    for point in points:
        loop = metric_row("auv", point, resolve_config("auv", point))
        sel = (rows["mpc.controller"] == point["mpc.controller"]) & (
            rows["run.seed"] == point["run.seed"]
        )
        (row,) = rows[sel].to_dict("records")
        metrics = {k: v for k, v in loop.items() if k not in ("wall_s",) and k not in point}
        assert _same_metrics({k: row[k] for k in metrics}, metrics)


def test_claims_on_a_separately_started_scheduler(tmp_path, scheduler, monkeypatch):
    """empc check --scheduler: seeded claims from runs on that cluster equal in-process ones."""
    from empc_cli.core import runner
    from empc_cli.report.ledger import evaluate_claims
    from empc_cli.studies.unobservable.claims import CLAIMS

    chosen = [c for c in CLAIMS if c.id == "unobs-ukf-beats-ekf"]  # EKF and UKF loops
    monkeypatch.setattr(runner, "claims", lambda experiments=None: chosen)
    with Engine(scheduler=scheduler) as remote, Engine(0) as local:
        (far,) = evaluate_claims(tmp_path / "remote", 3, remote, None)
        (near,) = evaluate_claims(tmp_path / "local", 3, local, None)
    assert far.seeds == near.seeds == 3
    assert (far.fraction, repr(far.value)) == (near.fraction, repr(near.value))
    assert len(list((tmp_path / "remote").rglob("*.h5"))) == 6  # written by the worker


def test_unreachable_scheduler_is_one_line(tmp_path):
    res = empc(
        "sweep", "auv", "--grid", "offset=20", "--metrics-only", "--out", str(tmp_path / "t.h5"),
        "--scheduler", "tcp://127.0.0.1:9", "--quiet",
    )  # fmt: skip
    assert res.returncode == 2 and "cannot reach the Dask scheduler" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_metric_columns_survive_failed_rows_written_first(tmp_path):
    """Rows that failed (no metrics) flushed before any run succeeded keep no column from
    the later rows out of the table: the table is rewritten with the union of columns."""
    points = _short([BROKEN, "C1"], seeds=2)  # its runs raise
    rows = [metric_row("auv", p, resolve_config("auv", p)) for p in points]
    writer = _TableWriter(tmp_path / "t.h5", ["mpc.controller", "run.seed"])
    for batch in (rows[:2], rows[2:]):  # the failed rows first, as a fast failure comes back
        writer.rows = list(batch)
        writer.flush()
    table = read_table(tmp_path / "t.h5")
    assert list(table["status"]) == ["failed", "failed", "ok", "ok"]
    assert table.loc[2:, "input_total_variation"].notna().all()
    # resume from the file: a new writer appends rows with the same columns
    again = _TableWriter(tmp_path / "t.h5", ["mpc.controller", "run.seed"])
    again.rows = [rows[2]]
    again.flush()
    assert len(_read_rows(tmp_path / "t.h5")) == 5


def test_failed_rows_fit_after_ok_rows_written_first(tmp_path):
    """Text columns have fixed widths: a "failed" status and its error fit a table whose
    first rows were "ok" with empty errors (pandas would size them by those first rows),
    and a table written with first-row widths is rewritten, not crashed, on resume."""
    points = _short(["C1", BROKEN], seeds=2)
    rows = [metric_row("auv", p, resolve_config("auv", p)) for p in points]
    ok = [r for r in rows if r["status"] == "ok"]
    bad = [r for r in rows if r["status"] != "ok"]
    writer = _TableWriter(tmp_path / "t.h5", ["mpc.controller", "run.seed"])
    for batch in (ok, bad):  # the ok rows first, as when a sweep's first runs succeed
        writer.rows = list(batch)
        writer.flush()
    table = read_table(tmp_path / "t.h5")
    assert list(table["status"]) == ["ok", "ok", "failed", "failed"]
    assert table.loc[2:, "error"].str.contains("mass").all()
    legacy = tmp_path / "legacy.h5"  # widths from its first rows, as before the fix
    pd.DataFrame(ok).to_hdf(legacy, key="runs", format="table", index=False)
    again = _TableWriter(legacy, ["mpc.controller", "run.seed"])
    again.rows = list(bad)
    again.flush()
    assert list(read_table(legacy)["status"]) == ["ok", "ok", "failed", "failed"]


def test_default_engine_runs_little_work_in_process_without_a_cluster():
    # below the measured break-even no LocalCluster is started (the engine's cost model)
    from empc_cli.core import engine as engine_module

    pids: list[int] = []
    said: list[str] = []
    with Engine(say=said.append) as engine:
        engine.map(os.getpid, [()] * 7, lambda i, f: pids.append(f.result()), cost=0.1)
        assert engine._client is None
        assert engine.on_workers(7, 7 * 0.1) is False  # said once, not again
        workers = engine.local_workers()
        heavy = 1000 * engine_module.CLUSTER_START_S
        pays = workers > 1 and engine_module.cluster_seconds(heavy, 100, workers) < heavy
        assert engine.on_workers(100, heavy) is pays  # a choice, no cluster started
        assert engine._client is None
    assert pids == [os.getpid()] * 7
    assert len(said) == 2 and said[0].startswith("engine: in this process: 7 tasks")
    assert ("a local Dask cluster" in said[1]) is pays


def test_one_stream_runs_the_dearest_task_first():
    # Engine.run: different calls in one stream, dearest first (stable for equal costs)
    from empc_cli.core.engine import Task

    order: list[str] = []
    tasks = [
        Task(str, (name,), lambda f: order.append(f.result()), cost)
        for name, cost in (("cheap", 1.0), ("dear", 9.0), ("tie-a", 5.0), ("tie-b", 5.0))
    ]
    with Engine(workers=0) as engine:
        engine.run(tasks)
    assert order == ["dear", "tie-a", "tie-b", "cheap"]


def test_resolved_configs_are_copies_and_follow_an_edited_spec(tmp_path):
    spec = tmp_path / "pbr.toml"
    spec.write_text(spec_path("pbr").read_text())
    first = resolve_config("pbr", {"run.seed": 3}, spec)
    first["run"]["seed"] = 99  # a caller's edit must not reach the next caller
    assert resolve_config("pbr", {"run.seed": 3}, spec)["run"]["seed"] == 3
    spec.write_text(spec.read_text().replace("dt_h = ", "dt_h = 0.25 # was ", 1))
    assert resolve_config("pbr", {"run.seed": 3}, spec)["run"]["dt_h"] == 0.25
    assert resolve_config("pbr", {"run.seed": 3})["run"]["dt_h"] == 0.5


def test_a_ctrl_c_inside_compiled_code_stops_the_sweep_instead_of_failing_a_row(monkeypatch):
    """A SIGINT that trips inside compiled code surfaces as another exception raised from
    the KeyboardInterrupt (a SystemError): metric_row must re-raise it, not write a failed
    row and go on (the sweep then ignored the Ctrl-C and ended with exit 0)."""
    import empc_cli.core.sweep as sweep

    def run(config, out):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("a compiled function returned with an error set") from exc

    monkeypatch.setattr(sweep, "experiment", lambda name: type("E", (), {"run": staticmethod(run)}))
    with pytest.raises(SystemError):
        sweep.metric_row("auv", {"mpc.controller": "C1"}, {})

    def broken(config, out):
        raise ValueError("singular")

    monkeypatch.setattr(sweep, "experiment", lambda n: type("E", (), {"run": staticmethod(broken)}))
    assert sweep.metric_row("auv", {"mpc.controller": "C1"}, {})["status"] == "failed"

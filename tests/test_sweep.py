"""Sweep grid parsing, errors and a tiny parallel sweep that resumes."""

from __future__ import annotations

import os

import pytest

from empc_cli.core.trace import read_trace
from empc_cli.errors import EmpcError
from empc_cli.runs import experiment, resolve_config
from empc_cli.runs.sweep import (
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
from tests.test_cli import empc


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


def test_small_parallel_sweep_resumes(tmp_path):
    points = [{**p, "run.duration_s": 4.0} for p in auv_grid(["C1", "C5"], [20.0])]
    first = run_sweep("auv", points, tmp_path, 2, None)
    assert [o.skipped for o in first] == [False, False]
    trace = read_trace(sweep_path(tmp_path, "auv", "C5-offset20"))
    assert trace.config["mpc"]["controller"] == "C5" and trace.steps == 20
    sweep_path(tmp_path, "auv", "C1-offset20").unlink()
    again = run_sweep("auv", points, tmp_path, 2, None)
    assert sorted(o.skipped for o in again) == [False, True]


def test_two_worker_cluster_matches_a_sequential_loop(tmp_path):
    """24 short runs on a real 2-worker LocalCluster give a plain loop's metrics, bit for bit."""
    points = [
        {**p, "run.duration_s": 3.0, "run.seed": seed}
        for p in auv_grid(["C1", "C4"], [20.0, 60.0, 100.0])
        for seed in range(4)
    ]
    outcomes = run_sweep("auv", points, tmp_path, 2, None)
    assert len(outcomes) == 24 and not any(o.skipped for o in outcomes)
    exp = experiment("auv")
    for point in points:
        config = resolve_config("auv", point)
        loop = exp.run(config, None).metrics
        seed = point["run.seed"]
        swept = read_trace(sweep_path(tmp_path, "auv", exp.case_of(config), seed)).metrics
        wall = {k for k in loop if k.endswith(("solve_time_s", "step_time_s"))}
        # repr: exact for floats (bit for bit) and equal for NaN
        assert {k: repr(v) for k, v in swept.items() if k not in wall} == {
            k: repr(v) for k, v in loop.items() if k not in wall
        }


def _dies_on_c5(name, point):
    """A task whose worker process dies on C5 points (a crashed worker, not an exception)."""
    if point["mpc.controller"] == "C5":
        os._exit(1)
    return metric_row(name, point)


def _short(controllers, seeds=2):
    axes = {"mpc.controller": controllers, "run.offset_m": [20.0], "run.duration_s": [2.0]}
    return with_seeds(grid(axes), seeds)


def test_metrics_table_failed_rows_and_resume(tmp_path):
    table = tmp_path / "auv.h5"
    points = _short(["C1", "C9", "C4"])
    assert run_metrics_sweep("auv", points, table, 2, None, flush_every=2) == (6, 0, 2)
    rows = read_table(table)
    assert len(rows) == 6 and set(rows.columns) >= {"run.seed", "config_sha256", "wall_s"}
    bad = rows[rows["mpc.controller"] == "C9"]
    assert (bad["status"] == "failed").all() and bad["error"].str.contains("C9").all()
    good = rows[rows["status"] == "ok"]
    assert len(good) == 4 and good["input_total_variation"].notna().all()
    # resume: only the failed rows run again, the finished ones are kept
    assert run_metrics_sweep("auv", points, table, 2, None) == (2, 4, 2)
    assert len(read_table(table)) == 6


def test_killed_worker_is_a_failed_row(tmp_path):
    table = tmp_path / "auv.h5"
    points = _short(["C1", "C5"], seeds=1)
    ran, kept, failed = run_metrics_sweep("auv", points, table, 2, None, task=_dies_on_c5)
    rows = read_table(table).set_index("mpc.controller")
    assert (ran, kept) == (2, 0) and failed >= 1
    assert rows.loc["C5", "status"] == "failed" and "Killed" in rows.loc["C5", "error"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--grid", "offset=10:5:1"], "malformed range"),
        (["--grid", "offset"], "malformed grid"),
        (["--grid", "speed_of_light=3"], "unknown grid key 'speed_of_light'"),
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--grid", "controller=C1,C99"], "unknown controller 'C99'"),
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

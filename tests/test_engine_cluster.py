"""The engine on real clusters: a scheduler and two workers started apart from empc (as on
a cluster) give the rows of a run in this process; a worker killed mid-sweep loses its own
batch only, as failed rows that the next call reruns."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from empc_cli.core.engine import Engine, Task, TaskQueue, batch_seconds
from empc_cli.core.sweep import read_table, run_metrics_sweep
from tests.helpers import empc, sigint_as_at_a_terminal

ROOT = Path(__file__).resolve().parents[1]
QUIET = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
WALLCLOCK = ("wall_s", "solve_time_s", "step_time_s")


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def two_worker_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker tcp://...`` processes, as on a cluster;
    skipped when no local port can be opened or the cluster does not come up."""
    try:
        port = _free_port()
    except OSError as exc:
        pytest.skip(f"cannot open a local port: {exc}")
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    info = tmp_path / "scheduler.json"
    scheduler = [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port)]
    scheduler += ["--dashboard-address", ":0", "--scheduler-file", str(info)]
    procs = [subprocess.Popen(scheduler, cwd=ROOT, **QUIET)]
    try:
        deadline = time.monotonic() + 30
        while not info.exists() and time.monotonic() < deadline:
            if procs[0].poll() is not None:
                pytest.skip("the Dask scheduler did not start (port taken or refused)")
            time.sleep(0.1)
        if not info.exists():
            pytest.skip("the Dask scheduler did not come up within 30 s")
        assert json.loads(info.read_text())["address"] == address
        worker = [*dask, "worker", address, "--nthreads", "1", "--no-dashboard"]
        procs += [subprocess.Popen(worker, cwd=ROOT, **QUIET) for _ in range(2)]
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in procs:
            proc.kill()  # nothing of theirs is kept: no graceful shutdown to wait for
            proc.wait(timeout=30)


def _rows(table: Path) -> dict[str, dict]:
    frame = read_table(table)
    return {
        row["config_sha256"]: {k: repr(v) for k, v in row.items() if not k.endswith(WALLCLOCK)}
        for row in frame.to_dict("records")
    }


def test_separately_started_scheduler_and_two_workers_give_the_in_process_rows(
    tmp_path, two_worker_cluster
):
    # 4 C7 runs of 0.37 s expected: two batches (3 runs and 1), one per worker
    grid = ["--grid", "controller=C7", "--grid", "offset=20,60"]
    args = ["sweep", "auv", *grid, "--seeds", "2", "--metrics-only"]
    far, near = tmp_path / "far.h5", tmp_path / "near.h5"
    res = empc(*args, "--out", str(far), "--scheduler", two_worker_cluster)
    assert res.returncode == 0, res.stderr
    assert f"engine: the Dask scheduler {two_worker_cluster}" in res.stderr
    res = empc(*args, "--out", str(near), "--workers", "0", "--quiet")
    assert res.returncode == 0 and res.stderr == "", res.stderr
    rows = _rows(far)
    assert len(rows) == 4 and all(r["status"] == "'ok'" for r in rows.values())
    assert rows == _rows(near)  # every column, bit for bit (repr), wall clocks aside
    from distributed import Client

    with Client(two_worker_cluster, timeout="30s") as client:
        ran = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert len(ran) == 2 and all(count >= 1 for count in ran.values())  # both workers ran


ROWS_SEEN = "EMPC_TEST_ROWS_SEEN"  # a folder where each row says when it starts and ends


def slow_row(name: str, point: dict, config: dict) -> dict:
    """A sweep row without a run: a fixed sleep, between a start and an end marker file (the
    process that runs it, by pid), so the test sees which worker is mid-batch."""
    from empc_cli.core.config import config_sha256

    seen = Path(os.environ[ROWS_SEEN])
    (seen / f"{point['run.seed']}.start").write_text(str(os.getpid()))
    time.sleep(0.15)
    (seen / f"{point['run.seed']}.end").write_text(str(os.getpid()))
    return {**point, "config_sha256": config_sha256(config), "status": "ok", "error": ""}


ROW_COST_S = 0.25  # expected seconds given to each row: four rows per 1 s batch


def running_row_pid(seen: Path, timeout_s: float = 60.0) -> int:
    """The process of a row that has started and not ended (a worker mid-batch), waited for
    by its marker files."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for start in sorted(seen.glob("*.start")):
            if not start.with_suffix(".end").exists() and start.read_text():
                return int(start.read_text())
        time.sleep(0.005)
    raise AssertionError(f"no row running within {timeout_s:g} s")


class KillOnRow:
    """A progress bar that kills a worker's process (SIGKILL) once ``at`` rows are done,
    when that worker is seen mid-row (its batch then lost)."""

    def __init__(self, seen: Path, at: int) -> None:
        self.seen, self.at, self.done, self.killed = seen, at, 0, None

    def add_task(self, label: str, total: int) -> int:
        return 0

    def advance(self, bar: int, count: int = 1) -> None:
        self.done += count
        if self.done >= self.at and self.killed is None:
            self.killed = running_row_pid(self.seen)
            os.kill(self.killed, signal.SIGKILL)


def test_killed_worker_loses_its_own_batch_and_the_next_call_reruns_it(tmp_path, monkeypatch):
    points = [{"run.seed": s} for s in range(32)]
    table, seen = tmp_path / "t.h5", tmp_path / "rows"
    seen.mkdir()
    monkeypatch.setenv(ROWS_SEEN, str(seen))  # before the cluster starts: its workers see it
    rows_per_batch = len(
        TaskQueue([Task(str, (), print, ROW_COST_S)] * 32).take_batch(batch_seconds(2), 2)
    )  # how the engine cuts this sweep: 4 rows of 0.25 s per task (fewer at the end)
    with Engine(2) as engine:
        engine.client.wait_for_workers(2)  # up: no row runs in this process
        workers = set(engine.client.run(os.getpid).values())
        bar = KillOnRow(seen, at=2 * rows_per_batch)
        ran, kept, failed = run_metrics_sweep(
            "receding", points, table, engine, bar, task=slow_row, flush_every=1,
            cost=lambda name, config: ROW_COST_S,
        )  # fmt: skip
    assert bar.killed in workers
    rows = read_table(table)
    assert (ran, kept) == (32, 0) and len(rows) == 32  # every row arrived, ok or failed
    lost = rows[rows["status"] == "failed"]
    assert 1 <= failed == len(lost) <= rows_per_batch  # the killed worker's batch only
    assert lost["error"].str.contains("KilledWorker").all()
    again = run_metrics_sweep(
        "receding", points, table, Engine(0), None, task=slow_row,
        cost=lambda name, config: ROW_COST_S,
    )  # fmt: skip
    assert again == (failed, 32 - failed, 0)  # only the lost rows run again
    final = read_table(table)
    assert len(final) == 32 and (final["status"] == "ok").all()
    assert sorted(final["run.seed"]) == list(range(32))


def test_ctrl_c_stops_a_sweep_on_local_workers(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) while the runs are on a
    local cluster: this process stops (one line, exit 130) and takes its workers down; the
    workers themselves ignore it; batches do not make it wait for the rest of the sweep."""
    table = tmp_path / "t.h5"
    args = ["sweep", "auv", "--grid", "controller=C7", "--grid", "offset=10:160:10"]
    args += ["--seeds", "12", "--metrics-only", "--out", str(table), "--workers", "2"]
    marker = f"EMPC_TEST_CTRL_C={os.getpid()}-{time.time_ns()}"  # in every process it starts
    env = {**os.environ, "PYTHONPATH": str(ROOT), marker.split("=")[0]: marker.split("=")[1]}
    proc = subprocess.Popen(
        [sys.executable, "-m", "empc_cli", *args],
        cwd=ROOT, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=sigint_as_at_a_terminal,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()  # the engine's choice: the cluster is about to start
    assert "engine: a local Dask cluster of 2 workers" in line, line
    time.sleep(8)  # up, warm and into its 192 runs (~60 s of work in one process)
    started = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "empc: interrupted"
    assert time.monotonic() - started < 20  # not the rest of the sweep
    deadline = time.monotonic() + 10
    while (left := _processes_with(marker)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert left == [], "the cluster's processes outlived the command"


def _processes_with(variable: str) -> list[int]:
    """The processes whose environment holds ``variable`` (NAME=VALUE), by /proc (Linux)."""
    if not Path("/proc/self/environ").exists():
        return []
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and variable.encode() in (entry / "environ").read_bytes():
                pids.append(int(entry.name))
        except OSError:  # ended meanwhile, or not ours
            pass
    return pids


def pid_after_a_pause(i: int, client_pid: int) -> tuple[int, int]:
    """Task ``i``'s index and the process it ran in; 0.1 s in the client's process only."""
    if os.getpid() == client_pid:
        time.sleep(0.1)
    return i, os.getpid()


def test_the_client_runs_tasks_while_the_local_cluster_starts_then_the_workers_the_rest():
    """Overlap: the first (dearest) tasks run in this process until the workers are up and
    warm, the rest on the workers; each task delivered once, in queue order here."""
    import multiprocessing.forkserver

    preload = list(multiprocessing.forkserver._forkserver._preload_modules)
    here, got = os.getpid(), {}
    tasks = [
        Task(pid_after_a_pause, (i, here), lambda f: got.setdefault(*f.result()), 1.0 - i / 1e3)
        for i in range(400)
    ]
    with Engine(2) as engine:
        engine.run(tasks)
        workers = set(engine.client.run(os.getpid).values())
    assert sorted(got) == list(range(400))  # every task once
    ran_here = [i for i, pid in got.items() if pid == here]
    assert ran_here and ran_here == list(range(len(ran_here)))  # the front of the queue
    assert set(got.values()) - {here} <= workers and len(ran_here) < 400  # then the workers
    assert here not in workers  # the cluster runs in processes of its own
    # a library: this process's forkserver preload list is the caller's
    assert multiprocessing.forkserver._forkserver._preload_modules == preload


def environment_variable(name: str) -> str | None:
    """The variable in the process this runs in (``os.environ.get`` itself would ship the
    caller's mapping, pickled by value)."""
    return os.environ.get(name)


def test_a_local_cluster_leaves_the_callers_environment_and_forkserver_preload():
    """An API caller's process after a local cluster (api.sweep(workers=...)): os.environ as
    before (distributed's nannies, when they ran in this process, wrote OMP_NUM_THREADS=1,
    PYTHONHASHSEED, ... into it) and its forkserver preload, distributed's flag and the
    default start method (unset) as before; the workers had the one-thread variables."""
    import multiprocessing
    import multiprocessing.forkserver

    import distributed.utils

    from empc_cli.core.engine import dask_client

    environ = dict(os.environ)
    preload = list(multiprocessing.forkserver._forkserver._preload_modules)
    flag = getattr(distributed.utils, "_forkserver_preload_set", False)
    start_method = multiprocessing.get_start_method(allow_none=True)
    with dask_client(1, None) as client:
        assert client.submit(environment_variable, "OMP_NUM_THREADS").result() == "1"
    assert dict(os.environ) == environ
    assert multiprocessing.forkserver._forkserver._preload_modules == preload
    assert getattr(distributed.utils, "_forkserver_preload_set", False) == flag
    assert multiprocessing.get_start_method(allow_none=True) == start_method

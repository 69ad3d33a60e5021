"""Faults (issue 14): a full disk, two sweeps writing one table, a sweep killed mid-append,
stale temporary files of dead runs."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from empc_cli.core import files
from empc_cli.core.engine import Engine
from empc_cli.core.files import atomic_write, remove_stale_tmp
from empc_cli.core.sweep import _read_rows, read_table, run_metrics_sweep, table_files
from empc_cli.errors import EmpcError
from tests.helpers import sigint_as_at_a_terminal
from tests.test_bad_inputs import run_cli

ROOT = Path(__file__).resolve().parent.parent


def fake_row(name: str, point: dict, config: dict) -> dict:
    """A sweep row without a run (the table mechanics are under test, not the runs)."""
    from empc_cli.core.config import config_sha256

    time.sleep(0.01)
    return {**point, "config_sha256": config_sha256(config), "status": "ok", "error": ""}


def write_rows(table: str, first: int, count: int, delay_s: float = 0.0) -> None:
    """One sweep writer: receding-horizon points run.seed = first..first+count-1, one
    locked append per row (used in subprocesses by the tests below)."""

    def task(name: str, point: dict, config: dict) -> dict:
        time.sleep(delay_s)
        return fake_row(name, point, config)

    points = [{"run.seed": s} for s in range(first, first + count)]
    run_metrics_sweep("receding", points, Path(table), Engine(0), None, task, flush_every=1)


def _writer(table: Path, first: int, count: int, delay_s: float = 0.0) -> subprocess.Popen:
    call = f"write_rows({str(table)!r}, {first}, {count}, {delay_s})"
    code = f"from tests.test_reliability import write_rows; {call}"
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stderr=subprocess.PIPE)


def test_two_writers_lose_no_row(tmp_path):
    table = tmp_path / "t.h5"
    writers = [_writer(table, 0, 20), _writer(table, 1000, 20)]
    for w in writers:
        assert w.wait(timeout=120) == 0, w.stderr.read()
    rows = _read_rows(table)  # every row of every chunk
    assert sorted(rows["run.seed"]) == [*range(20), *range(1000, 1020)]
    assert rows["config_sha256"].is_unique


def test_sweep_killed_mid_append_resumes_without_loss(tmp_path):
    table = tmp_path / "t.h5"
    writer = _writer(table, 0, 60, delay_s=0.05)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if table.exists() and len(read_table(table)) >= 5:
            break
        time.sleep(0.05)
    os.kill(writer.pid, signal.SIGKILL)
    writer.wait()
    kept = read_table(table)  # a complete table: the last append or the one before
    assert 5 <= len(kept) < 60 and set(kept["status"]) == {"ok"}
    following = int(table_files(table)[-1].stem.split("-")[1]) + 1  # the next chunk's number
    stale = table / f".part-{following:06d}.h5.{writer.pid}.tmp.h5"
    stale.write_bytes(b"partial")  # as if killed between write and rename
    write_rows(str(table), 0, 60)  # resume: only the missing rows run
    rows = _read_rows(table)
    assert sorted(rows["run.seed"]) == list(range(60))  # no loss, no phantom, no duplicate
    assert not stale.exists()


def test_stale_tmp_of_a_dead_run_is_removed_on_the_next_write(tmp_path):
    target = tmp_path / "run.h5"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()  # fmt: skip
    stale = tmp_path / f".run.h5.{dead}.tmp.h5"
    alive = tmp_path / f".run.h5.{os.getppid()}.tmp.h5"  # a live writer's file is kept
    stale.write_bytes(b"x")
    alive.write_bytes(b"x")
    other = tmp_path / f".run.h5x.{dead}.tmp.h5"  # another file's
    other.write_bytes(b"x")
    assert remove_stale_tmp(target) == [stale]
    atomic_write(target, b"data")
    assert alive.exists() and other.exists() and target.read_bytes() == b"data"
    bracket = tmp_path / "run[1]*.h5"  # a name's [ and * are its characters, not a pattern
    stale = tmp_path / f".run[1]*.h5.{dead}.tmp.h5"
    stale.write_bytes(b"x")
    assert remove_stale_tmp(bracket) == [stale]


def test_injected_disk_full_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "x.csv"
    target.write_text("old\n")

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(
        EmpcError, match=r"cannot write .*x.csv: No space left on device \(.* MiB free"
    ):
        atomic_write(target, b"new\n" * 1000)
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]


@pytest.fixture
def full_disk(tmp_path):
    """A 1 MiB tmpfs filled to the last byte (root only; skipped otherwise)."""
    mount = tmp_path / "mnt"
    mount.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)],
                         capture_output=True, text=True)  # fmt: skip
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip() or res.returncode}")
    try:
        (mount / "sweeps").mkdir()
        try:
            with open(mount / "filler", "wb") as fh:
                while True:
                    fh.write(b"\0" * 4096)
                    fh.flush()
        except OSError:
            pass
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_full_disk_trace_export_and_table(full_disk):
    trace = full_disk / "o.h5"
    res = subprocess.run(
        [sys.executable, "-m", "empc_cli", "run", "unobservable", "--filter", "ekf",
         "--steps", "20", "--out", str(trace), "--quiet"],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 2, res.stderr  # not a traceback, not a segfault (rc 139)
    assert "No space left on device" in res.stderr and "MiB free" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    code, _, err = run_cli(["data", "export", "pbr", "--out", str(full_disk / "d.csv")])
    assert code == 2 and "cannot write" in err
    with pytest.raises(EmpcError, match="No space left"):
        write_rows(str(full_disk / "sweeps" / "t.h5"), 0, 3)
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler", "sweeps"]
    assert not any((full_disk / "sweeps").glob("*.h5"))


@pytest.mark.parametrize(
    "values",
    [
        {"x": np.ones(3), "cost": float("nan")},
        {"P": np.array([[1.0, np.inf]])},
        {"cost": np.int64(3), "x_hat": np.array([-np.inf])},
        {"x": np.array([np.inf]), "u": np.array([-np.inf])},  # inf - inf: the sum is NaN
        {"cost": [1.0, float("nan")]},
    ],
)
def test_guard_finite_names_the_non_finite_value(values: dict[str, object]) -> None:
    from empc_cli.core.loop import _guard_finite
    from empc_cli.errors import RunFailed

    with pytest.raises(RunFailed, match="non-finite"):
        _guard_finite(7, **values)


def test_guard_finite_passes_finite_values_whose_sum_overflows() -> None:
    from empc_cli.core.loop import _guard_finite

    with np.errstate(over="ignore"):
        _guard_finite(7, x=np.full(3, 1e308), cost=2, u=[1.0])


def test_a_diverging_run_stops_with_the_guard_and_no_numpy_warning() -> None:
    import warnings

    from empc_cli.core.loop import simulate
    from empc_cli.errors import RunFailed

    class CubingPlant:  # x^3 overflows to inf from 1e200 on the first step
        def measure(self, x, k, rng):
            return x

        def step(self, x, u, k, rng):
            return x**3

    class ZeroInput:
        def control(self, x_hat, k):
            return np.zeros(1), {}

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(RunFailed, match="non-finite x at step 1"):
            simulate(CubingPlant(), ZeroInput(), np.array([1e200]), 5, np.random.default_rng(0))
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]


# ---- issue 29: interrupts, standard streams, the scheduler, the guarded door ----


def _empc_process(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), **kwargs.pop("env", {})}
    return subprocess.Popen(
        [sys.executable, "-m", "empc_cli", *args],
        cwd=kwargs.pop("cwd", ROOT),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: the SIGINT a terminal would send
        preexec_fn=sigint_as_at_a_terminal,
        **kwargs,
    )


@pytest.mark.parametrize("delay_s", [1.0, 3.0])  # in the imports (under load) / in the run
def test_ctrl_c_is_one_line_exit_130_and_nothing_partial(tmp_path, delay_s):
    """Ctrl-C (SIGINT to the process group) during the imports or inside the section 5.4
    NMPC's compiled cost (the UKF case): one line, exit 130, no trace and no temporary file."""
    out = tmp_path / "u.h5"
    proc = _empc_process(
        "run", "unobservable", "--filter", "ukf", "--steps", "50000", "--out", str(out), "--quiet"
    )  # 5000 steps ended before the 3 s signal once the section 5.4 NMPC got ~2x faster
    time.sleep(delay_s)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip() == "empc: interrupted"
    assert list(tmp_path.iterdir()) == []


def test_local_cluster_processes_are_apart_from_a_ctrl_c():
    """The local Dask cluster's processes run in a session of their own and ignore SIGINT,
    so a Ctrl-C at the terminal reaches only this process (which then ends the cluster);
    this process's own SIGINT handling is untouched."""
    from empc_cli.core.engine import Engine

    if not Path("/proc/self/status").exists():
        pytest.skip("reads /proc (Linux)")
    handler = signal.getsignal(signal.SIGINT)
    with Engine(2) as engine:
        pids = list(engine.client.run(os.getpid).values())
        for pid in pids:
            assert os.getsid(pid) != os.getsid(0)
            lines = Path(f"/proc/{pid}/status").read_text().splitlines()
            (mask,) = [line.split()[1] for line in lines if line.startswith("SigIgn:")]
            assert int(mask, 16) & (1 << (signal.SIGINT - 1)), pid
    assert len(pids) == 2 and signal.getsignal(signal.SIGINT) is handler


def test_closed_or_full_stdout_is_an_error():
    closed = subprocess.run(
        ["sh", "-c", f"exec {sys.executable} -m empc_cli list >&-"],
        capture_output=False, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert (
        closed.returncode == 2 and closed.stderr.strip() == "empc: error: standard output is closed"
    )
    with open("/dev/full", "w") as full:
        res = subprocess.run(
            [sys.executable, "-m", "empc_cli", "list"], stdout=full, stderr=subprocess.PIPE,
            text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
        )  # fmt: skip
    assert res.returncode == 2 and "No space left on device" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_ascii_terminal_and_a_non_ascii_path(tmp_path):
    folder = tmp_path / "résultats"
    proc = _empc_process(
        "run", "unobservable", "--filter", "ekf", "--steps", "3",
        "--out", str(folder / "o.h5"), env={"PYTHONIOENCODING": "ascii"},
    )  # fmt: skip
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "o.h5" in out and "Traceback" not in err and (folder / "o.h5").is_file()


def test_completion_install_into_an_unwritable_home():
    proc = _empc_process("--install-completion", "bash", env={"HOME": "/proc", "SHELL": "bash"})
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and err.startswith("empc: error: ") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


def test_scheduler_that_accepts_and_never_answers(monkeypatch):
    """A port that accepts connections and sends nothing is an error within the timeout,
    not a hang (the timeout shortened here; 10 s in use)."""
    import socket
    import threading

    from empc_cli.core import engine

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    accepted: list[socket.socket] = []
    thread = threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True)
    thread.start()
    monkeypatch.setattr(engine, "SCHEDULER_TIMEOUT_S", 0.5)
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    with pytest.raises(EmpcError, match="did not answer within 0.5 s"):
        engine._scheduler_answers(address)
    server.close()
    with pytest.raises(EmpcError, match="cannot reach"):
        engine._scheduler_answers(address)  # closed now: refused


def test_reads_refuse_what_is_not_a_regular_file(tmp_path):
    """FIFOs, devices and directories are refused from their stat, before any open (a FIFO
    without a writer would block an open for reading); too large files before reading."""
    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    for path, kind in (
        (fifo, "FIFO"),
        (Path("/dev/zero"), "character device"),
        (tmp_path, "directory"),
    ):
        with pytest.raises(EmpcError, match=kind):
            files.read_bytes(path, "spec", 2**20)
    big = tmp_path / "big"
    big.write_bytes(b"x" * 2000)
    with pytest.raises(EmpcError, match="more than the limit"):
        files.read_bytes(big, "spec", 1000)
    for bad in ("../x", "a/b", "..", ".hidden", "-x", "x" * 101, ""):
        with pytest.raises(EmpcError, match="must be letters"):
            files.safe_name(bad, "label")
    assert files.safe_name("x0.9-sd1-thesis-seed0", "label")


def test_report_out_on_a_full_disk_leaves_nothing(full_disk, tmp_path):
    from tests.test_bad_inputs import trace_in

    trace_in("receding")(tmp_path)
    code, _, err = run_cli(
        ["report", "--results", str(tmp_path / "res"), "--out", str(full_disk / "rep")]
    )
    assert code == 2 and "No space left on device" in err, err
    assert len(err.strip().splitlines()) == 1
    assert not any((full_disk / "rep").iterdir()) if (full_disk / "rep").exists() else True


def test_api_refuses_a_label_that_escapes_and_overrides_that_are_not_a_mapping(tmp_path):
    import empc_cli

    with pytest.raises(EmpcError, match="run.label = '../../x' must be letters"):
        empc_cli.run("pbr", "continuous-ekf", overrides={"run.label": "../../x"})
    with pytest.raises(EmpcError, match="overrides must be a dict"):
        empc_cli.run("receding", overrides=["controller.horizon", 3])  # type: ignore[arg-type]

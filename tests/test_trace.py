"""Trace contract empc-trace/1: round trip, strict reader, atomic writes."""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import signal
import time

import h5py
import numpy as np
import pytest

from empc_cli.core.config import config_sha256
from empc_cli.core.trace import (
    CHECKSUM_TAG,
    PER_STEP,
    SCHEMA,
    USERBLOCK,
    checksum_ok,
    read_trace,
    stored_config_sha256,
    write_trace,
)
from empc_cli.errors import EmpcError


def reseal(path):
    """Recompute the checksum of a trace edited in place (to test the checks behind it)."""
    import hashlib

    data = bytearray(path.read_bytes())
    digest = hashlib.sha256(memoryview(data)[USERBLOCK:]).hexdigest().encode()
    header = CHECKSUM_TAG + digest + b"\n"
    data[: len(header)] = header
    path.write_bytes(bytes(data))


def test_round_trip(tmp_path, short_unobservable_trace):
    tr = short_unobservable_trace
    path = write_trace(tmp_path / "t.h5", tr)
    back = read_trace(path)
    assert back.experiment == "unobservable" and back.case == "ukf"
    assert back.config == tr.config and back.seed == tr.seed
    assert back.config_sha256 == config_sha256(tr.config)
    for name in ("x", "u", "y", "x_hat"):
        np.testing.assert_array_equal(getattr(back, name).values, getattr(tr, name).values)
        assert getattr(back, name).names == getattr(tr, name).names
    np.testing.assert_array_equal(back.groups["estimator"]["P"], tr.groups["estimator"]["P"])
    assert back.metrics == pytest.approx(tr.metrics)
    with h5py.File(path) as h5:  # plain HDF5: readable without empc
        assert h5.attrs["schema"] == SCHEMA
        assert h5["x"].attrs["names"].tolist() == ["x"]
        assert h5["t"].attrs["units"] == "s"


def test_truncated_file_is_a_clear_error(tmp_path, short_unobservable_trace):
    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(EmpcError, match="does not match its checksum"):
        read_trace(path)
    assert stored_config_sha256(path) is None  # the skip check runs it again
    reseal(path)  # a truncated file that somehow matched its checksum: HDF5 refuses it
    with pytest.raises(EmpcError, match="not a readable HDF5 file"):
        read_trace(path)


@pytest.mark.parametrize("where", ["zeros", "flip", "empty"])
def test_torn_trace_is_detected(tmp_path, short_unobservable_trace, where):
    """What a power cut can leave after the rename when the data never reached the disk (the
    engine writes traces without fsync): zeroed blocks, a changed byte, an empty file."""
    path = write_trace(tmp_path / "t.h5", short_unobservable_trace, sync=False)
    assert checksum_ok(path)
    assert stored_config_sha256(path) == short_unobservable_trace.config_sha256
    data = bytearray(path.read_bytes())
    if where == "zeros":  # one 4 kB page of the data lost, the HDF5 metadata intact
        data[-8192:-4096] = bytes(4096)
    elif where == "flip":
        data[len(data) // 2] ^= 1
    else:
        data = bytearray()
    path.write_bytes(bytes(data))
    assert not checksum_ok(path)
    assert stored_config_sha256(path) is None
    with pytest.raises(EmpcError, match="does not match its checksum"):
        read_trace(path)


def test_trace_without_checksum_is_read(tmp_path, short_unobservable_trace):
    """A trace written before the checksum (no user block; it was fsynced) is still read."""
    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    legacy = tmp_path / "legacy.h5"
    with h5py.File(path) as src, h5py.File(legacy, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name)
    assert legacy.read_bytes().startswith(b"\x89HDF")
    assert checksum_ok(legacy)
    assert read_trace(legacy).metrics == pytest.approx(short_unobservable_trace.metrics)


def test_foreign_hdf5_names_the_missing_item(tmp_path):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as h5:
        h5["data"] = np.arange(3)
    with pytest.raises(EmpcError, match="not an empc trace"):
        read_trace(path)


def test_unknown_schema_and_tampered_config(tmp_path, short_unobservable_trace):
    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    with h5py.File(path, "r+") as h5:
        h5.attrs["config"] = h5.attrs["config"].replace('"steps":30', '"steps":31')
    with pytest.raises(EmpcError, match="does not match its checksum"):
        read_trace(path)
    reseal(path)
    with pytest.raises(EmpcError, match="config_sha256 does not match"):
        read_trace(path)
    with h5py.File(path, "r+") as h5:
        h5.attrs["schema"] = "empc-trace/99"
    reseal(path)
    with pytest.raises(EmpcError, match="unknown schema"):
        read_trace(path)


def test_missing_file(tmp_path):
    with pytest.raises(EmpcError, match="does not exist"):
        read_trace(tmp_path / "nope.h5")


def _slow_write(path, trace):
    import empc_cli.core.files as mod

    def stalling_replace(src, dst):  # stalls after the temporary file, before the rename
        time.sleep(60)

    mod.os.replace = stalling_replace
    write_trace(path, trace, sync=False)


def test_killed_write_leaves_no_complete_looking_file(tmp_path, short_unobservable_trace):
    target = tmp_path / "killed.h5"
    proc = mp.get_context("fork").Process(
        target=_slow_write, args=(target, short_unobservable_trace)
    )
    proc.start()
    deadline = time.time() + 20
    while not any(tmp_path.glob(".killed.h5.*.tmp.h5")) and time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.join()
    assert any(tmp_path.glob(".killed.h5.*.tmp.h5")), "the write never started"
    assert not target.exists()


def test_a_lazy_trace_reads_its_per_step_data_on_first_use(tmp_path, short_unobservable_trace):
    from empc_cli.core.trace import LazyTrace

    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    eager, lazy = read_trace(path), read_trace(path, lazy=True)
    assert isinstance(lazy, LazyTrace) and "t" not in vars(lazy)
    assert lazy.metrics == eager.metrics and lazy.config == eager.config
    assert "t" not in vars(lazy)  # header, config and metrics only, so far
    np.testing.assert_array_equal(lazy.x_hat.values, eager.x_hat.values)
    for name in PER_STEP:  # every per-step field, read now
        a, b = getattr(lazy, name), getattr(eager, name)
        assert pickle.dumps(a) == pickle.dumps(b), name
    with pytest.raises(ValueError, match="read-only"):
        lazy.u.values[0, 0] = 1.0  # one lazy trace serves several readers


def test_a_lazy_trace_reads_its_groups_only_when_they_are_used(tmp_path, short_unobservable_trace):
    """The root datasets and the groups are two parts: a claim that reads x and x_hat reads
    no group; the groups, read later, are the eager read's (and read-only), and a file
    replaced in between is refused."""
    from dataclasses import replace

    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    eager, lazy = read_trace(path), read_trace(path, lazy=True)
    assert eager.groups  # the case has groups to leave unread
    np.testing.assert_array_equal(lazy.x.values, eager.x.values)
    assert "groups" not in vars(lazy) and "extra" in vars(lazy)
    assert pickle.dumps(lazy.groups) == pickle.dumps(eager.groups)
    group = next(iter(lazy.groups.values()))
    with pytest.raises(ValueError, match="read-only"):
        next(iter(group.values()))[0] = 1.0
    other = read_trace(path, lazy=True)
    other.x  # noqa: B018
    write_trace(path, replace(short_unobservable_trace, created_utc=""))  # a rerun
    with pytest.raises(EmpcError, match="replaced"):
        other.groups  # noqa: B018


def test_a_lazy_trace_replaced_before_its_data_are_read_is_refused(
    tmp_path, short_unobservable_trace
):
    from dataclasses import replace

    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    lazy = read_trace(path, lazy=True)
    write_trace(path, replace(short_unobservable_trace, created_utc=""))  # a rerun
    with pytest.raises(EmpcError, match="replaced"):
        lazy.x  # noqa: B018


def test_a_lazy_traces_per_step_read_still_checks_the_file(tmp_path, short_unobservable_trace):
    """The per-step read does not validate the header again, but the file's checksum and
    its datasets still are: a byte altered after the header was read is refused."""
    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    lazy = read_trace(path, lazy=True)
    data = bytearray(path.read_bytes())
    data[-100] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(EmpcError, match="checksum"):
        lazy.x  # noqa: B018


def test_shared_reads_read_a_file_once(tmp_path, short_unobservable_trace):
    from empc_cli.core.trace import shared_reads

    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    with shared_reads():
        first = read_trace(path)
        assert read_trace(path, "unobservable") is first
        with pytest.raises(EmpcError, match="not 'auv'"):
            read_trace(path, "auv")
    assert read_trace(path) is not first  # outside the block: a fresh read


def test_shared_reads_are_this_threads_only(tmp_path, short_unobservable_trace):
    from concurrent.futures import ThreadPoolExecutor

    from empc_cli.core.trace import LazyTrace, shared_reads

    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    with shared_reads(), ThreadPoolExecutor(1) as other:
        assert isinstance(read_trace(path), LazyTrace)
        assert not isinstance(other.submit(read_trace, path).result(), LazyTrace)

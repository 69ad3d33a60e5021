"""Trace contract empc-trace/1: round trip, strict reader, atomic writes."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time

import h5py
import numpy as np
import pytest

from empc_cli.core.config import config_sha256
from empc_cli.core.trace import SCHEMA, read_trace, write_trace
from empc_cli.errors import EmpcError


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
    with pytest.raises(EmpcError, match="not a readable HDF5 file"):
        read_trace(path)


def test_foreign_hdf5_names_the_missing_item(tmp_path):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as h5:
        h5["data"] = np.arange(3)
    with pytest.raises(EmpcError, match="missing root attribute 'schema'"):
        read_trace(path)


def test_unknown_schema_and_tampered_config(tmp_path, short_unobservable_trace):
    path = write_trace(tmp_path / "t.h5", short_unobservable_trace)
    with h5py.File(path, "r+") as h5:
        h5.attrs["config"] = h5.attrs["config"].replace('"steps":30', '"steps":31')
    with pytest.raises(EmpcError, match="config_sha256 does not match"):
        read_trace(path)
    with h5py.File(path, "r+") as h5:
        h5.attrs["schema"] = "empc-trace/99"
    with pytest.raises(EmpcError, match="unknown schema"):
        read_trace(path)


def test_missing_file(tmp_path):
    with pytest.raises(EmpcError, match="does not exist"):
        read_trace(tmp_path / "nope.h5")


def _slow_write(path, trace):
    import empc_cli.core.files as mod

    def stalling_fsync(fd):  # stalls inside the write of the temporary file, before the rename
        time.sleep(60)

    mod.os.fsync = stalling_fsync
    write_trace(path, trace)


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

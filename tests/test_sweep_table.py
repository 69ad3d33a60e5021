"""Sweep tables as folders of chunk files: bounded memory whatever the table's size, no
chunk ever rewritten, an old single-file table read and continued, an interrupted
conversion read and finished."""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import pandas as pd

from empc_cli.core import sweep
from empc_cli.core.sweep import _legacy, _read_rows, _TableWriter, read_table, table_files


def fake_row(i: int) -> dict:
    """A cheap synthetic row shaped like a robustness row (no run)."""
    return {
        "run.seed": i,
        "config_sha256": f"{i:064x}",
        "status": "ok" if i % 7 else "failed",
        "error": "" if i % 7 else "ValueError: a synthetic failure",
        "wall_s": 0.001,
        "holds:a": 1.0,
        "value:a": i * 0.5,
    }


def _write(table: Path, first: int, count: int, stamps: dict[Path, tuple[int, int]]) -> int:
    """Rows first..first+count-1 through one writer, appended when it says so (as a sweep
    does); the (inode, mtime) of each chunk when it appears. Returns the traced peak bytes."""
    writer = _TableWriter(table, ["run.seed"])
    writer.finished()
    tracemalloc.start()
    try:
        for i in range(first, first + count):
            writer.add(fake_row(i))
            if writer.due(50) or i == first + count - 1:
                writer.flush()
                newest = table_files(table)[-1]
                info = newest.stat()
                stamps.setdefault(newest, (info.st_ino, info.st_mtime_ns))
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_stays_bounded_and_no_chunk_is_rewritten(tmp_path, monkeypatch):
    """10^4 rows (10^5 take ~30 s under tracemalloc: see bench_cluster.py's writer figure),
    with chunks capped at 100 rows so the cap, not the tenth-of-the-table rule, bounds them:
    ten times the rows must not take ten times the memory (the old writer read and rewrote
    the whole table on every append: its peak grew with the table, 9.4 MB against 1.5 MB;
    here the peaks are ~0.3-0.7 MB from 10^3 to 3 x 10^4 rows, allocator and cache noise)."""
    monkeypatch.setattr(sweep, "MAX_CHUNK_ROWS", 100)
    stamps: dict[Path, tuple[int, int]] = {}
    small = _write(tmp_path / "small.h5", 0, 1_000, {})
    table = tmp_path / "t.h5"
    large = _write(table, 0, 10_000, stamps)
    assert large < 3 * small, (small, large)
    tracemalloc.start()
    held = [fake_row(i) for i in range(10_000)]  # the table held whole, as rows
    whole = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert large < whole / 3, (large, whole)
    del held
    for chunk in table_files(table):  # each chunk as it was written: none rewritten
        info = chunk.stat()
        assert stamps[chunk] == (info.st_ino, info.st_mtime_ns), chunk.name
    assert len(table_files(table)) < 10_000 / 50  # few files: chunks grow to the cap
    rows = _read_rows(table)
    assert list(rows["run.seed"]) == list(range(10_000))  # every row once, in order
    assert (rows["status"] == "failed").sum() == len(range(0, 10_000, 7))


def test_old_single_file_table_reads_and_becomes_the_first_chunk(tmp_path):
    old = tmp_path / "t.h5"
    frame = pd.DataFrame([fake_row(i) for i in range(5)])
    frame.to_hdf(old, key="runs", format="table", index=False)  # as before chunk folders
    inode = old.stat().st_ino
    assert table_files(old) == [old] and len(read_table(old)) == 5
    writer = _TableWriter(old, ["run.seed"])
    assert len(writer.finished()) == 4  # row 0 failed
    writer.rows = [fake_row(i) for i in range(5, 8)]
    writer.flush()
    assert old.is_dir() and [p.name for p in table_files(old)] == [
        "part-000000.h5",
        "part-000001.h5",
    ]
    assert table_files(old)[0].stat().st_ino == inode  # moved in, not rewritten
    assert list(read_table(old)["run.seed"]) == list(range(8))
    assert sorted(p.name for p in tmp_path.iterdir()) == [".t.h5.lock", "t.h5"]


def test_conversion_killed_between_its_renames_loses_nothing(tmp_path):
    """A kill after the old file moved aside and before the new folder is renamed in: the
    readers read the old rows; the next writer puts it back and appends."""
    table = tmp_path / "t.h5"
    pd.DataFrame([fake_row(i) for i in range(1, 4)]).to_hdf(
        table, key="runs", format="table", index=False
    )
    stale = tmp_path / ".t.h5.999999.tmpdir"  # the dead writer's folder, half made
    stale.mkdir()
    os.link(table, stale / "part-000000.h5")
    os.rename(table, _legacy(table))
    assert not table.exists()
    assert list(read_table(table)["run.seed"]) == [1, 2, 3]
    writer = _TableWriter(table, ["run.seed"])
    assert len(writer.finished()) == 3
    writer.rows = [fake_row(i) for i in range(4, 6)]
    writer.flush()
    assert list(read_table(table)["run.seed"]) == [1, 2, 3, 4, 5]
    assert not stale.exists() and not _legacy(table).exists()


def test_a_failed_first_append_leaves_no_table(tmp_path, monkeypatch):
    from empc_cli.core import files
    from empc_cli.errors import EmpcError

    def full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    writer = _TableWriter(tmp_path / "t.h5", ["run.seed"])
    writer.rows = [fake_row(1)]
    try:
        writer.flush()
    except EmpcError as exc:
        assert "No space left" in str(exc)
    else:
        raise AssertionError("the append did not fail")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".t.h5.lock"]
    assert table_files(tmp_path / "t.h5") == []


def test_only_a_table_folder_is_taken_for_a_table(tmp_path):
    from empc_cli.core.sweep import check_table
    from empc_cli.errors import EmpcError

    table = tmp_path / "t.h5"
    writer = _TableWriter(table, ["run.seed"])
    writer.rows = [fake_row(1)]
    writer.flush()
    assert check_table(table) == table and check_table(tmp_path / "new.h5")
    for folder in (tmp_path / "empty", tmp_path):  # no chunk; a folder with other files
        folder.mkdir(exist_ok=True)
        try:
            check_table(folder)
        except EmpcError as exc:
            assert "is a directory" in str(exc)
        else:
            raise AssertionError(f"{folder} taken for a table")

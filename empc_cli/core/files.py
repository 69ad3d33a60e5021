"""Safe output files: path checks before a run, whole-file atomic writes, table locks.

Every file empc writes for a run (trace, sweep table, data CSV) is built in memory and
written by :func:`atomic_write` with ordinary I/O to ``.NAME.PID.tmp<suffix>`` in the target
folder and renamed over the target: the target is the old file or the new one, never a
partial one, whenever the process dies. Sweep tables, data CSVs and single-run traces are
also fsynced before the rename (and the folder after it), so they survive a power cut too;
the traces of the engine's batches are not (~10-25 ms per trace): each trace carries a
checksum of its bytes, so one torn by a power cut is detected and run again
(``empc_cli.core.trace``), and the engine syncs the file system when a batch ends. An
``OSError`` (disk full, read-only file system) becomes one line naming the path and the free
space. Temporary files left by a killed run (its PID no longer alive) are removed on the
next write of the same file.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from empc_cli.errors import EmpcError


def _existing_ancestor(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path(".")


def free_space(path: Path) -> str:
    """Free space of the file system that holds ``path`` (or its first existing parent)."""
    try:
        free = shutil.disk_usage(_existing_ancestor(Path(path).absolute())).free
    except OSError:
        return "free space unknown"
    return f"{free / 2**20:.1f} MiB free"


def write_error(path: Path, exc: OSError) -> EmpcError:
    reason = exc.strerror or str(exc)
    return EmpcError(f"cannot write {path}: {reason} ({free_space(path)} on its file system)")


def check_folder(path: Path, what: str) -> Path:
    """``path`` is a folder or can become one (no file in the way)."""
    ancestor = _existing_ancestor(Path(path))
    if not ancestor.is_dir():
        raise EmpcError(f"{what} {path}: {ancestor} is not a directory")
    return Path(path)


def check_output_file(path: Path, what: str = "--out") -> Path:
    """``path`` can be written as a file: not a folder, no file among its parents."""
    path = Path(path)
    if path.is_dir():
        raise EmpcError(f"{what} {path} is a directory (give a file name)")
    check_folder(path.parent, what)
    return path


def probe_writable(path: Path) -> None:
    """Create the folder of ``path`` and a probe file in it, so a read-only or missing
    location fails before a long run rather than at its end."""
    path = check_output_file(path)
    probe = path.with_name(f".{path.name}.{os.getpid()}.probe")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise write_error(path, exc) from None


def tmp_path(path: Path) -> Path:
    """This process's temporary file for ``path``: ``.NAME.PID.tmp<suffix>``."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_tmp(path: Path) -> list[Path]:
    """Remove the temporary files of ``path`` whose writer process is dead."""
    removed = []
    for tmp in path.parent.glob(f".{path.name}.*.tmp{path.suffix}"):
        pid = tmp.name[len(path.name) + 2 :].split(".", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def atomic_write(path: Path, data: bytes, sync: bool = True) -> Path:
    """Write ``data`` to ``path``: temporary file, fsync (``sync``), rename; never a partial
    target while the machine runs. With ``sync`` the file and the rename are on disk when
    this returns; without, the caller must detect a file torn by a power cut (a checksum)."""
    path = check_output_file(Path(path))
    tmp = tmp_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_tmp(path)
        with open(tmp, "wb") as fh:
            fh.write(data)
            if sync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
        if sync:
            folder = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(folder)  # the rename itself survives a power cut
            finally:
                os.close(folder)
    except OSError as exc:
        raise write_error(path, exc) from None
    finally:
        tmp.unlink(missing_ok=True)
    return path


@contextmanager
def locked(path: Path) -> Iterator[None]:
    """Exclusive lock (``fcntl.flock``) on ``.NAME.lock`` beside ``path`` while the block
    runs: writers of one file take turns; the kernel releases it when a process dies."""
    path = Path(path)
    lock = path.with_name(f".{path.name}.lock")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise write_error(lock, exc) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock

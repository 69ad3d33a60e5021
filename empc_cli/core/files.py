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

It is also the one door for the files empc reads (specs, data CSVs, traces) and the checks
of every output path: only regular files are opened (a FIFO, device or directory is refused
from its ``stat``, before any ``open``, so nothing blocks), a file larger than its limit is
refused before it is read, and a label or case name never holds a path separator or
``..``: a path built from them stays inside the folder it is built in
(docs/reliability.md).
"""

from __future__ import annotations

import fcntl
import os
import re
import shutil
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from empc_cli.errors import EmpcError

NAME_MAX = 255  # bytes of one path component (ext4, xfs, btrfs, tmpfs)
TMP_EXTRA = 32  # what tmp_path adds to a name: "." + ".PID.tmp" + the suffix
SPEC_MAX = 1 * 2**20  # bytes of a spec (the largest default spec is ~12 kB)
DATA_MAX = 256 * 2**20  # bytes of a --data CSV (10^6 rows of 7 columns is ~80 MB)
TRACE_MAX = 4 * 2**30  # bytes of a trace (a 10^6-step run of the largest study is < 1 GiB)
_SAFE_NAME = re.compile(r"(?!.*\.\.)[A-Za-z0-9_+=][A-Za-z0-9_.+=-]{0,99}")


def _what_it_is(mode: int) -> str:
    kinds = (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((text for test, text in kinds if test(mode)), "not a regular file")


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_regular(path: Path, what: str) -> bool:
    """``path`` is a regular file (True) or absent (False); anything else (a directory, a
    FIFO, a device, a parent that is a file) is a one-line :class:`EmpcError`. Uses ``stat``
    only: never opens, so never blocks."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    except NotADirectoryError:
        raise EmpcError(f"{what} {path}: a parent is not a directory") from None
    except OSError as exc:
        raise EmpcError(f"{what} {path}: {_reason(exc)}") from None
    if not stat.S_ISREG(mode):
        raise EmpcError(f"{what} {path} is {_what_it_is(mode)}, not a regular file")
    return True


def check_name_length(path: Path, what: str) -> None:
    """Every component of ``path`` fits a file system name, the last with room for the
    temporary file's prefix and suffix."""
    name = Path(path).name
    if len(os.fsencode(name)) + TMP_EXTRA > NAME_MAX:
        raise EmpcError(
            f"{what} {path}: the file name is {len(os.fsencode(name))} bytes, more than "
            f"{NAME_MAX - TMP_EXTRA} (the file system's {NAME_MAX} less a temporary suffix)"
        )
    long = [p for p in Path(path).parent.parts if len(os.fsencode(p)) > NAME_MAX]
    if long:
        raise EmpcError(f"{what} {path}: a folder name is longer than {NAME_MAX} bytes")


def safe_name(name: str, what: str) -> str:
    """A label or case name that becomes a file name: letters, digits, ``_ . + = -``, no
    path separator, no ``..``, no leading dot or dash, at most 100 characters."""
    if not _SAFE_NAME.fullmatch(name):
        raise EmpcError(
            f"{what} {name!r} must be letters, digits and _ . + = - (no / or .., no leading "
            "dot or dash, at most 100 characters)"
        )
    return name


def read_bytes(path: Path, what: str, limit: int) -> bytes:
    """The bytes of the regular file ``path`` (at most ``limit``): a missing, unreadable,
    non-regular (FIFO, device, directory) or too large file is a one-line
    :class:`EmpcError`. The open is non-blocking and the file checked again after it."""
    if not check_regular(path, what):
        raise EmpcError(f"cannot read {what} {path}: no such file")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise EmpcError(f"cannot read {what} {path}: {_reason(exc)}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):  # replaced between stat and open
            raise EmpcError(f"{what} {path} is {_what_it_is(info.st_mode)}, not a regular file")
        if info.st_size > limit:
            raise EmpcError(
                f"{what} {path} is {info.st_size / 2**20:.1f} MiB, more than the limit of "
                f"{limit / 2**20:g} MiB"
            )
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(info.st_size + 1)  # read(n) reserves n bytes: not the limit
    except OSError as exc:
        raise EmpcError(f"cannot read {what} {path}: {_reason(exc)}") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise EmpcError(f"{what} {path} is more than the limit of {limit / 2**20:g} MiB")
    return data


def read_text(path: Path, what: str, limit: int) -> str:
    """:func:`read_bytes` decoded as UTF-8 (a file that is not text is an error)."""
    data = read_bytes(path, what, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise EmpcError(f"{what} {path} is not UTF-8 text (byte {exc.start})") from None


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
    check_name_length(path, what)
    if path.is_dir():
        raise EmpcError(f"{what} {path} is a directory (give a file name)")
    check_folder(path.parent, what)
    check_regular(path, what)
    return path


def probe_folder(folder: Path, what: str) -> Path:
    """Create ``folder`` and a probe file in it: a read-only, full or forbidden location
    fails before any output is drawn, with one line."""
    check_folder(folder, what)
    probe = Path(folder) / f".empc-probe.{os.getpid()}"
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with open(probe, "wb") as fh:
            fh.write(b"probe")
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise write_error(Path(folder), exc) from None
    finally:
        try:
            probe.unlink(missing_ok=True)
        except OSError:
            pass
    return Path(folder)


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
    # the names .NAME.*.tmp<suffix>, by prefix and suffix: Path.glob compiled its pattern
    # anew for every file name (~0.5 ms of each trace write; a name's [ or * matched as one)
    prefix, suffix = f".{path.name}.", f".tmp{path.suffix}"
    try:
        names = [e.name for e in os.scandir(path.parent)]
    except OSError:  # no folder: no temporary file
        return removed
    for name in names:
        if len(name) < len(prefix) + len(suffix) or not (
            name.startswith(prefix) and name.endswith(suffix)
        ):
            continue
        tmp = path.with_name(name)
        pid = name[len(path.name) + 2 :].split(".", 1)[0]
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

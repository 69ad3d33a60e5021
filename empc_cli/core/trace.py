"""HDF5 trace I/O, contract ``empc-trace/1`` (docs/trace-format.md).

One closed-loop run is one HDF5 file of plain datasets and attributes. The file is built in
memory and written to a temporary file in the same folder that is renamed into place only
when complete, so a killed run or a full disk never leaves a file that looks finished. Its
first 512 bytes (an HDF5 user block) hold the SHA-256 of the rest of the file, so a trace
torn by a power cut (renamed, but its data never reached the disk) is detected: the skip
check treats it as missing (the run is done again) and the reader refuses it. The reader is
strict: a foreign, truncated or inconsistent file (or one without a dataset its experiment
always writes) raises :class:`EmpcError` naming the file and the item.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from empc_cli import __version__
from empc_cli.core.config import canonical_json, config_sha256, spec_path
from empc_cli.core.files import TRACE_MAX, atomic_write, check_regular, read_bytes
from empc_cli.errors import EmpcError

if TYPE_CHECKING:
    import pandas as pd

SCHEMA = "empc-trace/1"
ROOT_ATTRS = (
    "schema",
    "experiment",
    "case",
    "config",
    "config_sha256",
    "seed",
    "empc_version",
    "created_utc",
)
# The user block: b"empc-trace sha256 " + the hex SHA-256 of bytes USERBLOCK: + b"\n", then
# zeros. A file that begins with the HDF5 signature has none (written before the checksum,
# with an fsync before its rename, so never torn) and is accepted as it is.
USERBLOCK = 512
CHECKSUM_TAG = b"empc-trace sha256 "
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
GROUPS = ("controller", "estimator", "adaptation", "pe", "data")
# datasets every trace of an experiment has besides t, u, y (a PBR run on data has no true x)
REQUIRED = {
    "receding": ("x",),
    "unobservable": ("x", "x_hat"),
    "auv": ("x", "x_hat"),
    "pe-mpc": ("x", "x_hat"),
    "pbr": ("x_hat",),
}


@dataclass
class Signal:
    """A (T, k) time series with one name and one unit per column."""

    values: np.ndarray
    names: list[str]
    units: list[str]

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=float)
        if self.values.ndim == 1:
            self.values = self.values[:, None]
        k = self.values.shape[1]
        if len(self.names) != k or len(self.units) != k:
            raise ValueError(f"signal with {k} columns needs {k} names and units")

    def col(self, name: str) -> np.ndarray:
        """One column by name."""
        return self.values[:, self.names.index(name)]


@dataclass
class Trace:
    """Everything one run recorded; see docs/trace-format.md for the meaning of each item."""

    experiment: str
    case: str
    config: dict[str, Any]
    seed: int
    t: np.ndarray
    t_units: str
    u: Signal
    y: Signal
    x: Signal | None = None
    x_hat: Signal | None = None
    extra: dict[str, Signal] = field(default_factory=dict)  # root datasets, e.g. position
    groups: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    metrics: dict[str, float | int | str] = field(default_factory=dict)
    config_sha256: str = ""
    empc_version: str = __version__
    created_utc: str = ""
    path: Path | None = None

    def __post_init__(self) -> None:
        if not self.config_sha256:
            self.config_sha256 = config_sha256(self.config)

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])

    def frame(self) -> pd.DataFrame:
        """The per-step data as a pandas DataFrame indexed by time.

        Columns are ``<dataset>.<name>``: the true state ``x.*``, the estimate ``x_hat.*``,
        the input ``u.*``, the measurement ``y.*``, other root datasets (e.g.
        ``position.x_c``), and the per-step datasets of the groups (``controller.status``,
        ``pe.roots.0``, ...). A group dataset of more than two dimensions (a covariance
        ``estimator.P``) is left out: read it from ``groups``.

        Examples
        --------
        >>> import numpy as np
        >>> trace = Trace("demo", "case", {}, 0, np.arange(3.0), "s",
        ...               Signal(np.zeros(3), ["beta"], ["rad"]),
        ...               Signal(np.ones(3), ["kappa"], ["m"]))
        >>> trace.frame().columns.tolist()
        ['u.beta', 'y.kappa']
        """
        import pandas as pd

        columns: dict[str, np.ndarray] = {}
        signals = {"x": self.x, "x_hat": self.x_hat, "u": self.u, "y": self.y, **self.extra}
        for prefix, sig in signals.items():
            if sig is not None:
                for i, name in enumerate(sig.names):
                    columns[f"{prefix}.{name}"] = sig.values[:, i]
        for group, datasets in sorted(self.groups.items()):
            for name, data in sorted(datasets.items()):
                data = np.asarray(data)
                if data.ndim == 0 or data.shape[0] != self.steps or data.ndim > 2:
                    continue
                if data.ndim == 1:
                    columns[f"{group}.{name}"] = data
                else:
                    for j in range(data.shape[1]):
                        columns[f"{group}.{name}.{j}"] = data[:, j]
        index = pd.Index(np.asarray(self.t, dtype=float), name=f"t [{self.t_units}]")
        return pd.DataFrame(columns, index=index)


def _write_signal(h5: h5py.File, name: str, sig: Signal) -> None:
    ds = h5.create_dataset(name, data=sig.values)
    ds.attrs["names"] = sig.names
    ds.attrs["units"] = sig.units


def write_trace(path: Path, trace: Trace, sync: bool = True) -> Path:
    """Write ``trace`` to ``path`` atomically: the HDF5 file is built in memory, its checksum
    put in its user block, and written by :func:`empc_cli.core.files.atomic_write`
    (temporary file, fsync unless ``sync`` is False, rename)."""
    path = Path(path)
    T = trace.steps
    image = io.BytesIO()
    with h5py.File(image, "w", userblock_size=USERBLOCK) as h5:
        h5.attrs["schema"] = SCHEMA
        h5.attrs["experiment"] = trace.experiment
        h5.attrs["case"] = trace.case
        h5.attrs["config"] = canonical_json(trace.config)
        h5.attrs["config_sha256"] = trace.config_sha256
        h5.attrs["seed"] = int(trace.seed)
        h5.attrs["empc_version"] = trace.empc_version
        h5.attrs["created_utc"] = datetime.now(UTC).isoformat(timespec="microseconds")
        h5.create_dataset("t", data=np.asarray(trace.t, dtype=float)).attrs["units"] = trace.t_units
        for name, sig in (
            ("x", trace.x),
            ("u", trace.u),
            ("y", trace.y),
            ("x_hat", trace.x_hat),
            *trace.extra.items(),
        ):
            if sig is None:
                continue
            if sig.values.shape[0] != T:
                raise ValueError(f"dataset {name} has {sig.values.shape[0]} rows, t has {T}")
            _write_signal(h5, name, sig)
        for gname, datasets in trace.groups.items():
            grp = h5.create_group(gname)
            for dname, data in datasets.items():
                grp.create_dataset(dname, data=np.asarray(data))
        metrics = h5.create_group("metrics")
        for key, value in trace.metrics.items():
            metrics.attrs[key] = value
    data = image.getbuffer()
    header = CHECKSUM_TAG + hashlib.sha256(data[USERBLOCK:]).hexdigest().encode() + b"\n"
    data[: len(header)] = header
    atomic_write(path, bytes(data), sync=sync)
    trace.path = path
    return path


def checksum_ok(path: Path) -> bool:
    """The file's bytes are those written: its user block's SHA-256 matches the rest of the
    file (False for a torn, truncated or altered trace), or it has no user block (a trace
    written before the checksum, fsynced before its rename)."""
    try:
        data = read_bytes(Path(path), "trace", TRACE_MAX)
    except EmpcError:
        return False
    if data.startswith(HDF5_SIGNATURE):
        return True
    if not data.startswith(CHECKSUM_TAG):
        return False
    end = len(CHECKSUM_TAG) + 64
    stored = data[len(CHECKSUM_TAG) : end]
    view = memoryview(data)[USERBLOCK:]
    return data[end : end + 1] == b"\n" and hashlib.sha256(view).hexdigest().encode() == stored


class BadTrace(EmpcError):
    """A file that is not a valid trace of the format, with what is wrong."""


# root attribute -> (accepted Python types after _attr, how it is said)
ROOT_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "schema": ((str,), "text"),
    "experiment": ((str,), "text"),
    "case": ((str,), "text"),
    "config": ((str,), "text (JSON)"),
    "config_sha256": ((str,), "text"),
    "seed": ((int,), "an integer"),
    "empc_version": ((str,), "text"),
    "created_utc": ((str,), "text"),
}


def _strings(value: Any, columns: int, what: str) -> list[str]:
    """An attribute that holds one string per column."""
    items = np.atleast_1d(np.asarray(value, dtype=object))
    if items.ndim != 1 or items.size != columns:
        raise BadTrace(f"{what} must hold {columns} strings, holds {items.size}")
    out = [_attr(v) for v in items]
    if not all(isinstance(v, str) for v in out):
        raise BadTrace(f"{what} must be strings")
    return out


def _numeric(ds: h5py.Dataset, name: str) -> np.ndarray:
    if ds.dtype.kind not in "biuf":
        raise BadTrace(f"dataset {name} must be numbers, is {ds.dtype}")
    return ds[()]


def _read_signal(ds: h5py.Dataset, name: str, T: int) -> Signal:
    """A root dataset: numbers, 1-D or 2-D with ``T`` rows, ``names`` and ``units`` with one
    string per column."""
    values = _numeric(ds, name)
    if values.ndim not in (1, 2):
        raise BadTrace(f"{name} must be 1-D or 2-D (rows x columns), is {values.ndim}-D")
    if values.shape[0] != T:
        raise BadTrace(f"dataset {name} does not have {T} rows (has {values.shape[0]})")
    attrs = dict(ds.attrs.items())  # each attribute read once (h5py: ~50 us an access)
    for attr in ("names", "units"):
        if attr not in attrs:
            raise BadTrace(f"dataset {name} lacks attribute {attr!r}")
    k = 1 if values.ndim == 1 else values.shape[1]
    names = _strings(attrs["names"], k, f"{name}.names")
    units = _strings(attrs["units"], k, f"{name}.units")
    return Signal(values, names, units)


def _attr(value: Any) -> Any:
    if isinstance(value, bytes):
        try:
            return value.decode()
        except UnicodeDecodeError:
            return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def known_experiment(name: str) -> bool:
    """An experiment family with a spec (registered studies: ``config.SPEC_FILES``)."""
    return re.fullmatch(r"[a-z][a-z0-9_-]{0,40}", name) is not None and spec_path(name).is_file()


def check_config(experiment: str, config: Any) -> dict[str, Any]:
    """``config`` is a JSON object whose tables are tables of ``experiment``'s spec (a
    trace's config that is a list, null, text or another experiment's is refused)."""
    if not isinstance(config, dict):
        raise BadTrace(f"config is not a JSON object (a {type(config).__name__})")
    from empc_cli.core.schema import schema

    if not known_experiment(experiment):
        raise BadTrace(f"unknown experiment {experiment!r}")
    known = {key.split(".", 1)[0] for key in schema(experiment)}
    foreign = sorted(k for k in config if k not in known or not isinstance(config[k], dict))
    if foreign or "run" not in config:
        what = ", ".join(foreign[:4]) or "no [run] table"
        raise BadTrace(f"config is not a {experiment} config ({what})")
    return config


def _header(h5: h5py.File, expected: str | None) -> dict[str, Any]:
    """The root attributes, each of its type; the schema and (given) the experiment."""
    root = {k: _attr(v) for k, v in h5.attrs.items()}
    if "schema" not in root:
        raise BadTrace("is not an empc trace (an HDF5 file without 'schema')")
    if root["schema"] != SCHEMA:
        raise BadTrace(f"unknown schema {root['schema']!r} (want {SCHEMA!r})")
    for attr, (types, said) in ROOT_TYPES.items():
        if attr not in root:
            raise BadTrace(f"missing root attribute {attr!r}")
        value = root[attr]
        if not isinstance(value, types) or isinstance(value, bool):
            raise BadTrace(f"root attribute {attr!r} must be {said}, is {type(value).__name__}")
    if root["seed"] < 0:
        raise BadTrace(f"seed must be >= 0, is {root['seed']}")
    if expected is not None and root["experiment"] != expected:
        raise BadTrace(f"is a {root['experiment']!r} trace, not {expected!r}")
    return root


# read_trace's memo in this thread inside shared_reads(): (path, size, mtime, inode) -> trace
_SHARED = threading.local()


@contextmanager
def shared_reads() -> Iterator[None]:
    """Within the block, :func:`read_trace` in this thread reads lazily (a
    :class:`LazyTrace`) and returns the trace it read before in the block from the same file
    (same path, size, modification time and inode): ``empc all`` reads each trace once for
    its claims and its tables. Other threads read as before."""
    outer = getattr(_SHARED, "traces", None)
    _SHARED.traces = {} if outer is None else outer
    try:
        yield
    finally:
        _SHARED.traces = outer


def read_trace(path: Path, experiment: str | None = None, lazy: bool = False) -> Trace:
    """Read a trace and validate it against the format (docs/trace-format.md) before any
    value is used: the checksum, every root attribute's type, the config (a JSON object of
    the experiment's tables, its hash), every dataset's type, dimensions and row count, the
    groups' members. ``experiment``: the family the caller expects. Every defect is an
    :class:`EmpcError` (:class:`BadTrace`) naming the file and the item.

    ``lazy`` (and always inside :func:`shared_reads`): a :class:`LazyTrace`, its header,
    config and metrics read and validated now, its per-step data on first use."""
    path = Path(path)
    shared = getattr(_SHARED, "traces", None)
    if shared is None:
        return _read_head(path, experiment) if lazy else _read_trace(path, experiment)
    try:
        stat = os.stat(path)
    except OSError:
        return _read_trace(path, experiment)  # says what is wrong with the path
    key = (str(path.absolute()), stat.st_size, stat.st_mtime_ns, stat.st_ino)
    if key not in shared:
        shared[key] = _read_head(path, None)
    trace = shared[key]
    if experiment is not None and trace.experiment != experiment:
        raise BadTrace(f"trace {path}: is a {trace.experiment!r} trace, not {experiment!r}")
    return trace


PER_STEP = ("t", "t_units", "u", "y", "x", "x_hat", "extra", "groups")


class _ReadOnUse:
    """A per-step field of a :class:`LazyTrace`: read from the file, with the others, on the
    first use of any."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, trace: LazyTrace | None, owner: type | None = None) -> Any:
        if trace is None:
            return self
        if self.name not in trace.__dict__:
            trace.read_per_step(self.name)
        return trace.__dict__[self.name]

    def __set__(self, trace: LazyTrace, value: Any) -> None:
        trace.__dict__[self.name] = value


class LazyTrace(Trace):
    """A trace whose header, config and metrics were read (and validated) without its
    per-step data: the root datasets (``t``, ``u``, ``y``, ``x``, ``x_hat``, ``extra``) are
    read (and validated, as :func:`read_trace` does) on the first use of any of them, the
    groups (controller, estimator, ... datasets) on the first use of ``groups``; their arrays
    read-only (one LazyTrace serves several readers: a writer fails instead of changing
    another's data). In ``empc all --seeds 50`` the claims and tables never need the
    per-step data of 820 of the 1,580 traces they read, and most of the others only their
    root datasets (docs/performance.md)."""

    t = _ReadOnUse()
    t_units = _ReadOnUse()
    u = _ReadOnUse()
    y = _ReadOnUse()
    x = _ReadOnUse()
    x_hat = _ReadOnUse()
    extra = _ReadOnUse()
    groups = _ReadOnUse()

    def read_per_step(self, name: str = "t") -> None:
        """Read (and validate) the part of the per-step data that holds field ``name``: the
        root datasets, or the groups. The header is not validated again, only checked to be
        the same run's (its config hash and creation time)."""
        assert self.path is not None
        with _open(self.path) as h5:
            stamp = (_attr(h5.attrs.get("config_sha256")), _attr(h5.attrs.get("created_utc")))
            if stamp != (self.config_sha256, self.created_utc):
                raise BadTrace("was replaced while it was being read: read again")
            objects = _objects(h5, self.experiment)
            if name == "groups":
                fields: dict[str, Any] = {"groups": _groups(objects)}
                arrays = [a for group in fields["groups"].values() for a in group.values()]
            else:
                t, t_units, signals = _signals(objects)
                fields = {"t": t, "t_units": t_units, "u": signals.pop("u"), "y": signals.pop("y")}
                fields |= {"x": signals.pop("x", None), "x_hat": signals.pop("x_hat", None)}
                fields["extra"] = signals
                arrays = [t, *(fields[k].values for k in ("u", "y", "x", "x_hat") if fields[k])]
                arrays += [sig.values for sig in signals.values()]
        for a in arrays:
            a.flags.writeable = False
        for field_name, value in fields.items():
            self.__dict__.setdefault(field_name, value)


def _read_head(path: Path, experiment: str | None) -> LazyTrace:
    """The :class:`LazyTrace` of ``path``: checksum, root attributes, config, metrics."""
    with _open(path) as h5:
        root, config, metrics = _head(h5, experiment)
    trace = LazyTrace.__new__(LazyTrace)  # no __init__: the per-step fields stay unread
    trace.experiment, trace.case, trace.config = root["experiment"], root["case"], config
    trace.seed, trace.metrics, trace.path = int(root["seed"]), metrics, path
    trace.config_sha256, trace.empc_version = root["config_sha256"], root["empc_version"]
    trace.created_utc = root["created_utc"]
    return trace


def _read_trace(path: Path, experiment: str | None) -> Trace:
    with _open(path) as h5:
        return _read_open(h5, path, experiment)


@contextmanager
def _open(path: Path) -> Iterator[h5py.File]:
    """The trace file at ``path`` open for reading, its checksum checked; every defect
    raised while it is open is a :class:`BadTrace` naming the file."""
    if path.is_dir():
        raise BadTrace(f"trace {path} is a directory, not a trace file")
    if not check_regular(path, "trace"):
        raise BadTrace(f"trace {path} does not exist")
    if not checksum_ok(path):
        with path.open("rb") as head:  # neither our checksum block nor HDF5: a foreign file
            start = head.read(4)
        if not (CHECKSUM_TAG.startswith(start) or HDF5_SIGNATURE.startswith(start)):
            raise BadTrace(f"{path} is not an empc trace (an HDF5 file written by empc run)")
        raise BadTrace(
            f"trace {path} does not match its checksum (torn by a power cut, truncated or "
            "altered): run it again"
        )
    try:
        h5 = h5py.File(path, "r")
    except OSError:
        raise BadTrace(f"trace {path} is not a readable HDF5 file (truncated or foreign)") from None
    try:
        with h5:  # each object and attribute read once (h5py: ~40-50 us an access)
            yield h5
    except BadTrace as exc:
        raise BadTrace(f"trace {path}: {exc}") from None
    except (KeyError, OSError, ValueError, RuntimeError, TypeError) as exc:
        raise BadTrace(f"trace {path} is corrupt: {exc}") from None


def _head(h5: h5py.File, expected: str | None) -> tuple[dict[str, Any], dict[str, Any], dict]:
    """Root attributes, config (its hash checked) and metrics of an open trace."""
    root = _header(h5, expected)
    try:
        config = json.loads(root["config"])
    except (json.JSONDecodeError, RecursionError):
        raise BadTrace("attribute 'config' is not JSON") from None
    check_config(root["experiment"], config)
    if root["config_sha256"] != config_sha256(config):
        raise BadTrace("config_sha256 does not match its config")
    group = h5.get("metrics")
    if group is not None and not isinstance(group, h5py.Group):
        raise BadTrace("metrics must be a group, is a dataset")
    return root, config, {} if group is None else _metrics(group)


def _metrics(group: h5py.Group) -> dict[str, Any]:
    metrics: dict[str, Any] = {}
    for key, value in group.attrs.items():
        value = _attr(value)
        if not isinstance(value, int | float | str):
            raise BadTrace(f"metric {key!r} must be a number or text")
        metrics[key] = value
    return metrics


def _read_open(h5: h5py.File, path: Path, expected: str | None) -> Trace:
    root, config, metrics = _head(h5, expected)
    objects = _objects(h5, root["experiment"])
    t, t_units, signals = _signals(objects)
    return Trace(
        experiment=root["experiment"],
        case=root["case"],
        config=config,
        seed=int(root["seed"]),
        t=t,
        t_units=t_units,
        u=signals.pop("u"),
        y=signals.pop("y"),
        x=signals.pop("x", None),
        x_hat=signals.pop("x_hat", None),
        extra=signals,
        groups=_groups(objects),
        metrics=metrics,
        config_sha256=root["config_sha256"],
        empc_version=root["empc_version"],
        created_utc=root["created_utc"],
        path=path,
    )


def _objects(h5: h5py.File, experiment: str) -> dict[str, Any]:
    """The root objects of an open trace but its metrics, each of its kind (a group or a
    dataset), the datasets the experiment always writes present."""
    objects = dict(h5.items())
    for name in ("t", "u", "y", *REQUIRED.get(experiment, ())):
        if name not in objects:
            raise BadTrace(f"missing dataset {name!r}")
    for name, obj in objects.items():
        if name in GROUPS or name == "metrics":
            if not isinstance(obj, h5py.Group):
                raise BadTrace(f"{name} must be a group, is a dataset")
        elif not isinstance(obj, h5py.Dataset):
            raise BadTrace(f"{name} must be a dataset, is a group")
    objects.pop("metrics", None)  # read by _head
    return objects


def _signals(objects: dict[str, Any]) -> tuple[np.ndarray, str, dict[str, Signal]]:
    """``t``, its units and every other root dataset as a :class:`Signal` of ``T`` rows."""
    t_ds = objects["t"]
    t = _numeric(t_ds, "t")
    if t.ndim != 1:
        raise BadTrace(f"t must be 1-D, is {t.ndim}-D")
    T = t.shape[0]
    if T == 0:
        raise BadTrace("t has no rows")
    if not np.all(np.isfinite(t)):
        raise BadTrace("t must be finite")
    t_units = _attr(t_ds.attrs.get("units", ""))
    if not isinstance(t_units, str):
        raise BadTrace("t.units must be text")
    signals = {
        name: _read_signal(obj, name, T)
        for name, obj in objects.items()
        if name != "t" and isinstance(obj, h5py.Dataset)
    }
    return t, t_units, signals


def _groups(objects: dict[str, Any]) -> dict[str, dict[str, np.ndarray]]:
    """Every group's datasets (numbers)."""
    groups: dict[str, dict[str, np.ndarray]] = {}
    for name, obj in objects.items():
        if isinstance(obj, h5py.Group):
            groups[name] = {}
            for d, ds in obj.items():
                if not isinstance(ds, h5py.Dataset):
                    raise BadTrace(f"{name}/{d} must be a dataset, is a group")
                groups[name][d] = _numeric(ds, f"{name}/{d}")
    return groups


def trace_header_problem(path: Path, experiment: str | None = None) -> str:
    """Why ``path`` is not a trace (of ``experiment``), "" when it may be: the checks of
    :func:`read_trace` short of the datasets (checksum, root attributes, config)."""
    try:
        if not check_regular(path, "trace"):
            return f"trace {path} does not exist"
        if not checksum_ok(path):
            return f"trace {path} does not match its checksum (torn, truncated or altered)"
        with h5py.File(path, "r") as h5:
            root = _header(h5, experiment)
            check_config(root["experiment"], json.loads(root["config"]))
    except BadTrace as exc:
        return f"trace {path}: {exc}"
    except EmpcError as exc:
        return str(exc)
    except (json.JSONDecodeError, RecursionError):
        return f"trace {path}: attribute 'config' is not JSON"
    except (OSError, KeyError, ValueError, RuntimeError, TypeError):
        return f"trace {path} is not a readable HDF5 file (truncated or foreign)"
    return ""


def scan_traces(results: Path) -> list[tuple[Path, str]]:
    """Every ``traces/<experiment>/*.h5`` under ``results`` that is not a trace of its
    folder's experiment, with the reason (:func:`trace_header_problem`)."""
    bad = []
    for path in sorted(Path(results).glob("traces/*/*.h5")):
        folder = path.parent.name
        if not known_experiment(folder):
            bad.append((path, f"in traces/{folder}/: unknown experiment {folder!r}"))
        elif problem := trace_header_problem(path, folder):
            bad.append((path, problem))
    return bad


def trace_problem(path: Path, experiment: str | None = None) -> str:
    """Why ``path`` is not a valid trace (of ``experiment``), "" when it is."""
    try:
        read_trace(path, experiment)
    except EmpcError as exc:
        return str(exc)
    return ""


def trace_stamp(path: Path) -> str | None:
    """``config_sha256:created_utc`` of an existing trace (cheap: attributes only), or None."""
    try:
        with h5py.File(path, "r") as h5:
            return f"{_attr(h5.attrs['config_sha256'])}:{_attr(h5.attrs['created_utc'])}"
    except (OSError, KeyError):
        return None


def stored_config_sha256(path: Path) -> str | None:
    """The config hash of an existing, readable trace whose checksum matches, or None (used to
    skip finished runs: a torn trace runs again)."""
    if not checksum_ok(path):
        return None
    try:
        with h5py.File(path, "r") as h5:
            if _attr(h5.attrs.get("schema")) != SCHEMA:
                return None
            return str(_attr(h5.attrs["config_sha256"]))
    except (OSError, KeyError):
        return None

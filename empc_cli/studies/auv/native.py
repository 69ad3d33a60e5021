"""The AUV run's compiled CasADi functions without CasADi: a library `empc warm` compiled
(``model_casadi.native_of``: its C code, an index entry naming it) loaded by ctypes and
called through CasADi's C interface, so a run with the spec's parameters imports no CasADi
(~50 ms of a C4 run's start-up, docs/performance.md). The same machine code on the same
inputs: bitwise the values of ``casadi.external`` on that library (tests/test_auv_casadi.py).

:func:`indexed` finds such a library (``functions.compiled``, what the run's objects ask
for, falls back to ``model_casadi`` without one); :class:`Evaluator` and :class:`KernelQp`
evaluate either kind of function into preallocated numpy buffers.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from empc_cli.control import condensed
from empc_cli.core.compiled import casadi_cache_dir

Array = np.ndarray

NZ = 5  # prediction state [w, q, theta, kappa, x_f] (model_casadi.NZ)
NATIVE_CACHE = casadi_cache_dir(Path(__file__).resolve().parent / "__pycache__" / "casadi")
NATIVE_FLAGS = ("-O2", "-ffp-contract=off", "-shared", "-fPIC")
PACKAGE = Path(__file__).resolve().parents[2]  # empc_cli/
HEAVY = f"{__package__}.model_casadi"  # (functions.py: its path once it is imported)


def sources_sha256(package: Path) -> str | None:
    """The digest of every .py file under ``package`` (names and bytes), taken when the
    module is imported, with the code the process runs: an index entry holds for this code
    only (after an edit anywhere, each entry is rebuilt once). None when a source cannot be
    read (no index then)."""
    files = []
    for folder, subfolders, names in os.walk(package):
        subfolders[:] = [name for name in subfolders if name != "__pycache__"]
        files += [os.path.join(folder, name) for name in names if name.endswith(".py")]
    digest = hashlib.sha256()
    try:
        for path in sorted(files):
            with open(path, "rb") as source:
                digest.update(os.path.relpath(path, package).encode() + b"\0" + source.read())
    except OSError:
        return None
    return digest.hexdigest()


SOURCES_SHA256 = sources_sha256(PACKAGE)


def entry_name(
    builder: str, args: tuple, sources: str, casadi_version: str, flags: tuple[str, ...]
) -> str:
    """The index file name of ``builder(*args)`` (``builder`` its module and qualified
    name): the digest of that name, the exact ``repr`` of its arguments (every float to the
    last bit), empc's sources, the CasADi and numpy versions and the compiler ``flags``."""
    parts = (builder, repr(args), sources, casadi_version, np.__version__, *flags)
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:32]


class CFunction:
    """One function of a library of CasADi's C code (``name``, ``name_work``, ...), with
    the part of ``casadi.Function`` that :class:`Evaluator` and :class:`KernelQp` use."""

    def __init__(self, library: Path, name: str) -> None:
        self._name, self._lib = name, ctypes.CDLL(str(library))
        self._call = self._symbol("", ctypes.c_int)
        integer = ctypes.c_longlong  # casadi_int
        if self._symbol("_casadi_int_size", ctypes.c_int)() != ctypes.sizeof(integer):
            raise OSError(f"{library}: casadi_int is not a long long")
        sparsity = self._symbol("_sparsity_in", ctypes.POINTER(integer))
        sparsity.argtypes = [integer]
        self._sparsity_out = self._symbol("_sparsity_out", ctypes.POINTER(integer))
        self._sparsity_out.argtypes = [integer]
        self._sizes_in = [self._nnz(sparsity(i)) for i in range(self._symbol("_n_in", integer)())]
        self._n_out = self._symbol("_n_out", integer)()
        sizes = [integer() for _ in range(4)]  # arg, res, iw, w
        work = self._symbol("_work", ctypes.c_int)
        if work(*map(ctypes.byref, sizes)) != 0:
            raise OSError(f"{library}: {name}_work failed")
        self._work = [s.value for s in sizes]

    def _symbol(self, suffix: str, restype: Any) -> Any:
        function = getattr(self._lib, f"{self._name}{suffix}")
        function.restype = restype
        return function

    @staticmethod
    def _nnz(compressed: Any) -> int:
        """Nonzeros of a compressed sparsity [nrow, ncol, 1 (dense) | colind..., row...]."""
        rows, columns = compressed[0], compressed[1]
        return rows * columns if compressed[2] == 1 else compressed[2 + columns]

    def _shape_out(self, i: int) -> tuple[int, int]:
        compressed = self._sparsity_out(i)
        return compressed[0], compressed[1]

    def name(self) -> str:
        return self._name

    def class_name(self) -> str:
        return "External"  # as casadi.external's (model_casadi.is_native)

    def n_in(self) -> int:
        return len(self._sizes_in)

    def nnz_in(self, i: int) -> int:
        return self._sizes_in[i]

    def nnz_out(self, i: int) -> int:
        return self._nnz(self._sparsity_out(i))

    def numel_out(self, i: int) -> int:
        rows, columns = self._shape_out(i)
        return rows * columns

    def buffer(self) -> tuple[_Buffer, Any]:
        """As ``casadi.Function.buffer``: (the buffer, its evaluation without arguments)."""
        buffer = _Buffer(self._work)
        call, args = self._call, (buffer.arg, buffer.res, buffer.iw, buffer.w, 0)

        def evaluate() -> None:
            if call(*args) != 0:
                raise RuntimeError(f"{self._name}: evaluation failed")

        return buffer, evaluate


class _Buffer:
    """The pointer arrays and work vectors of one :class:`CFunction` evaluation."""

    def __init__(self, work: list[int]) -> None:
        n_arg, n_res, n_iw, n_w = work
        self.arg = (ctypes.c_void_p * max(n_arg, 1))()
        self.res = (ctypes.c_void_p * max(n_res, 1))()
        self.iw = (ctypes.c_longlong * max(n_iw, 1))()
        self.w = (ctypes.c_double * max(n_w, 1))()
        self._views: list[memoryview] = []  # the arrays pointed to, kept alive

    def set_arg(self, i: int, view: memoryview) -> None:
        self.arg[i] = self._address(view)

    def set_res(self, i: int, view: memoryview) -> None:
        self.res[i] = self._address(view)

    def _address(self, view: memoryview) -> int | None:
        """The address of ``view``'s first double (NULL for an empty one, as CasADi has)."""
        if view.nbytes == 0:
            return None
        self._views.append(view)
        return ctypes.addressof(ctypes.c_double.from_buffer(view))


def digest_path(library: Path) -> Path:
    """The file beside ``library`` holding the SHA-256 of its bytes, written when it was
    compiled (``model_casadi._compile``)."""
    return library.with_name(f"{library.name}.sha256")


def intact(library: Path) -> bool:
    """``library`` holds the bytes it was compiled with (its :func:`digest_path`): a
    truncated, altered or replaced library is never loaded (loading a truncated one kills
    the process with SIGBUS; an altered one could compute other numbers); ~0.1 ms."""
    try:
        expected = digest_path(library).read_text()
        return hashlib.sha256(library.read_bytes()).hexdigest() == expected
    except (OSError, ValueError):
        return False


_loaded: dict[str, CFunction] = {}  # index entry -> its loaded function


@functools.cache
def _casadi_version() -> str:
    """The installed CasADi's version, as ``casadi.__version__`` (its distribution's
    metadata: importlib.metadata, which a command has imported already for typer's pydantic;
    looked up once, ~1-2 ms a lookup)."""
    from importlib.metadata import version

    return version("casadi")


def indexed(builder: str, args: tuple) -> CFunction | None:
    """The library the index names for ``model_casadi.<builder>(*args)``, loaded without
    CasADi; None without an entry or a loadable library: one that is not :func:`intact` or
    whose function is not ``auv_<builder>`` (model_casadi's names) is not loaded."""
    try:
        version = _casadi_version()
        name = entry_name(f"{HEAVY}.{builder}", args, SOURCES_SHA256 or "", version, NATIVE_FLAGS)
        entry = NATIVE_CACHE / "index" / name
        if SOURCES_SHA256 is None or not entry.is_file():
            return None
        known = _loaded.get(str(entry))
        if known is None:
            name = entry.read_text()
            library = NATIVE_CACHE / name
            if name.rsplit("_", 2)[0] != f"auv_{builder}" or not intact(library):
                return None
            known = _loaded[str(entry)] = CFunction(library, name.rsplit("_", 2)[0])
        return known
    except (OSError, AttributeError, ValueError, ImportError):
        return None


class Evaluator:
    """A CasADi Function (or a :class:`CFunction`) with one dense output, evaluated into
    preallocated numpy buffers (CasADi's buffer interface: no DM conversion, ~1 us of call
    overhead instead of ~10 us per argument). Not thread safe: one per controller or plant."""

    def __init__(self, function: Any) -> None:
        self.function = function  # the evaluated function (compiled or the VM's)
        self._buffer, self._evaluate = function.buffer()
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._out = np.zeros(function.nnz_out(0))
        if self._out.size != function.numel_out(0):
            raise ValueError(f"{function.name()}: output must be dense")
        for i, arg in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(arg))
        self._buffer.set_res(0, memoryview(self._out))

    @property
    def inputs(self) -> list[Array]:
        """The input buffers (the last call's inputs)."""
        return self._args

    @property
    def output(self) -> Array:
        """The output buffer (overwritten by every call)."""
        return self._out

    def evaluate(self, *args: object) -> Array:
        """The output for these inputs, in the output buffer (not a copy)."""
        for buffer, value in zip(self._args, args, strict=True):
            buffer[...] = value  # (not [:]: ~0.1-0.2 us less per input)
        self._evaluate()
        return self._out

    def __call__(self, *args: object) -> Array:
        """The output for these inputs (a fresh array)."""
        return self.evaluate(*args).copy()


class KernelQp:
    """(x0 (6), plan (Np) or beta, R) -> [vec H; g; const] of ``model_casadi.
    ltv_condensed_qp`` (or ``held_condensed_qp``): the models by ``affine_models`` (or
    ``affine_models_cost``, whose last output J(U) :meth:`evaluate` returns), condensed by
    the C kernel ``condensed.condense_backward``. Not thread safe: one per controller."""

    def __init__(self, models: Any, horizon: int, weights: tuple[tuple, tuple]) -> None:
        self._models = Evaluator(models)
        flat = self._models.output
        held = models.nnz_in(1) == 1
        count = 1 if held else horizon  # models in the output
        A = flat[: count * NZ * NZ]
        B = flat[count * NZ * NZ : count * NZ * (NZ + 1)]
        c = flat[count * NZ * (NZ + 1) : count * NZ * (NZ + 2)]
        self._A, self._B, self._c = (
            (A, B, c)
            if held
            else (A.reshape(count, NZ, NZ), B.reshape(count, NZ), c.reshape(count, NZ))
        )
        self._z0 = self._models.inputs[0][1:]
        self._Q, self._S = (np.ascontiguousarray(W, dtype=float) for W in weights)
        self._size = horizon * horizon + horizon + 1

    def evaluate(self, x0: Array, plan: Array | float) -> Array:
        """The models at these inputs, kept for :meth:`condense`: the models function's
        output buffer (overwritten by every call)."""
        return self._models.evaluate(x0, plan)

    def condense(self, R: float) -> Array:
        """The flat QP of the last :meth:`evaluate`'s models (a fresh array)."""
        out = np.empty(self._size)
        condensed.condense_backward(self._A, self._B, self._c, self._z0, self._Q, self._S, R, out)
        return out

    def __call__(self, x0: Array, plan: Array | float, R: float) -> Array:
        """The flat QP for these inputs (a fresh array)."""
        self.evaluate(x0, plan)
        return self.condense(R)

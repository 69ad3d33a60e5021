"""Solver layer for the dense box-constrained QP of condensed MPC ((2.8), (3.43)).

    minimize 1/2 U' H U + g' U   subject to   lb <= U <= ub

:func:`solve_box_qp` calls DAQP (dual active set, dense) or Clarabel (interior point) through
their own Python APIs, DAQP by the C kernel of :class:`DaqpBoxQP` where it is built (the same
DAQP calls, bitwise; :class:`ClarabelBoxQP` keeps one Clarabel solver and updates its
data). DAQP is the default, chosen by measurement (``python benchmarks/bench_qp.py``): on
the 30-variable AUV QP it takes ~27 us, ~18x less than Clarabel (~13x with ``update``),
~70x less than cvxpy with DPP and ~200x less than rebuilding the cvxpy problem, and it
agrees with them to ~1e-8 in ``u``. :func:`solve_box_qp_cvxpy` is the readable reference
(the test oracle) and :class:`CvxpyDppBoxQP` the cvxpy problem built once with Parameters.

Warm start (DAQP): ``solve_box_qp(..., active=...)`` starts DAQP's active-set iteration
from a guessed set of active bounds (e.g. the previous MPC step's, shifted); the result's
``active`` is the optimal set in the same coding (0 inactive, 1 at the upper bound, 3 at the
lower bound: DAQP's ``sense`` flags). The QP is strictly convex, so the optimum does not
depend on the start (it agrees with the cold start to round-off); a warm start that does not
end optimal is retried cold, so it never changes a status.

No function here raises on a solver failure or returns NaN as if it were a solution: the
status says what happened, ``u`` and ``obj`` are NaN unless the status is ``OPTIMAL``, and the
caller falls back (e.g. to the shifted previous plan). Shape errors in the inputs, being
programming errors, raise ``ValueError``. An optimal ``u`` is clipped into ``[lb, ub]``
(removing violations within the solver tolerance, ~1e-16 for DAQP) and ``obj`` is
recomputed from it, so all solvers report the same quantity.
"""

from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import clarabel
import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from empc_cli.control.status import Status

try:  # the optional C kernel of DaqpBoxQP (setup.py), if built
    from empc_cli.control import _condense
except ImportError:
    _condense = None

if TYPE_CHECKING:  # cvxpy (~1.1-1.8 s to import) only for the reference formulation
    import cvxpy as cp
    from scipy import sparse  # (~0.15 s, scipy's array API layer) only for Clarabel's data

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intc]
Method = Literal["daqp", "clarabel"]


@dataclass(slots=True)  # not frozen: a frozen __init__ costs ~1.5 us more per solve
class QPResult:
    """Solution ``u`` (NaN unless optimal), status, wall time of the whole call, objective."""

    u: FloatArray
    status: Status
    solve_time_s: float
    iterations: int
    obj: float  # 1/2 u'Hu + g'u, without the constant of the MPC cost
    active: IntArray | None = None  # DAQP: the active bounds at the optimum (module docstring)

    @property
    def ok(self) -> bool:
        """True when the solve is optimal and ``u`` can be applied."""
        return self.status == Status.OPTIMAL


def _prepare(
    H: ArrayLike, g: ArrayLike, lb: ArrayLike, ub: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Float arrays of matching shapes; bounds broadcast to the size of ``g``."""
    H = np.array(H, dtype=float, order="C")  # copies: the solvers get their own buffers
    g = np.array(g, dtype=float)
    nu = g.shape[0] if g.ndim == 1 else -1
    if nu < 0 or H.shape != (nu, nu):
        raise ValueError(f"need H (n, n) and g (n,), got {H.shape} and {g.shape}")
    bounds = np.empty((2, nu))  # fresh writable copies (DAQP's buffers must be writable)
    bounds[0], bounds[1] = lb, ub
    return H, g, bounds[0], bounds[1]


def _total(a: FloatArray) -> float:
    """The sum of ``a``'s entries: finite only if every entry is (inf - inf and NaN give NaN;
    a sum that overflows to inf also reads as not finite). A few entries are summed by Python
    (``tolist``), ~4x faster than ``ndarray.sum`` at the sizes here; a large ``H`` by numpy."""
    return sum(a.ravel().tolist()) if a.size <= _PY_SUM_MAX else float(a.sum())


_PY_SUM_MAX = 100  # entries up to which Python's sum of a list beats ndarray.sum


def _data_finite(H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray) -> bool:
    """Finite cost data and no NaN bound (infinite bounds mean unbounded)."""
    # one sum each instead of isfinite + all (see _total); the bounds' sum is NaN when one is
    # NaN or when both +inf and -inf occur: only then is each bound looked at
    if not (math.isfinite(_total(H)) and math.isfinite(_total(g))):
        return False
    bounds_sum = _total(lb) + _total(ub)
    return bounds_sum == bounds_sum or not (np.isnan(lb).any() or np.isnan(ub).any())


def _result(
    H: FloatArray,
    g: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    u: FloatArray | None,
    status: Status,
    t0: float,
    iterations: int,
    active: IntArray | None = None,
) -> QPResult:
    """Final checks shared by all solvers: finite solution clipped into the box, objective."""
    if status == Status.OPTIMAL and (u is None or not math.isfinite(_total(u))):  # as above
        status = Status.NON_FINITE
    if status == Status.OPTIMAL:
        # remove bound violations within the solver tolerance (np.clip, ~4x faster)
        u = np.minimum(np.maximum(u, lb), ub)
        # 0.5 u'Hu + g'u by ndarray.dot: the BLAS calls of ``0.5 * u @ H @ u + g @ u``
        # (bitwise the same, tests/test_condensed_qp.py) without matmul's ~2 us of overhead
        obj = float((0.5 * u).dot(H).dot(u)) + float(g.dot(u))
    else:
        u = np.full(g.shape, np.nan)
        obj, active = float("nan"), None
    return QPResult(u, status, time.perf_counter() - t0, iterations, obj, active)


# DAQP exit flags (daqp constants.h): 1 optimal, 2 soft-constraint optimum (no soft
# constraints are used here), -1 infeasible, -2 cycling, -3 unbounded, -4 iteration limit,
# -5 non-convex, -6 over-determined initial active set.
_DAQP_STATUS = {
    1: Status.OPTIMAL,
    2: Status.INACCURATE,
    -1: Status.INFEASIBLE,
    -2: Status.INACCURATE,
    -4: Status.INACCURATE,
}  # others (-3, -5, -6) -> SOLVER_ERROR

_CLARABEL_STATUS = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.INACCURATE,
    "MaxIterations": Status.INACCURATE,
    "MaxTime": Status.INACCURATE,
    "InsufficientProgress": Status.INACCURATE,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
}  # others (DualInfeasible, NumericalError, ...) -> SOLVER_ERROR


ACTIVE_UPPER, ACTIVE_LOWER = 1, 3  # DAQP sense flags: ACTIVE, ACTIVE | LOWER


@functools.cache
def _no_rows(nu: int) -> FloatArray:
    """The empty (0, nu) constraint matrix of a box QP (DAQP only reads it)."""
    return np.zeros((0, nu))


def _daqp_sense(nu: int, active: IntArray | None) -> IntArray:
    """DAQP's ``sense`` of the nu bounds: 0 inequality (bounds only, so A has no rows), or
    the warm start's 1 / 3 (start active at the upper / lower bound). DAQP copies it."""
    return np.zeros(nu, dtype=np.intc) if active is None else np.asarray(active, dtype=np.intc)


def _daqp_outcome(exitflag: int, info: dict) -> tuple[Status, int, IntArray]:
    """Status, iterations and the optimal active bounds (module docstring) of a DAQP solve."""
    lam = info["lam"]
    optimum = (lam > 0).astype(np.intc)  # ACTIVE_UPPER where lam > 0
    optimum[lam < 0] = ACTIVE_LOWER
    return _DAQP_STATUS.get(exitflag, Status.SOLVER_ERROR), int(info["iterations"]), optimum


def _solve_daqp(
    H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray, active: IntArray | None = None
) -> tuple[FloatArray, Status, int, IntArray]:
    nu = g.shape[0]
    u, _, exitflag, info = daqp.solve(H, g, _no_rows(nu), ub, lb, _daqp_sense(nu, active))
    return (u, *_daqp_outcome(exitflag, info))


DAQP_KERNEL_VERSION = "0.11.0"  # the daqp whose C interface control/_condense.c declares


@functools.cache
def daqp_kernel() -> bool:
    """True when :class:`DaqpBoxQP` calls DAQP's C functions from the kernel of
    ``_condense.c``: the kernel is built and the installed daqp is version
    :data:`DAQP_KERNEL_VERSION` (its dist-info next to its module; checked once)."""
    folder = os.path.dirname(daqp.__file__)
    if _condense is None or not os.path.isdir(
        os.path.join(folder, f"daqp-{DAQP_KERNEL_VERSION}.dist-info")
    ):
        return False
    try:
        _condense.daqp_bind(daqp.__file__)
    except ImportError:  # a daqp without these functions: the Python path
        return False
    return True


def _upper_csc(H: FloatArray) -> sparse.csc_matrix:
    """Dense upper triangle of ``H`` in CSC form (Clarabel reads only the upper triangle)."""
    from scipy import sparse

    nu = H.shape[0]
    col, row = np.tril_indices(nu)  # row-major over H.T's lower triangle = H's columns
    indptr = np.concatenate(([0], np.cumsum(np.arange(1, nu + 1))))
    return sparse.csc_matrix((H[row, col], row, indptr), shape=(nu, nu))


def _box_rows(nu: int) -> sparse.csc_matrix:
    """``[I; -I]`` in CSC form: ``[I; -I] U + s = [ub; -lb]``, ``s >= 0``."""
    from scipy import sparse

    data = np.tile([1.0, -1.0], nu)
    indices = np.column_stack((np.arange(nu), np.arange(nu) + nu)).ravel()
    return sparse.csc_matrix((data, indices, np.arange(0, 2 * nu + 1, 2)), shape=(2 * nu, nu))


# Clarabel's defaults (1e-8 relative gap) leave u ~1e-5 inside active bounds on AUV-sized
# data; these tolerances give agreement with DAQP to ~1e-8 for one more iteration.
_CLARABEL_TOL = dict(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, tol_ktratio=1e-9)


def _clarabel_solver(
    H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray, presolve: bool
) -> clarabel.DefaultSolver:
    """Clarabel set up for the box QP: ``[I; -I] U + s = [ub; -lb]``, ``s >= 0``."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = presolve  # presolve drops infinite bounds, forbids update()
    for key, value in _CLARABEL_TOL.items():
        setattr(settings, key, value)
    nu = g.shape[0]
    b = np.concatenate((ub, -lb))
    cones = [clarabel.NonnegativeConeT(2 * nu)]
    return clarabel.DefaultSolver(_upper_csc(H), g, _box_rows(nu), b, cones, settings)


def _clarabel_outcome(solver: clarabel.DefaultSolver) -> tuple[FloatArray, Status, int]:
    sol = solver.solve()
    status = _CLARABEL_STATUS.get(str(sol.status), Status.SOLVER_ERROR)
    return np.asarray(sol.x), status, int(sol.iterations)


def _solve_clarabel(
    H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray
) -> tuple[FloatArray, Status, int]:
    return _clarabel_outcome(_clarabel_solver(H, g, lb, ub, presolve=True))


_SOLVERS = ("daqp", "clarabel")


def solve_box_qp(
    H: ArrayLike,
    g: ArrayLike,
    lb: ArrayLike,
    ub: ArrayLike,
    method: Method = "daqp",
    active: IntArray | None = None,
) -> QPResult:
    """Solve ``min 1/2 U'HU + g'U  s.t.  lb <= U <= ub`` with DAQP or Clarabel (QP (2.8)).

    ``H`` (n, n) symmetric positive definite (DAQP reports a non-convex ``H`` as
    ``SOLVER_ERROR``; Clarabel does not check), ``g`` (n,), ``lb``/``ub`` scalar or (n,)
    (+-inf for no bound); ``active`` (n,) a DAQP warm start (module docstring; ignored by
    Clarabel). Never raises on solver failure; see :class:`Status`.
    """
    t0 = time.perf_counter()
    if method not in _SOLVERS:
        raise ValueError(f"method must be one of {sorted(_SOLVERS)}, got {method!r}")
    H, g, lb, ub = _prepare(H, g, lb, ub)
    if method == "daqp" and daqp_kernel():
        return _solve_daqp_kernel(H, g, lb, ub, active, t0)
    if not _data_finite(H, g, lb, ub):
        return _result(H, g, lb, ub, None, Status.NON_FINITE, t0, 0)
    try:
        if method == "clarabel":
            u, status, iterations = _solve_clarabel(H, g, lb, ub)
            return _result(H, g, lb, ub, u, status, t0, iterations)
        u, status, iterations, optimum = _solve_daqp(H, g, lb, ub, active)
        if status != Status.OPTIMAL and active is not None:  # retry cold (docstring)
            u, status, more, optimum = _solve_daqp(H, g, lb, ub)
            iterations += more
    except Exception:  # any solver-side failure becomes a status, never an exception
        return _result(H, g, lb, ub, None, Status.SOLVER_ERROR, t0, 0)
    return _result(H, g, lb, ub, u, status, t0, iterations, optimum)


def _solve_daqp_kernel(
    H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray, active: IntArray | None, t0: float
) -> QPResult:
    """:func:`solve_box_qp` by DAQP from the C kernel of :class:`DaqpBoxQP`, a new state per
    call (so H is always new: DAQP's one-shot solve, what ``daqp.solve`` calls, on the same
    data): the same checks, cold retry, clip, active set and objective as the Python path,
    bitwise (tests/test_condensed_qp.py), without its ~25 us of Python bookkeeping per call
    (the PE-MPC solves one or two QPs per step). ``H``, ``g``, ``lb``, ``ub``: from
    :func:`_prepare` (own C-contiguous float copies)."""
    nu = g.shape[0]
    u, optimum = np.empty(nu), np.empty(nu, dtype=np.intc)
    warm = None if active is None else np.ascontiguousarray(active, dtype=np.intc)
    state = _condense.daqp_box_new(lb, ub)
    status, iterations = _condense.daqp_box(state, H, g, warm, u, optimum)
    if status:  # as _result: no solution, no objective, no active set
        nan = np.full(nu, np.nan)
        return QPResult(nan, Status(status), time.perf_counter() - t0, iterations, math.nan)
    obj = float((0.5 * u).dot(H).dot(u)) + float(g.dot(u))  # as _result (the same BLAS calls)
    return QPResult(u, Status.OPTIMAL, time.perf_counter() - t0, iterations, obj, optimum)


class DaqpBoxQP:
    """DAQP for a sequence of box QPs with the same bounds ``[lb, ub]`` (an MPC's input box).

    Same problem, statuses, warm start (``active``) and cold retry as
    ``solve_box_qp(..., method="daqp")``, with the per-call work of that function done once:
    the bounds are checked and copied at construction, and the data are not copied or
    checked again beyond what DAQP needs. ``H`` is compared with the previous call's by value:

    - a new ``H`` goes to DAQP's one-shot solve (``daqp.solve``, which factorises it), exactly
      as ``solve_box_qp`` does, so the result is bitwise the same;
    - an ``H`` equal to the previous one (the LTI MPC with a constant input weight) is solved
      in a ``daqp.Model`` workspace set up once for it, so DAQP factorises it once and each
      call only passes ``g`` and the warm start (DAQP's update path: agrees with
      ``daqp.solve`` to round-off, ~1e-14 in ``u``; tests/test_condensed_qp.py).

    Where the C kernel ``_condense.c`` is built and the installed daqp is the version whose C
    interface it declares (:data:`DAQP_KERNEL_VERSION`), one call of that kernel does all of
    this: the same DAQP C functions on the same data as the daqp package's ``solve`` and
    ``Model`` (bitwise the same result), with the checks, the cold retry, the clip and the
    active set in C instead of Python (``benchmarks/bench_qp.py replay`` measures both); else
    the Python code below does it. "Not finite" is one rule on both paths: a sum of the entries
    that is not finite (a NaN or infinite entry; or finite entries so large that their sum
    overflows, where the paths may differ: the kernel sums in order, numpy pairwise).

    ``H`` (n, n) and ``g`` (n,) must be float arrays; ``H`` is copied when it changed.
    """

    def __init__(self, lb: ArrayLike, ub: ArrayLike) -> None:
        bounds = np.array([lb, ub], dtype=float)  # own, writable, C-contiguous copies
        if bounds.ndim != 2:
            raise ValueError(f"need lb and ub of shape (n,), got {np.shape(lb)}, {np.shape(ub)}")
        self.lb, self.ub = bounds[0], bounds[1]
        self._bounds_nan = bool(np.isnan(bounds).any())
        self._H: FloatArray | None = None  # the previous call's H (Python path)
        self._model: daqp.Model | None = None  # a workspace set up for that H (Python path)
        # the kernel's state: bounds, previous H, workspace (None: the Python path)
        self._state = _condense.daqp_box_new(self.lb, self.ub) if daqp_kernel() else None

    def solve(self, H: FloatArray, g: FloatArray, active: IntArray | None = None) -> QPResult:
        """Solve ``min 1/2 U'HU + g'U  s.t.  lb <= U <= ub`` (QP (2.8)); never raises on
        solver failure (see :class:`Status`)."""
        t0 = time.perf_counter()
        nu = self.lb.size
        if H.shape != (nu, nu) or g.shape != (nu,):
            raise ValueError(f"need H ({nu}, {nu}) and g ({nu},), got {H.shape} and {g.shape}")
        if self._state is None:
            return self._solve_python(H, g, active, t0)
        u, optimum = np.empty(nu), np.empty(nu, dtype=np.intc)
        try:
            status, iterations = _condense.daqp_box(self._state, H, g, active, u, optimum)
        except (BufferError, ValueError):  # not C-contiguous float64 (intc) arrays: copies
            H, g = np.ascontiguousarray(H, dtype=float), np.ascontiguousarray(g, dtype=float)
            active = None if active is None else np.ascontiguousarray(active, dtype=np.intc)
            status, iterations = _condense.daqp_box(self._state, H, g, active, u, optimum)
        if status:  # as _result: no solution, no objective, no active set
            nan = np.full(nu, np.nan)
            return QPResult(nan, Status(status), time.perf_counter() - t0, iterations, math.nan)
        # the objective as _result computes it (the same BLAS calls, bitwise)
        obj = float((0.5 * u).dot(H).dot(u)) + float(g.dot(u))
        return QPResult(u, Status.OPTIMAL, time.perf_counter() - t0, iterations, obj, optimum)

    def _solve_python(
        self, H: FloatArray, g: FloatArray, active: IntArray | None, t0: float
    ) -> QPResult:
        """:meth:`solve` without the kernel (and its test oracle)."""
        lb, ub = self.lb, self.ub
        same = self._H is not None and H[0, 0] == self._H[0, 0] and np.array_equal(H, self._H)
        finite = math.isfinite(_total(g)) and not self._bounds_nan  # as _data_finite
        if not (finite and (same or math.isfinite(_total(H)))):
            return _result(H, g, lb, ub, None, Status.NON_FINITE, t0, 0)
        try:
            if not same:
                self._H, self._model = np.array(H, dtype=float, order="C"), None
            u, status, iterations, optimum = self._solve(g, active, same)
            if status != Status.OPTIMAL and active is not None:  # retry cold, as solve_box_qp
                u, status, more, optimum = self._solve(g, None, same)
                iterations += more
        except Exception:  # any solver-side failure becomes a status, never an exception
            self._H = self._model = None
            return _result(H, g, lb, ub, None, Status.SOLVER_ERROR, t0, 0)
        return _result(H, g, lb, ub, u, status, t0, iterations, optimum)

    def _solve(
        self, g: FloatArray, active: IntArray | None, same: bool
    ) -> tuple[FloatArray | None, Status, int, IntArray | None]:
        nu = self.lb.size
        sense = _daqp_sense(nu, active)
        if not same:
            u, _, exitflag, info = daqp.solve(self._H, g, _no_rows(nu), self.ub, self.lb, sense)
        else:
            if self._model is None:
                self._model = daqp.Model()
                flag, _ = self._model.setup(self._H, g, _no_rows(nu), self.ub, self.lb, sense)
            else:
                flag = self._model.update(f=g, sense=sense)
            if flag < 0:  # setup or update failed: no workspace kept
                self._model = None
                return None, _DAQP_STATUS.get(flag, Status.SOLVER_ERROR), 0, None
            u, _, exitflag, info = self._model.solve()
        return (u, *_daqp_outcome(exitflag, info))


class ClarabelBoxQP:
    """One Clarabel solver kept between calls, new data through ``DefaultSolver.update``.

    Same problem and statuses as ``solve_box_qp(..., method="clarabel")``; skips the solver
    setup after the first call (presolve off, so finite bounds only). The size may change,
    which sets up a new solver.
    """

    def __init__(self) -> None:
        self._solver: clarabel.DefaultSolver | None = None
        self._nu = -1

    def solve(self, H: ArrayLike, g: ArrayLike, lb: ArrayLike, ub: ArrayLike) -> QPResult:
        """Solve the box QP (2.8) with new ``H``, ``g``, ``lb``, ``ub``."""
        t0 = time.perf_counter()
        H, g, lb, ub = _prepare(H, g, lb, ub)
        if not (_data_finite(H, g, lb, ub) and np.isfinite(lb).all() and np.isfinite(ub).all()):
            return _result(H, g, lb, ub, None, Status.NON_FINITE, t0, 0)
        try:
            if self._solver is None or self._nu != g.shape[0]:
                self._solver = _clarabel_solver(H, g, lb, ub, presolve=False)
                self._nu = g.shape[0]
            else:
                self._solver.update(P=_upper_csc(H).data, q=g, b=np.concatenate((ub, -lb)))
            u, status, iterations = _clarabel_outcome(self._solver)
        except Exception:  # any solver-side failure becomes a status, never an exception
            self._solver = None
            return _result(H, g, lb, ub, None, Status.SOLVER_ERROR, t0, 0)
        return _result(H, g, lb, ub, u, status, t0, iterations)


_CVXPY_STATUS = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.INACCURATE,
    "user_limit": Status.INACCURATE,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
}  # cvxpy's status strings; others (unbounded, solver error) -> SOLVER_ERROR


def _solve_cvxpy_problem(
    problem: cp.Problem, U: cp.Variable
) -> tuple[FloatArray | None, Status, int]:
    """Solve with Clarabel through cvxpy; failures become statuses."""
    import cvxpy as cp

    try:
        problem.solve(solver=cp.CLARABEL, **_CLARABEL_TOL)
    except Exception:  # cvxpy's SolverError and anything else: a status, never an exception
        return None, Status.SOLVER_ERROR, 0
    status = _CVXPY_STATUS.get(problem.status, Status.SOLVER_ERROR)
    iterations = problem.solver_stats.num_iters or 0
    return U.value, status, int(iterations)


def solve_box_qp_cvxpy(H: ArrayLike, g: ArrayLike, lb: ArrayLike, ub: ArrayLike) -> QPResult:
    """Reference formulation of the box QP (2.8) in cvxpy (solved by Clarabel): the test oracle."""
    import cvxpy as cp

    t0 = time.perf_counter()
    H, g, lb, ub = _prepare(H, g, lb, ub)
    if not _data_finite(H, g, lb, ub):
        return _result(H, g, lb, ub, None, Status.NON_FINITE, t0, 0)
    U = cp.Variable(g.shape[0])
    lo, hi = np.flatnonzero(np.isfinite(lb)), np.flatnonzero(np.isfinite(ub))
    constraints = []
    if lo.size:
        constraints.append(U[lo] >= lb[lo])
    if hi.size:
        constraints.append(U[hi] <= ub[hi])
    cost = 0.5 * cp.quad_form(U, cp.psd_wrap(H)) + g @ U
    u, status, iterations = _solve_cvxpy_problem(cp.Problem(cp.Minimize(cost), constraints), U)
    return _result(H, g, lb, ub, u, status, t0, iterations)


class CvxpyDppBoxQP:
    """The box QP built once in cvxpy with Parameters and re-solved with new data (DPP).

    ``1/2 U'HU = 1/2 ||L U||^2`` with ``L = chol(H)'``: ``sum_squares(L @ U)`` is DPP where
    ``quad_form(U, H_param)`` is not. Finite bounds only.
    """

    def __init__(self, nu: int) -> None:
        import cvxpy as cp

        self.U = cp.Variable(nu)
        self.L = cp.Parameter((nu, nu))
        self.g = cp.Parameter(nu)
        self.lb = cp.Parameter(nu)
        self.ub = cp.Parameter(nu)
        cost = 0.5 * cp.sum_squares(self.L @ self.U) + self.g @ self.U
        constraints = [self.U >= self.lb, self.U <= self.ub]
        self.problem = cp.Problem(cp.Minimize(cost), constraints)

    def solve(self, H: ArrayLike, g: ArrayLike, lb: ArrayLike, ub: ArrayLike) -> QPResult:
        """Set the Parameters from ``H``, ``g``, ``lb``, ``ub`` and re-solve."""
        t0 = time.perf_counter()
        H, g, lb, ub = _prepare(H, g, lb, ub)
        if not (_data_finite(H, g, lb, ub) and np.isfinite(lb).all() and np.isfinite(ub).all()):
            return _result(H, g, lb, ub, None, Status.NON_FINITE, t0, 0)
        try:
            self.L.value = np.linalg.cholesky(H).T
        except np.linalg.LinAlgError:  # H not positive definite
            return _result(H, g, lb, ub, None, Status.SOLVER_ERROR, t0, 0)
        self.g.value, self.lb.value, self.ub.value = g, lb, ub
        u, status, iterations = _solve_cvxpy_problem(self.problem, self.U)
        return _result(H, g, lb, ub, u, status, t0, iterations)

"""One status vocabulary and one result type for a controller step, shared by every
controller (the condensed-QP MPCs, the shooting NMPC, the AUV MPC and SQP NMPC, the PE-MPC),
their metrics and figures. The codes are what the traces store (``controller/status``)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray


class Status(IntEnum):
    """Outcome of one solve or one controller step; only ``OPTIMAL`` is a clean solution."""

    OPTIMAL = 0  # QP optimal, NMPC converged, SQP converged
    INACCURATE = 1  # iteration / time limit, reduced accuracy, cycling; NMPC or SQP not
    #                 converged (the returned iterate is still used)
    INFEASIBLE = 2  # primal infeasible, e.g. lb > ub
    SOLVER_ERROR = 3  # exception, numerical error, unbounded or non-convex problem
    NON_FINITE = 4  # NaN / inf in the data or the solution (an NMPC then applies the shifted
    #                 previous plan); infinite bound where finite ones are required
    FALLBACK = 5  # the solve was not usable: the shifted previous plan (3.35) was applied


@dataclass(slots=True)  # not frozen: a frozen __init__ costs ~1.5 us more per step
class StepResult:
    """One controller step: the applied input, its status, the cost of the applied plan,
    the solver's wall time and cond(H) (3.43) where the controller computes it."""

    u: NDArray[np.float64]
    status: Status
    cost: float
    solve_time_s: float
    cond_hessian: float | None = None  # None: not computed (and not recorded)

    def record(self, **extra: Any) -> dict[str, Any]:
        """The step's ``info`` for the closed loop's recorder (``controller/`` of the trace):
        status (its integer code), cost, solve time, cond(H) if computed, then ``extra``."""
        info: dict[str, Any] = {
            "status": int(self.status),
            "cost": self.cost,
            "solve_time_s": self.solve_time_s,
        }
        if self.cond_hessian is not None:
            info["cond_hessian"] = self.cond_hessian
        return info | extra

"""The per-step functions of an AUV run, compiled: :func:`compiled` loads a library
``empc warm`` compiled without CasADi where the index names it (:mod:`.native`), else asks
``model_casadi.native_of`` (CasADi imported: the function built, found by its code's hash or
evaluated by CasADi's virtual machine, as before); once ``model_casadi`` is imported (a
test, ``empc warm``, a C7 run, a robustness draw) always the latter, so that its settings
(the cache folder, ``COMPILE_MISSING``) are the ones in force. The values are bitwise the
same either way (tests/test_auv_casadi.py)."""

from __future__ import annotations

import sys
from collections.abc import Hashable
from typing import Any

from empc_cli.control import condensed

from . import native
from .native import Evaluator, KernelQp


def compiled(builder: str, *args: Hashable) -> Any:
    """``model_casadi.native_of(model_casadi.<builder>, *args)``: the indexed library by
    ctypes while CasADi is not imported, else (or without one) that call."""
    if native.HEAVY not in sys.modules:
        found = native.indexed(builder, args)
        if found is not None:
            return found
    from . import model_casadi

    return model_casadi.native_of(getattr(model_casadi, builder), *args)


def condensed_qp(
    model: str, p: Any, dt: float, horizon: int, weights: tuple[tuple, tuple]
) -> Evaluator | KernelQp:
    """The condensed QP of C3-C6 as (x0, plan or beta, R) -> flat: ``model_casadi.ltv_qp``
    (``model`` "ltv") or ``held_qp`` ("ltv-lti"); with the C kernel built, its models by
    :func:`compiled` (no CasADi where they are indexed)."""
    if condensed.BACKWARD_KERNEL_BUILT:
        models = compiled("affine_models", p, dt, horizon if model == "ltv" else 0)
        return KernelQp(models, horizon, weights)
    from . import model_casadi

    qps = {"ltv": model_casadi.ltv_qp, "ltv-lti": model_casadi.held_qp}
    return qps[model](p, dt, horizon, weights)

"""The robustness rule of section 5.3 (``empc robustness pbr``): why a drawn parameter set
is not a plausible instance of the thesis's culture."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from . import model as pbr


def invalid(config: dict[str, Any]) -> str:
    """The surrogate's culture has a steady state at every dilution level (mu(X, TIC) = D
    with X above X_floor at the TIC balance, no washout)."""
    from scipy.optimize import brentq

    p = pbr.PbrParams.from_config(config["model"])
    cont = config["continuous"]
    mu_true, pH, pco2, light = (cont[k] for k in ("mu_max_true", "pH", "PCO2", "I_in"))
    cf = pbr.carbonate_factor(pH, p)
    for F in cont["F_levels"]:
        D = F / p.V

        def tic_balance(tic: float, X: float, D: float = D) -> float:
            mu = pbr.growth_rate(X, tic, mu_true, light, p)
            return (
                D * p.TIC_in - D * tic - mu * X / p.Y_XS - p.m * X + p.kLa * (pco2 / p.H - tic / cf)
            )

        def growth(X: float, D: float = D) -> float:
            tic = brentq(tic_balance, 0.0, 10.0 * pbr.equilibrium_tic(pH, pco2, p), args=(X,))
            return pbr.growth_rate(X, tic, mu_true, light, p) - D

        if not _grows_somewhere(growth, np.geomspace(p.X_floor, 200.0, 120)):
            return "washout (no steady state)"
    return ""


def _grows_somewhere(growth: Callable[[float], float], levels: np.ndarray) -> bool:
    """``not max(growth(X) for X in levels) <= 0``, stopping at the first level that
    decides it: the first value NaN (Python's max then returns NaN) or a value above 0. The
    levels after it are not solved (a valid set's check: 2.0 -> 1.2 s for pbr's design of
    64 sets, the same sets and rejections)."""
    for i, X in enumerate(levels):
        g = growth(X)
        if g > 0.0 or (i == 0 and g != g):
            return True
    return False

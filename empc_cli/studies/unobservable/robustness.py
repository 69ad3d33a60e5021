"""The robustness rules of section 5.4 (``empc robustness unobservable``): the values the
spec derives from drawn ones, and why a drawn parameter set is not a plausible instance of
the thesis's example."""

from __future__ import annotations

import math
from typing import Any

PRIOR_SIGMAS = 2.0  # initial estimate within this many sd sqrt(P0) of x0


def derive(config: dict[str, Any]) -> dict[str, Any]:
    """The input bound is symmetric, as the spec's: u_min = -u_max."""
    controller = config["controller"]
    controller["u_min"] = -float(controller["u_max"])
    return config


def invalid(config: dict[str, Any]) -> str:
    """The filters' initial estimate is consistent with their initial variance: within
    2 sd sqrt(P0) of the true x0 (the thesis gives x0 and P0; a start farther off is an
    estimate the filter's own prior calls implausible)."""
    est = config["estimator"]
    offset = abs(float(est["x_hat0"]) - float(config["plant"]["x0"]))
    if offset > PRIOR_SIGMAS * math.sqrt(float(est["P0"])):
        return "initial estimate outside 2 sd of P0"
    return ""

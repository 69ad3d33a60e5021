"""The robustness rules of chapter 4 (``empc robustness pe-mpc``): the values the spec
derives from drawn ones, and why a drawn parameter set is not a plausible instance."""

from __future__ import annotations

import copy
import math
from typing import Any


def derive(config: dict[str, Any]) -> dict[str, Any]:
    """The P = 5 and rho0 = 1.8 runs are "as the base example" (same new plant and resets),
    the ARMA variants as their runs (same set-points)."""
    fir, ss = config["fir"], config["ss"]
    for scenario in ("long-horizon", "small-rho"):
        fir[scenario]["thetas"] = copy.deepcopy(fir["base"]["thetas"])
        fir[scenario]["reset_on_update"] = fir["base"]["reset_on_update"]
    ss["full-state-arma"]["setpoint_values"] = list(ss["full-state"]["setpoint_values"])
    for key in ("sine_amplitude", "sine_period"):
        ss["kalman-arma"][key] = ss["kalman"][key]
    return config


def invalid(config: dict[str, Any]) -> str:
    """The sinusoidal set-point's peak slope is within B u_max per step (as the spec's
    provenance requires), the base example's new FIR plant has a positive DC gain (the
    loop's sign is unchanged) and the state-space initial model has the plant's input sign."""
    ss, fir = config["ss"], config["fir"]
    kalman = ss["kalman"]
    slope = 2 * math.pi * kalman["sine_amplitude"] / kalman["sine_period"]
    if slope > abs(ss["B"]) * ss["u_max"]:
        return "sinusoid faster than the input bound allows"
    if sum(fir["base"]["thetas"][-1]) <= 0.0:
        return "new FIR plant with reversed gain"
    if ss["theta_model0"][1] * ss["B"] <= 0.0:
        return "initial model with the wrong input sign"
    return ""

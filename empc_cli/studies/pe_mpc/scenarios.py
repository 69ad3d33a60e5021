"""The scenarios of chapter 4 (model -> its scenario sub-tables of the spec) and the merged
parameters of one scenario: shared by the run, its metrics, figures and claims."""

from __future__ import annotations

from typing import Any

from empc_cli.errors import EmpcError

SCENARIOS = {
    "fir": ("regulation", "setpoint", "base", "long-horizon", "small-rho"),
    "ss": ("full-state", "kalman", "full-state-arma", "kalman-arma"),
}
REGRESSORS = ("inputs", "arma")
PE_SIGNALS = ("input", "steady", "mean")  # readings of the excitation condition (adaptive_mpc.py)


def scenario_params(config: dict[str, Any]) -> dict[str, Any]:
    """The model table merged with its scenario sub-table (scenario keys win)."""
    model, scenario = config["run"]["model"], config["run"]["scenario"]
    if model not in SCENARIOS:
        raise EmpcError(f"unknown model {model!r} (choose from {', '.join(SCENARIOS)})")
    if scenario not in SCENARIOS[model]:
        choices = ", ".join(SCENARIOS[model])
        raise EmpcError(f"unknown scenario {scenario!r} for model {model} (choose from {choices})")
    table = config[model]
    base = {k: v for k, v in table.items() if not isinstance(v, dict)}
    params = {**base, **table[scenario]}
    if params["pe_regressor"] not in REGRESSORS:
        raise EmpcError(f"pe_regressor must be one of {', '.join(REGRESSORS)}")
    if params["pe_signal"] not in PE_SIGNALS:
        raise EmpcError(f"pe_signal must be one of {', '.join(PE_SIGNALS)}")
    if params["pe_signal"] == "steady" and model != "fir":
        raise EmpcError("pe_signal = 'steady' needs a model with a DC gain (fir only)")
    if int(params["steps"]) <= 0:
        raise EmpcError(f"steps must be positive, got {params['steps']}")
    return params

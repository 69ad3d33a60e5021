"""The scenarios of chapter 4 (model -> its scenario sub-tables of the spec), the figure cases
and the merged parameters of one scenario: shared by the run, its metrics, figures and claims
(light: ``empc list`` reads the cases without importing the run)."""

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


FIGURES = {
    "fir-regulation": ("fig4_01", "fig4_02", "fig4_03"),
    "fir-setpoint": ("fig4_04", "fig4_05", "fig4_06", "fig4_07"),
    "fir-base": ("fig4_08", "fig4_09"),
    "fir-long-horizon": ("fig4_10", "fig4_11"),
    "fir-small-rho": ("fig4_12", "fig4_13"),
    "ss-full-state": ("fig4_14", "fig4_15"),
    "ss-kalman": ("fig4_16", "fig4_17", "fig4_18"),
}
CASES = {f"{m}-{s}": {"run.model": m, "run.scenario": s} for m, ss in SCENARIOS.items() for s in ss}
# Each figure run again with x0 moved by 1e-12 (tableS4_4: is its outcome set by rounding?)
PERTURBATION = 1e-12
CASES.update({f"{c}-perturbed": {**CASES[c], "run.x0_perturbation": PERTURBATION} for c in FIGURES})


def case_name(config: dict[str, Any]) -> str:
    name = f"{config['run']['model']}-{config['run']['scenario']}"
    return name + ("-perturbed" if config["run"]["x0_perturbation"] else "")


def steps_of(config: dict[str, Any]) -> int:
    return int(scenario_params(config)["steps"])

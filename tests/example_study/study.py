"""Plant, controller, run, metric, figure and claim of the example study."""

from __future__ import annotations

from typing import Any

import numpy as np

from empc_cli.claims import Claim
from empc_cli.core.loop import StepHook, simulate
from empc_cli.core.trace import Signal, Trace
from empc_cli.report.style import new_figure


class FirstOrderPlant:
    def __init__(self, a: float, b: float, sd_w: float, sd_v: float) -> None:
        self.a, self.b, self.sd_w, self.sd_v = a, b, sd_w, sd_v

    def step(self, x, u, k, rng):
        return self.a * x + self.b * u + self.sd_w * rng.standard_normal(1)

    def measure(self, x, k, rng):
        return x + self.sd_v * rng.standard_normal(1)


class Proportional:
    def __init__(self, gain: float, setpoint: float) -> None:
        self.gain, self.setpoint = gain, setpoint

    def control(self, x_hat, k):
        return np.array([self.gain * (self.setpoint - x_hat[0])]), {"status": 0}


def run(config: dict[str, Any], hooks: list[StepHook] | None = None) -> Trace:
    p, c, r = config["plant"], config["controller"], config["run"]
    steps, seed = int(r["steps"]), int(r["seed"])
    plant = FirstOrderPlant(p["a"], p["b"], p["sd_w"], p["sd_v"])
    res = simulate(
        plant,
        Proportional(c["gain"], c["setpoint"]),
        np.array([p["x0"]]),
        steps,
        np.random.default_rng(seed),
        None,
        hooks,
    )
    trace = Trace(
        experiment="example",
        case="step",
        config=config,
        seed=seed,
        t=np.arange(steps, dtype=float),
        t_units="step",
        x=Signal(res.x, ["x"], ["1"]),
        u=Signal(res.u, ["u"], ["1"]),
        y=Signal(res.y, ["y"], ["1"]),
    )
    trace.metrics = {"final_error": final_error(trace)}
    return trace


def final_error(trace: Trace) -> float:
    """|setpoint - x| at the last step (P control leaves an offset 1/(1 + K b/(1 - a)))."""
    return float(abs(trace.config["controller"]["setpoint"] - trace.x.values[-1, 0]))


def draw(trace: Trace):
    fig, (ax,) = new_figure(1)
    ax.plot(trace.t, trace.x.values[:, 0], label="x")
    ax.set(xlabel="step", ylabel="x")
    return fig


# the analytic offset of P control: 1 - K b / (1 - a + K b) = 0.1 / 0.6 = 1/6
CLAIM = Claim(
    id="example-offset",
    figure="figX_01",
    statement="P control of a first-order plant settles with the offset 1/(1 + K b/(1 - a))",
    statistic="|setpoint - x| at the last step",
    threshold="within 0.05 of 1/6",
    experiment="example",
    cases=("step",),
    predicate=lambda traces: (
        abs(final_error(traces["step"]) - 1 / 6) < 0.05,
        final_error(traces["step"]),
    ),
)

"""Chapter 4: persistently exciting MPC with RLS adaptation, FIR and state-space plants.

The study's one declaration: name, title, place in the thesis and ``experiment()`` (run,
cases, figures, claims). Light to import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from empc_cli.core.deferred import Deferred
from empc_cli.core.options import Option
from empc_cli.core.schema import STEPS_MAX
from empc_cli.errors import EmpcError

from .scenarios import CASES, FIGURES, SCENARIOS, case_name, steps_of

if TYPE_CHECKING:
    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "pe-mpc"
TITLE = "Persistently exciting MPC with RLS adaptation, FIR and state space (chapter 4)"
ORDER = "4"
HELP = "Chapter 4: persistently exciting MPC with RLS adaptation (Figures 4.1-4.18)."
OPTIONS = (  # of 'empc run pe-mpc'
    Option(
        "model",
        "FIR (4.3) or state space (4.4).",
        "run.model",
        choices=tuple(SCENARIOS),
        required=True,
    ),
    Option(
        "scenario",
        "; ".join(f"{m}: {', '.join(s)}" for m, s in SCENARIOS.items())
        + " (-arma: PE on the RLS regressor).",
        "run.scenario",
        required=True,
    ),
    Option(
        "steps", f"Closed-loop steps (1 to {STEPS_MAX:,}).", kind=int, minimum=1, maximum=STEPS_MAX
    ),
)


def run_cases(values: dict[str, Any], exp: Experiment) -> list[dict[str, Any]]:
    """The scenario of the model, its step count from --steps."""
    model, scenario = values["model"], values["scenario"]
    if scenario not in SCENARIOS[model]:
        choices = ", ".join(SCENARIOS[model])
        raise EmpcError(f"unknown scenario {scenario!r} for --model {model} ({choices})")
    return [
        {"run.model": model, "run.scenario": scenario, f"{model}.{scenario}.steps": values["steps"]}
    ]


def experiment() -> Experiment:
    """The study; its run, claims, tables and figures are imported when first used (``empc
    list`` imports none of them: start-up, docs/performance.md)."""
    from empc_cli.core.runner import Experiment

    from . import captions, robustness

    return Experiment(
        name=NAME,
        title=TITLE,
        derive=robustness.derive,
        invalid=robustness.invalid,
        captions=lambda: dict(captions.CAPTIONS),
        run=Deferred(f"{__name__}.run", "run"),
        case_of=case_name,
        cases=CASES,
        figures=FIGURES,
        steps_of=steps_of,
        figure_specs=_figure_specs,
        tables=Deferred(f"{__name__}.sensitivity", "write"),
        caption_note=Deferred(f"{__name__}.sensitivity", "caption_note"),
        claims=Deferred(f"{__name__}.claims", "CLAIMS", list),
    )


def _figure_specs() -> dict[str, FigureSpec]:
    from functools import partial

    from empc_cli.core.runner import FigureSpec

    from . import figures

    return {
        fig_id: FigureSpec(fig_id, NAME, (case,), partial(figures.DRAW[fig_id], fig_id=fig_id))
        for case, ids in FIGURES.items()
        for fig_id in ids
    }

"""Chapter 4: persistently exciting MPC with RLS adaptation, FIR and state-space plants.

The study's one declaration: name, title, place in the thesis and ``experiment()`` (run,
cases, figures, claims). Light to import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "pe-mpc"
TITLE = "Persistently exciting MPC with RLS adaptation, FIR and state space (chapter 4)"
ORDER = "4"


def experiment() -> Experiment:
    from empc_cli.core.runner import Experiment
    from empc_cli.studies.pe_mpc import claims, run

    return Experiment(
        name=NAME,
        title=TITLE,
        run=run.run,
        case_of=run.case_name,
        cases=run.CASES,
        figures=run.FIGURES,
        steps_of=run.steps_of,
        figure_specs=_figure_specs,
        claims=lambda: list(claims.CLAIMS),
    )


def _figure_specs() -> dict[str, FigureSpec]:
    from functools import partial

    from empc_cli.core.runner import FigureSpec
    from empc_cli.studies.pe_mpc import figures, run

    return {
        fig_id: FigureSpec(fig_id, NAME, (case,), partial(figures.DRAW[fig_id], fig_id=fig_id))
        for case, ids in run.FIGURES.items()
        for fig_id in ids
    }

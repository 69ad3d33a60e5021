"""Figure 2.1: the receding-horizon principle on a two-lag plant, condensed-QP MPC.

The study's one declaration: its name, title, place in the thesis and ``experiment()`` (run,
cases, figures). Light to import: the run module is imported by a run only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from empc_cli.core.deferred import Deferred

if TYPE_CHECKING:
    from empc_cli.core.options import Option
    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "receding"
TITLE = "Receding-horizon principle on a two-lag plant, condensed-QP MPC (Figure 2.1)"
ORDER = "2"
HELP = "Figure 2.1: the receding-horizon principle, condensed-QP MPC on a two-lag plant."
OPTIONS: tuple[Option, ...] = ()  # of 'empc run receding': the common ones only


def experiment() -> Experiment:
    from empc_cli.core.runner import Experiment

    from . import captions

    return Experiment(
        name=NAME,
        title=TITLE,
        captions=lambda: dict(captions.CAPTIONS),
        run=Deferred(f"{__name__}.run", "run"),
        case_of=lambda c: "horizon",
        cases={"horizon": {}},
        figures={"horizon": ("fig2_01",)},
        steps_of=lambda c: int(c["run"]["steps"]),
        figure_specs=_figure_specs,
    )


def _figure_specs() -> dict[str, FigureSpec]:
    from empc_cli.core.runner import FigureSpec
    from empc_cli.report import diagrams

    return {"fig2_01": FigureSpec("fig2_01", NAME, ("horizon",), diagrams.draw_receding)}

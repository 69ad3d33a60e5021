"""Chapter 3: AUV bottom following, MPC C1-C6 with a state-dependent input weight, the EKF,
cond(H); beyond the thesis the SQP nonlinear MPC C7 and the offset sweep.

The study's one declaration: name, title, place in the thesis and ``experiment()`` (run,
cases, figures, tables, claims, sweep). Light to import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "auv"
TITLE = "AUV bottom following, MPC C1-C6 with state-dependent input weight (chapter 3)"
ORDER = "3"
CONDITION_FIGURES = {"fig3_34": 100, "fig3_35": 20}  # C3 vs C4 at this offset (m)


def experiment() -> Experiment:
    from empc_cli.core.runner import Experiment
    from empc_cli.core.sweep import auv_grid, spec_seeds, with_seeds
    from empc_cli.studies.auv import claims, run, tables

    return Experiment(
        name=NAME,
        title=TITLE,
        run=run.run,
        case_of=run.case_of,
        cases={**run.thesis_cases(), **run.nmpc_cases()},
        figures=run.FIGURES,
        steps_of=run.steps_of,
        figure_specs=_figure_specs,
        tables=tables.write,
        claims=lambda: list(claims.CLAIMS),
        sweep_points=lambda seeds: with_seeds(auv_grid(), seeds or spec_seeds(NAME)),
        sweep_figure="figS3_1",
    )


def _figure_specs() -> dict[str, FigureSpec]:
    from functools import partial

    from empc_cli.core.runner import FigureSpec
    from empc_cli.report import diagrams
    from empc_cli.studies.auv import figures, run
    from empc_cli.studies.auv.tables import NMPC_COMPARISON

    specs = {"fig3_01": FigureSpec("fig3_01", "", (), diagrams.draw_auv_frames)}
    for case, ids in run.FIGURES.items():
        state_id, io_id = ids[0], ids[1]
        specs[state_id] = FigureSpec(
            state_id, NAME, (case,), partial(figures.draw_state, fig_id=state_id)
        )
        specs[io_id] = FigureSpec(
            io_id, NAME, (case,), partial(figures.draw_io_trajectory, fig_id=io_id)
        )
    for fig_id, offset in CONDITION_FIGURES.items():
        cases = (f"C3-offset{offset}", f"C4-offset{offset}")
        specs[fig_id] = FigureSpec(
            fig_id, NAME, cases, partial(figures.draw_condition, fig_id=fig_id)
        )
    specs["figS3_1"] = FigureSpec("figS3_1", NAME, (), figures.draw_sweep, table=True)
    specs["figS3_2"] = FigureSpec("figS3_2", NAME, NMPC_COMPARISON, figures.draw_nmpc)
    return specs

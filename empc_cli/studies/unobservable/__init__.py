"""Section 5.4: weakly unobservable system, EKF vs UKF vs particle filter in an NMPC loop.

The study's one declaration: name, title, place in the thesis, the choices of its command
line options and ``experiment()`` (run, cases, figures, tables, claims). Light to import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from empc_cli.core.deferred import Deferred
from empc_cli.core.options import Option
from empc_cli.core.schema import STEPS_MAX

if TYPE_CHECKING:
    from pathlib import Path

    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "unobservable"
TITLE = "Weakly unobservable system, EKF vs UKF vs PF in an NMPC loop (section 5.4)"
ORDER = "5.4"
FILTERS = ("ekf", "ukf", "pf")
HELP = "Section 5.4: NMPC with an EKF, UKF or PF on x+ = x + (0.1x+1)u + w, y = x^3 + v."
OPTIONS = (  # of 'empc run unobservable'
    Option("filter", "State estimator.", "estimator.filter", choices=FILTERS, required=True),
    Option(
        "steps",
        f"Closed-loop steps (1 to {STEPS_MAX:,}).",
        "run.steps",
        kind=int,
        minimum=1,
        maximum=STEPS_MAX,
    ),
)


def experiment() -> Experiment:
    """The study; its run (numba kernels), claims, tables and figures are imported when first
    used (``empc list`` imports none of them: start-up, docs/performance.md)."""
    from empc_cli.core.runner import Experiment

    from . import captions, robustness

    return Experiment(
        name=NAME,
        title=TITLE,
        numba_kernels=True,
        derive=robustness.derive,
        invalid=robustness.invalid,
        captions=lambda: dict(captions.CAPTIONS),
        run=Deferred(f"{__name__}.run", "run"),
        case_of=lambda c: c["estimator"]["filter"],
        cases={f: {"estimator.filter": f} for f in FILTERS},
        figures={"ekf": ("fig5_06",), "ukf": ("fig5_07",)},
        steps_of=lambda c: int(c["run"]["steps"]),
        figure_specs=_figure_specs,
        tables=Deferred(f"{__name__}.tables", "write"),
        claims=Deferred(f"{__name__}.claims", "CLAIMS", list),
        benchmark=_benchmark,
    )


def _figure_specs() -> dict[str, FigureSpec]:
    from empc_cli.core.runner import FigureSpec

    from . import figures

    return {
        "fig5_06": FigureSpec("fig5_06", NAME, ("ekf",), figures.draw),
        "fig5_07": FigureSpec("fig5_07", NAME, ("ukf",), figures.draw),
        "figS5_2": FigureSpec("figS5_2", NAME, FILTERS, figures.draw_filters),
    }


def _benchmark(overrides: dict[str, Any], spec: Path | None) -> str:
    from empc_cli.core.bench_filters import filter_table

    return filter_table(NAME, FILTERS, overrides, spec)

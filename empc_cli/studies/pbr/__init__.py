"""Section 5.3: photobioreactor biomass from TIC, EKF vs UKF (+ mu_max) vs particle filter,
on a synthetic surrogate of the laboratory data (or a CSV of real data).

The study's one declaration: name, title, place in the thesis and ``experiment()`` (run,
cases, figures, tables, claims, sweep). Light to import.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from empc_cli.core.deferred import Deferred
from empc_cli.core.options import Option, plain_cases
from empc_cli.errors import EmpcError

if TYPE_CHECKING:
    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "pbr"
TITLE = "Photobioreactor biomass, EKF vs UKF (+ mu_max) vs particle filter (section 5.3)"
ORDER = "5.3"
FILTERS = ("ekf", "ukf", "ukf-param", "pf", "pf-param")
MODES = ("batch", "continuous")
HELP = "Section 5.3: photobioreactor biomass from TIC (Figs 5.2-5.5, Table 5.3)."
OPTIONS = (  # of 'empc run pbr'
    Option("mode", "Batch (Fig 5.2) or continuous.", "run.mode", choices=MODES, required=True),
    Option(
        "filter",
        "EKF, UKF, particle filter; -param: also mu_max.",
        "estimator.filter",
        choices=FILTERS,
        required=True,
    ),
    Option("data", "CSV of measured data (continuous; default: surrogate).", "run.data", kind=Path),
)


CASES: dict[str, dict[str, Any]] = {
    "batch-ukf": {"run.mode": "batch", "estimator.filter": "ukf"},
    **{f"continuous-{f}": {"run.mode": "continuous", "estimator.filter": f} for f in FILTERS},
    # beyond the thesis: every filter updates only at the sample instants (table5_3's row)
    **{
        f"continuous-{f}-samples": {
            "run.mode": "continuous",
            "estimator.filter": f,
            "run.measurement": "samples",
            "run.label": "samples",
        }
        for f in ("ekf", "ukf", "ukf-param")
    },
}
FIGURES: dict[str, tuple[str, ...]] = {
    "batch-ukf": ("fig5_02",),
    "continuous-ekf": ("fig5_03", "fig5_04"),
    "continuous-ukf": ("fig5_04", "figS5_3"),
    "continuous-ukf-param": ("fig5_04", "fig5_05", "figS5_3"),
    "continuous-pf": ("figS5_3",),
    "continuous-pf-param": ("figS5_3",),
}


def case_of(config: dict[str, Any]) -> str:
    """``<mode>-<filter>``, then ``-data`` for a user's CSV and ``-<label>`` for sweep points."""
    run = config["run"]
    name = f"{run['mode']}-{config['estimator']['filter']}"
    return name + ("-data" if run["data"] else "") + (f"-{run['label']}" if run["label"] else "")


def steps_of(config: dict[str, Any]) -> int:
    mode_cfg = config[config["run"]["mode"]]
    return int(round(float(mode_cfg["duration_h"]) / float(config["run"]["dt_h"])))


def run_cases(values: dict[str, Any], exp: Experiment) -> list[dict[str, Any]]:
    if values["data"] is not None and values["mode"] == "batch":
        raise EmpcError("--data is for the continuous mode")
    return plain_cases(OPTIONS, values)


def experiment() -> Experiment:
    """The study; its run (numba kernels), claims, tables and figures are imported when first
    used (``empc list`` imports none of them: start-up, docs/performance.md)."""
    from empc_cli.core.runner import Experiment

    from . import captions

    return Experiment(
        name=NAME,
        title=TITLE,
        numba_kernels=True,
        invalid=Deferred(f"{__name__}.robustness", "invalid"),
        captions=lambda: dict(captions.CAPTIONS),
        run=Deferred(f"{__name__}.run", "run"),
        case_of=case_of,
        cases=CASES,
        figures=FIGURES,
        steps_of=steps_of,
        figure_specs=_figure_specs,
        tables=Deferred(f"{__name__}.tables", "write"),
        claims=Deferred(f"{__name__}.claims", "CLAIMS", list),
        sweep_points=Deferred(f"{__name__}.run", "pbr_grid"),
        sweep_figure="figS5_1",
        prepare=Deferred(f"{__name__}.run", "with_data_hash"),
        benchmark=_benchmark,
        export_data=_export,
    )


def _benchmark(overrides: dict[str, Any], spec: Path | None) -> str:
    from empc_cli.core.bench_filters import filter_table

    from . import run

    return (
        filter_table(NAME, FILTERS, overrides, spec)
        + f"\nRK4 map of the UKFs' sigma points and the particles: {run.model.ROWS_KERNEL}"
    )


def _export(config: dict[str, Any], out: Path) -> Path:
    """Write the synthetic surrogate data set of the config's seed as CSV (--data format)."""
    from .data import surrogate, write_csv

    return write_csv(surrogate(config, int(config["run"]["seed"])), out)


def _figure_specs() -> dict[str, FigureSpec]:
    from empc_cli.core.runner import FigureSpec
    from empc_cli.report import diagrams

    from . import figures
    from .tables import PF_CASES

    continuous = ("continuous-ekf", "continuous-ukf", "continuous-ukf-param")
    return {
        "fig5_01": FigureSpec("fig5_01", "", (), diagrams.draw_photobioreactor),
        "fig5_02": FigureSpec("fig5_02", NAME, ("batch-ukf",), figures.draw_batch),
        "fig5_03": FigureSpec("fig5_03", NAME, ("continuous-ekf",), figures.draw_data),
        "fig5_04": FigureSpec("fig5_04", NAME, continuous, figures.draw_estimates),
        "fig5_05": FigureSpec("fig5_05", NAME, ("continuous-ukf-param",), figures.draw_mu),
        "figS5_1": FigureSpec("figS5_1", NAME, (), figures.draw_sensitivity, table=True),
        "figS5_3": FigureSpec("figS5_3", NAME, PF_CASES[1:], figures.draw_pf),
    }

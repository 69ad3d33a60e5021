"""Figures and tables drawn from traces only (never from typed-in numbers).

``FIGURES`` maps a figure id (``figC_NN``) to the traces it reads and its drawing function.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from empc_cli.core.trace import Trace, read_trace
from empc_cli.errors import EmpcError
from empc_cli.report import style, unobservable
from empc_cli.runs import trace_path


@dataclass(frozen=True)
class FigureSpec:
    fig_id: str
    experiment: str
    cases: tuple[str, ...]
    draw: Callable[..., Figure]  # called with one Trace per case, in order


FIGURES: dict[str, FigureSpec] = {
    "fig5_06": FigureSpec("fig5_06", "unobservable", ("ekf",), unobservable.draw),
    "fig5_07": FigureSpec("fig5_07", "unobservable", ("ukf",), unobservable.draw),
}


def draw_figures(results: Path, out: Path, only: list[str] | None = None) -> list[Path]:
    """Draw every (or ``only`` the named) figure from the traces under ``results``."""
    unknown = sorted(set(only or ()) - set(FIGURES))
    if unknown:
        raise EmpcError(f"unknown figure {unknown[0]!r} (see 'empc list')")
    written: list[Path] = []
    for fig_id, spec in FIGURES.items():
        if only and fig_id not in only:
            continue
        traces: list[Trace] = [
            read_trace(trace_path(results, spec.experiment, c)) for c in spec.cases
        ]
        written += style.save(spec.draw(*traces), out / "figures", fig_id)
    return written

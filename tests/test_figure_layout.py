"""Every registered figure, rendered from short real runs: no text outside the canvas, no
legend over the data (the rules of empc_cli/report/style.py).

Runs are shortened (the layout does not depend on the run length) and shared by all figures;
each case runs once.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from empc_cli.core import robustness, sweep
from empc_cli.core.engine import Engine
from empc_cli.core.runner import EXPERIMENTS, claims, resolve_config
from empc_cli.core.sweep import figure_rows, figure_table, grid, run_metrics_sweep, with_seeds
from empc_cli.core.trace import Trace
from empc_cli.report import style
from empc_cli.report.catalogue import figure_specs
from empc_cli.studies.pbr import run as pbr_run

CLAIMS = claims()

SHORT = {
    "auv": {"run.duration_s": 6.0},
    "unobservable": {"run.steps": 30},
    "pbr": {
        "continuous.duration_h": 40.0,
        "batch.duration_h": 40.0,
        "estimator.pf_particles": 100,
    },
}
SWEEPS = {  # a small real grid per sweep figure, run in this process
    "figS3_1": (
        "auv",
        with_seeds(
            grid(
                {
                    "mpc.controller": ["C1", "C3", "C4", "C7"],
                    "run.offset_m": [20.0, 50.0],
                    "run.duration_s": [4.0],
                }
            ),
            2,
        ),
    ),
    "figS5_1": (
        "pbr",
        [{**p, "continuous.duration_h": 20.0} for p in pbr_run.pbr_grid(2)],
    ),
}
SPECS = figure_specs()


@cache
def _trace(experiment: str, case: str) -> Trace:
    exp = EXPERIMENTS[experiment]
    config = resolve_config(experiment, {**exp.cases[case], **SHORT.get(experiment, {})})
    return exp.run(config, None)


@cache
def _sweep_rows(fig_id: str, results: Path):
    name, points = SWEEPS[fig_id]
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sweep, "default_points", lambda name, seeds=None: points)
        with Engine(0) as engine:
            run_metrics_sweep(name, points, figure_table(results, fig_id), engine, None)
        return figure_rows(results, fig_id)


def _robustness_rows(name: str) -> pd.DataFrame:
    """Rows of the shape runs.robustness.summarise returns, one per claim of ``name``: the
    layout depends on the claim names and their count, not on the shares."""
    claims = [c for c in CLAIMS if c.experiment == name]
    share = np.linspace(0.0, 1.0, len(claims))
    low, high = np.clip(share - 0.1, 0, 1), np.clip(share + 0.1, 0, 1)
    return pd.DataFrame(
        {
            "claim": [c.id for c in claims],
            "figure": [c.figure for c in claims],
            "default verdict": ["reproduces" if c.expected else "FINDING" for c in claims],
            "sets": 64,
            "share": share,
            "ci95_low": low,
            "ci95_high": high,
            "label": [robustness.label(s) for s in share],
            "deciding parameters": "",
        }
    )


def _draw(fig_id: str, scratch: Path) -> Figure:
    spec = SPECS[fig_id]
    if spec.rows_of is not None:
        return spec.draw(_robustness_rows(spec.experiment))
    if spec.table:
        return spec.draw(_sweep_rows(fig_id, scratch))
    return spec.draw(*[_trace(spec.experiment, c) for c in spec.cases])


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sweeps")


def layout_problems(fig: Figure) -> list[str]:
    """Texts outside the canvas, legends covering more than the allowed share of a line."""
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox

    def outside(box) -> bool:
        return (
            box.x0 < canvas.x0 - 1
            or box.y0 < canvas.y0 - 1
            or box.x1 > canvas.x1 + 1
            or box.y1 > canvas.y1 + 1
        )

    problems = []
    # figure-level texts and legends, and each axes' drawn texts (title, labels, tick labels,
    # annotations, legend: its tight box holds only what is drawn)
    texts = {id(t): t for t in [fig._suptitle, *fig.texts] if t is not None}  # suptitle once
    for text in texts.values():
        if text.get_text().strip() and outside(text.get_window_extent(renderer)):
            problems.append(f"text {text.get_text()[:40]!r} outside the canvas")
    for legend in fig.legends:
        if outside(legend.get_window_extent(renderer)):
            problems.append("figure legend outside the canvas")
    for i, ax in enumerate(fig.axes):
        if outside(ax.get_tightbbox(renderer)):
            problems.append(f"axes {i} ({ax.get_title(loc='left')!r}): text outside the canvas")
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None or legend.get_bbox_to_anchor() is not ax.bbox:
            continue  # none, or placed outside the axes by rule
        for line in ax.lines:
            share = style.line_points_covered(legend, line)
            if share > style.LEGEND_MAX_SHARE:
                problems.append(f"legend covers {share:.0%} of line {line.get_label()!r}")
    return problems


BORDER_PX = 2  # no ink this close to the edge of a saved PNG (issue 26)


def border_ink(png: Path) -> dict[str, int]:
    """Pixels darker than near-white within BORDER_PX of each edge of a PNG, by edge."""
    ink = np.any(plt.imread(png)[..., :3] < 0.95, axis=-1)
    b = BORDER_PX
    edges = {"top": ink[:b], "bottom": ink[-b:], "left": ink[:, :b], "right": ink[:, -b:]}
    return {edge: int(px.sum()) for edge, px in edges.items() if px.any()}


@pytest.mark.parametrize("fig_id", sorted(SPECS))
def test_figure_layout(fig_id: str, scratch: Path) -> None:
    fig = style.finish(_draw(fig_id, scratch))
    problems = layout_problems(fig)
    assert not problems, problems
    title = fig._suptitle.get_text() if fig._suptitle is not None else ""
    assert title.startswith(f"Figure {style.figure_number(fig_id)}: "), title
    png, _ = style.save(fig, scratch / "png", fig_id)  # closes the figure
    assert not border_ink(png), f"ink within {BORDER_PX} px of the border: {border_ink(png)}"


def test_the_border_check_sees_ink_on_the_edge(tmp_path: Path) -> None:
    fig, (ax,) = style.new_figure(1)
    ax.plot([0, 1], [0, 1])
    fig.patches.append(  # a bar on the right edge
        plt.Rectangle((0.995, 0.2), 0.005, 0.6, transform=fig.transFigure, color="k")
    )
    png, _ = style.save(fig, tmp_path, "fig1_01")
    assert set(border_ink(png)) == {"right"}


def test_the_rules_catch_a_clipped_title_and_a_legend_over_data() -> None:
    fig, (ax,) = style.new_figure(1)
    ax.plot(range(100), range(100), label="a line under its legend")
    ax.legend(loc="center")  # over the middle of the diagonal
    fig.suptitle("a title far too long for the canvas " * 4)
    assert len(layout_problems(fig)) == 2
    assert not layout_problems(style.finish(fig))
    assert ax.get_legend().get_bbox_to_anchor() is not ax.bbox  # moved outside by rule


def test_the_layout_pass_lays_out_as_a_draw_does() -> None:
    """``style.lay_out`` (the layout engine's pass, no draw) leaves every axes, title and
    legend where a whole draw without rendering puts them, on a figure whose texts make the
    constrained layout move things (a long y label, a wrapped title, a legend below)."""

    def figure() -> Figure:
        fig, axes = style.new_figure(2, 2)
        for i, ax in enumerate(axes):
            ax.plot(range(10), np.arange(10) ** (i + 1), label=f"line {i}")
            ax.set_ylabel("a long label\non two lines [unit]" if i % 2 else "y")
            ax.set_title(f"({'abcd'[i]}) panel {i}", loc="left")
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center")
        fig.suptitle("Figure 3.2: a title\nof two lines")
        return fig

    drawn, laid_out = figure(), figure()
    with style.rc_context():
        drawn.draw_without_rendering()
        style.lay_out(laid_out)
    before = [ax.get_position().bounds for ax in figure().axes]
    assert [ax.get_position().bounds for ax in laid_out.axes] != before  # it did lay out
    for a, b in zip(drawn.axes, laid_out.axes, strict=True):
        assert a.get_position().bounds == b.get_position().bounds
    assert drawn._suptitle.get_position() == laid_out._suptitle.get_position()

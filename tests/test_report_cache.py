"""Figures are redrawn only when their traces (or the drawing code) change."""

from __future__ import annotations

from empc_cli.core.runner import EXPERIMENTS, execute, resolve_config, trace_path
from empc_cli.report.catalogue import draw_figures


def test_figure_kept_until_its_trace_changes(tmp_path):
    exp = EXPERIMENTS["unobservable"]

    def run(force: bool) -> None:
        config = resolve_config("unobservable", {"estimator.filter": "ekf", "run.steps": 10})
        execute(exp, config, trace_path(tmp_path, "unobservable", "ekf"), force=force)

    run(force=False)
    first = draw_figures(tmp_path, tmp_path)
    assert "fig5_06" not in first.kept and "fig5_06" not in first.skipped
    assert "fig5_07" in first.skipped  # its trace was never run
    second = draw_figures(tmp_path, tmp_path)
    assert "fig5_06" in second.kept and not second.written
    run(force=True)  # same config, new trace
    third = draw_figures(tmp_path, tmp_path)
    assert "fig5_06" not in third.kept
    assert tmp_path / "figures" / "fig5_06.png" in third.written

"""Sweep figures and tables from metrics-only tables (figS3_1, tableS3_2, figS5_1)."""

from __future__ import annotations

import numpy as np
import pytest

from empc_cli.core import sweep
from empc_cli.core.engine import Engine
from empc_cli.core.sweep import figure_rows, figure_table, grid, run_metrics_sweep, with_seeds
from empc_cli.report.catalogue import draw_figures
from empc_cli.studies.auv import figures as auv
from empc_cli.studies.pbr import figures as pbr
from empc_cli.studies.pbr import run as pbr_run

AUV_AXES = {
    "mpc.controller": ["C1", "C4", "C7"],
    "run.offset_m": [20.0, 60.0],
    "run.duration_s": [4.0],
}


@pytest.fixture(scope="module")
def auv_rows(tmp_path_factory):
    """A small real offset sweep, in this process (no Dask), as a figure reads it."""
    results = tmp_path_factory.mktemp("results")
    points = with_seeds(grid(AUV_AXES), 2)
    with Engine(0) as engine:
        run_metrics_sweep("auv", points, figure_table(results, "figS3_1"), engine, None)
    return results, points


def test_figure_rows_wait_for_the_whole_grid(auv_rows, monkeypatch):
    results, points = auv_rows
    monkeypatch.setattr(sweep, "default_points", lambda name, seeds=None: points)
    assert len(figure_rows(results, "figS3_1")) == 12
    bigger = points + [{**points[0], "run.seed": 7}]
    monkeypatch.setattr(sweep, "default_points", lambda name, seeds=None: bigger)
    assert figure_rows(results, "figS3_1") is None  # one point has no row yet


def test_success_and_cost_ratio_from_the_rows(auv_rows, monkeypatch):
    results, points = auv_rows
    monkeypatch.setattr(sweep, "default_points", lambda name, seeds=None: points)
    rows = figure_rows(results, "figS3_1")
    cells = auv.sweep_success(rows)
    assert len(cells) == 6 and (cells["runs"] == 2).all()
    for c in cells.itertuples():
        cell = rows[(rows["mpc.controller"] == c.controller) & (rows["run.offset_m"] == c.offset_m)]
        assert c.successes == int((cell["converged"] > 0.5).sum())
        assert c.ci_low <= c.p_success <= c.ci_high
    ratio = auv.cost_ratio(rows)
    assert np.allclose(ratio.loc[ratio["controller"] == "C7", "ratio"], 1.0)
    c1 = rows[(rows["mpc.controller"] == "C1") & (rows["run.offset_m"] == 60.0)]
    c7 = rows[(rows["mpc.controller"] == "C7") & (rows["run.offset_m"] == 60.0)]
    expected = (
        c1.set_index("run.seed")["closed_loop_cost"] / c7.set_index("run.seed")["closed_loop_cost"]
    )
    got = ratio[(ratio["controller"] == "C1") & (ratio["offset_m"] == 60.0)].set_index("seed")
    assert np.allclose(got["ratio"].sort_index(), expected.sort_index())
    table = auv.nmpc_sweep_rows(rows)
    assert {r["controller"] for r in table} == {"C4", "C7"}  # C3 not in this sweep
    assert all(r["seeds"] == 2 for r in table)


def test_sweep_figure_is_drawn_and_kept(auv_rows, monkeypatch, tmp_path):
    results, points = auv_rows
    monkeypatch.setattr(sweep, "default_points", lambda name, seeds=None: points)
    first = draw_figures(results, tmp_path, ["figS3_1"])
    assert [p.suffix for p in first.written] == [".png", ".pdf"]
    again = draw_figures(results, tmp_path, ["figS3_1"])
    assert again.kept == ["figS3_1"] and not again.written


def test_sensitivity_rows_pair_filters_by_seed(tmp_path, monkeypatch):
    points = [
        {**p, "continuous.duration_h": 40.0}
        for p in pbr_run.pbr_grid(2)
        if p["continuous.X_hat0"] == 0.9
        and p["continuous.sd_X0"] == 1.0
        and p["run.measurement"] == "thesis"
    ]
    with Engine(0) as engine:
        run_metrics_sweep("pbr", points, figure_table(tmp_path, "figS5_1"), engine, None)
    monkeypatch.setattr(sweep, "default_points", lambda name, seeds=None: points)
    rows = figure_rows(tmp_path, "figS5_1")
    (cell,) = pbr.sensitivity_rows(rows)
    mse = rows.pivot(index="run.seed", columns="estimator.filter", values="mse_true")
    assert cell["seeds"] == 2 and cell["failed runs"] == 0
    assert cell["UKF < EKF (share of seeds)"] == float((mse["ukf"] < mse["ekf"]).mean())
    assert cell["median EKF/UKF MSE ratio"] == pytest.approx(
        float((mse["ekf"] / mse["ukf"]).median())
    )

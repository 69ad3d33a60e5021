"""Figures 5.6 and 5.7: the weakly unobservable system under NMPC with EKF / UKF."""

from __future__ import annotations

from matplotlib.figure import Figure

from empc_cli.core.trace import Trace
from empc_cli.report.style import COLORS, new_figure

TITLES = {
    "ekf": "Figure 5.6: EKF as state estimator - the gain vanishes at x_hat = 0, the state drifts",
    "ukf": "Figure 5.7: UKF as state estimator - the estimate tracks and NMPC regulates",
}


def draw(trace: Trace) -> Figure:
    """True state and estimate, input, measurement and filter gain over time."""
    t = trace.t
    fig, (ax_x, ax_u, ax_y, ax_k) = new_figure(4, height_in=7.0)
    ax_x.plot(t, trace.x.col("x"), color=COLORS["true"], label="true state x")
    ax_x.plot(
        t,
        trace.x_hat.col("x"),
        "--",
        color=COLORS["estimate"],
        label=f"{trace.case.upper()} estimate",
    )
    ax_x.set_ylabel("x [-]")
    ax_x.legend(loc="best")
    ax_u.step(t, trace.u.values[:, 0], where="post", color=COLORS["input"])
    ax_u.set_ylabel("input u [-]")
    ax_y.plot(
        t,
        trace.y.values[:, 0],
        ".",
        ms=3,
        color=COLORS["measurement"],
        label="measurement y = x^3 + v",
    )
    ax_y.plot(t, trace.x.col("x") ** 3, color=COLORS["true"], lw=0.8, label="x^3")
    ax_y.set_ylabel("y [-]")
    ax_y.legend(loc="best")
    ax_k.plot(t, trace.groups["estimator"]["gain"][:, 0, 0], color=COLORS["estimate"])
    ax_k.set_ylabel("filter gain K [-]")
    ax_k.set_xlabel(f"time [{trace.t_units}]")
    for ax, letter in zip((ax_x, ax_u, ax_y, ax_k), "abcd", strict=True):
        ax.set_title(f"({letter})", loc="left")
    fig.suptitle(f"{TITLES[trace.case]}\n(seed {trace.seed}, {trace.steps} steps)")
    return fig

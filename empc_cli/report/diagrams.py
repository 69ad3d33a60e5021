"""Figures 1.1, 3.1 and 5.1 (drawings) and Figure 2.1 (drawn from the ``receding`` trace).

The three drawings carry no data: they are schematics made of matplotlib patches. Figure 2.1
is the receding-horizon principle shown on a real closed loop: at time k (and k + 1, after
the horizon moved one step) the past input and output, the set-point, the reference
trajectory, the predicted output over Np and the planned input, whose first move is applied.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Arc, Circle, Ellipse, FancyBboxPatch, Rectangle

from empc_cli.core.trace import Trace
from empc_cli.report.style import COLORS, new_figure

REFERENCE_COLOR = "#7b3294"  # reference trajectory: its own colour, apart from the prediction
BOX = {"boxstyle": "round,pad=0.02,rounding_size=0.12", "linewidth": 1.2}
ARROW = {"arrowstyle": "-|>", "color": "black", "lw": 1.1, "shrinkA": 0, "shrinkB": 0}


def _canvas(height_in: float, xlim: tuple[float, float], ylim: tuple[float, float]):
    """One axes with equal scaling, no ticks, for a drawing."""
    fig, (ax,) = new_figure(1, height_in=height_in)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return fig, ax


def _box(ax: Axes, x: float, y: float, w: float, h: float, text: str, color: str) -> None:
    """A rounded block with centred text; (x, y) is the lower-left corner."""
    ax.add_patch(FancyBboxPatch((x, y), w, h, facecolor=color, edgecolor="black", **BOX))
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=9)


def _arrow(ax: Axes, points: list[tuple[float, float]], label: str = "") -> None:
    """A polyline ending in an arrow head; ``label`` above its first segment."""
    xs, ys = zip(*points, strict=True)
    ax.plot(xs[:-1], ys[:-1], color="black", lw=1.1)
    ax.annotate("", xy=points[-1], xytext=points[-2], arrowprops=ARROW)
    if label:
        (x0, y0), (x1, y1) = points[0], points[1]
        if x0 == x1:  # vertical first segment: the label to its right, off the line
            ax.text(x0 + 0.12, (y0 + y1) / 2, label, ha="left", va="center", fontsize=9)
        else:
            ax.text(
                (x0 + x1) / 2, (y0 + y1) / 2 + 0.12, label, ha="center", va="bottom", fontsize=9
            )


def draw_mpc_structure() -> Figure:
    """Figure 1.1: plant, model, cost & constraints, optimiser, estimator, reference."""
    fig, ax = _canvas(3.6, (0, 10.4), (0, 6.0))
    ax.add_patch(Rectangle((2.1, 1.95), 4.3, 3.75, fill=False, ls="--", lw=1.0, edgecolor="0.35"))
    ax.text(2.2, 5.5, "MPC controller", fontsize=9, color="0.35", va="center")
    _box(ax, 0.1, 3.0, 1.4, 0.9, "reference\n$r_k$", "#e8f3ec")
    _box(ax, 2.4, 4.1, 1.7, 0.9, "model", "#fdf1dc")
    _box(ax, 4.4, 4.1, 1.8, 0.9, "cost function\n& constraints", "#fdf1dc")
    _box(ax, 3.1, 2.4, 2.3, 1.0, "optimiser\n(QP / NLP)", "#e4eaf4")
    _box(ax, 7.3, 2.45, 1.7, 0.9, "plant", "#dde3ee")
    _box(ax, 7.3, 4.6, 1.7, 0.8, "disturbance", "#f6e0e3")
    _box(ax, 4.0, 0.3, 2.4, 0.9, "state estimator", "#e4eaf4")
    _arrow(ax, [(1.5, 3.45), (3.1, 3.45)], "$r$")
    _arrow(ax, [(3.25, 4.1), (3.6, 3.4)])  # model predictions into the optimiser
    _arrow(ax, [(5.3, 4.1), (4.9, 3.4)])  # cost and constraints define the problem
    _arrow(ax, [(5.4, 2.9), (7.3, 2.9)])
    ax.text(6.85, 3.02, "$u_k$", ha="center", va="bottom", fontsize=9)  # outside the box
    _arrow(ax, [(8.15, 4.6), (8.15, 3.35)], "$d$")
    _arrow(ax, [(9.0, 2.9), (10.2, 2.9)], "$y_k$")
    _arrow(ax, [(9.6, 2.9), (9.6, 0.75), (6.4, 0.75)])
    _arrow(ax, [(6.9, 2.9), (6.9, 1.05), (6.4, 1.05)])  # the applied input, also measured
    _arrow(ax, [(4.0, 0.75), (2.6, 0.75), (2.6, 2.7), (3.1, 2.7)])
    ax.text(2.5, 1.3, r"$\hat{x}_k$", ha="right", va="center", fontsize=9)
    fig.suptitle("Figure 1.1: General MPC structure (drawing)")
    return fig


def draw_auv_frames() -> Figure:
    """Figure 3.1: earth frame OXZ (Z down), body frame Cxz at pitch theta_c, u and w."""
    fig, ax = _canvas(3.6, (-0.6, 10.4), (-6.2, 0.9))
    ax.annotate("", xy=(3.0, 0.3), xytext=(0.0, 0.3), arrowprops=ARROW)
    ax.annotate("", xy=(0.0, -2.7), xytext=(0.0, 0.3), arrowprops=ARROW)
    ax.text(-0.15, 0.45, "O", ha="right", fontsize=10)
    ax.text(3.05, 0.3, "X", va="center", fontsize=10)
    ax.text(0.1, -2.75, "Z (down)", va="top", fontsize=10)
    theta = np.deg2rad(-20.0)  # nose down: negative pitch in the X-right, Z-down picture
    c = np.array([5.6, -2.4])
    along = np.array([np.cos(theta), np.sin(theta)])  # body x (forward) in plot coordinates
    down = np.array([np.sin(theta), -np.cos(theta)])  # body z, perpendicular, downward
    ax.add_patch(
        Ellipse(c, 4.2, 1.0, angle=np.rad2deg(theta), facecolor="#dde3ee", edgecolor="black")
    )
    ax.add_patch(Circle(c, 0.07, color="black"))
    ax.text(*(c + [-0.15, 0.2]), "C", ha="right", fontsize=10)
    for vec, label in ((along, "x"), (down, "z")):
        tip = c + 2.8 * vec
        ax.annotate("", xy=tip, xytext=c, arrowprops={**ARROW, "color": COLORS["true"]})
        ax.text(*(tip + 0.25 * vec), label, color=COLORS["true"], fontsize=10, ha="center")
    for vec, offset, label, ha in (
        (along, 0.75, "surge u", "center"),
        (down, -0.9, "heave w", "right"),
    ):
        base = c + offset * np.array([-vec[1], vec[0]]) + 0.6 * vec
        ax.annotate(
            "", xy=base + 1.3 * vec, xytext=base, arrowprops={**ARROW, "color": COLORS["input"]}
        )
        side = offset * np.array([-vec[1], vec[0]]) * 0.5  # away from the body axis
        ax.text(
            *(base + 0.65 * vec + side),
            label,
            color=COLORS["input"],
            fontsize=9,
            ha=ha,
            va="center",
        )
    ax.plot([c[0], c[0] + 3.2], [c[1], c[1]], ":", color="0.3", lw=1)  # parallel to X
    ax.add_patch(Arc(c, 4.4, 4.4, theta1=np.rad2deg(theta), theta2=0.0, color=COLORS["estimate"]))
    ax.text(c[0] + 2.35, c[1] - 0.45, r"$\theta_c$", color=COLORS["estimate"], fontsize=10)
    xs = np.linspace(-0.5, 10.3, 200)
    floor = -5.6 + 0.25 * np.sin(0.9 * xs) + 0.15 * np.sin(2.3 * xs + 1)
    ax.fill_between(xs, floor, -6.2, color="#d9c9a3")
    ax.plot(xs, floor, color="#8a7443")
    ax.text(0.4, -6.05, "sea floor", fontsize=8, color="#5c4d2c")
    ax.annotate(
        "", xy=(c[0], floor[np.searchsorted(xs, c[0])]), xytext=c, arrowprops={**ARROW, "lw": 0.8}
    )
    ax.text(c[0] + 0.1, -4.4, "altitude", fontsize=8)
    fig.suptitle("Figure 3.1: AUV reference frames, earth OXZ and body Cxz (drawing)")
    return fig


def draw_photobioreactor() -> Figure:
    """Figure 5.1: bubble-column photobioreactor (section 5.3.1): seven fluorescent tubes
    (four white, three pink), gas and medium in, online pH and dissolved-O2 sensors, and the
    sampling port whose samples give the offline cell counts and TIC (gas chromatography)."""
    fig, ax = _canvas(4.4, (0, 11.0), (0, 7.6))
    ax.add_patch(Rectangle((4.4, 1.2), 2.2, 4.8, facecolor="#cfe8d0", edgecolor="black", lw=1.4))
    ax.add_patch(Rectangle((4.2, 1.0), 2.6, 5.2, fill=False, edgecolor="#6aa7c8", lw=1.2, ls="--"))
    ax.text(6.95, 0.6, "thermostated jacket, 25 °C", fontsize=8, color="#3b7ea1", va="center")
    ax.text(5.5, 5.0, "culture 2.5 l\nX, TIC", ha="center", va="center", fontsize=8)
    rng = np.random.default_rng(0)  # bubble positions of the drawing only
    for x, y in zip(rng.uniform(4.6, 6.4, 30), rng.uniform(1.5, 4.3, 30), strict=True):
        ax.add_patch(Circle((x, y), 0.06, facecolor="white", edgecolor="#4a7", lw=0.6))
    white, pink = ("#fffbe6", "#b8a000"), ("#f9c9dc", "#c2185b")
    tubes = [(2.9, white), (3.3, pink), (3.7, white), (7.1, pink), (7.5, white), (7.9, pink)]
    for x, (face, edge) in [*tubes, (8.3, white)]:  # 4 white + 3 pink (section 5.3.1)
        ax.add_patch(
            Rectangle((x, 1.9), 0.2, 3.2, facecolor=face, edgecolor=edge, lw=1.0, zorder=3)
        )
    ax.text(3.2, 5.2, "4 white, 3 pink\nfluorescent tubes", ha="center", fontsize=8)
    ax.text(7.8, 5.95, "light on the surface\n120 µE m$^{-2}$ s$^{-1}$", ha="center", fontsize=8)
    _box(ax, 0.2, 0.3, 2.0, 0.7, "air + 2 % CO$_2$", "#e4eaf4")
    _arrow(ax, [(2.2, 0.65), (5.5, 0.65), (5.5, 1.2)])
    ax.text(2.35, 0.55, "filter, valve, flowmeter", fontsize=8, va="top")
    _box(ax, 0.2, 1.25, 2.0, 0.7, "medium $F_{in}$", "#fdf1dc")
    _arrow(ax, [(2.2, 1.6), (4.4, 1.6)])
    _arrow(ax, [(6.6, 5.45), (10.8, 5.45)])
    ax.text(9.75, 5.55, "outflow $F_{out}$", fontsize=8, va="bottom", ha="center")
    _arrow(ax, [(6.1, 6.0), (6.1, 7.3)])
    ax.text(6.2, 7.2, "gas out", fontsize=8, va="top")
    _box(ax, 8.8, 2.9, 2.1, 0.9, "online sensors:\npH, dissolved O$_2$", "#e4eaf4")
    _arrow(ax, [(6.2, 3.35), (8.8, 3.35)])
    _box(ax, 0.2, 5.9, 2.3, 0.9, "sampling port\n(every 6, 8, 12 h)", "#e8f3ec")
    _arrow(ax, [(4.9, 6.0), (4.9, 7.2), (1.35, 7.2), (1.35, 6.8)])
    _box(
        ax,
        0.1,
        2.5,
        2.5,
        1.9,
        "offline analysis:\ncell count X\n(microscope)\nTIC (gas\nchromatography)",
        "#f6e0e3",
    )
    _arrow(ax, [(1.35, 5.9), (1.35, 4.4)])
    fig.suptitle("Figure 5.1: Photobioreactor diagram (drawing)")
    return fig


def _horizon_panel(trace: Trace, k: int, ax_y: Axes, ax_u: Axes, previous: int | None) -> None:
    """Past signals up to k and the plan made at k; optionally the plan of step ``previous``."""
    ctl = trace.groups["controller"]
    ts = float(trace.config["controller"]["sample_time_s"])
    Np = int(trace.config["controller"]["horizon"])
    t, tk = trace.t, trace.t[k]
    future = tk + ts * np.arange(Np + 1)
    y, u, w = trace.y.values[:, 0], trace.u.values[:, 0], trace.extra["setpoint"].values[:, 0]
    for ax in (ax_y, ax_u):
        ax.axvspan(tk, future[-1], color="0.93", zorder=0)
        ax.axvline(tk, color="black", lw=0.8)
    ax_y.step(  # the set-point is a step, held over the horizon
        np.r_[t[: k + 1], future[1:]],
        np.r_[w[: k + 1], np.full(Np, w[k])],
        where="post",
        color=COLORS["setpoint"],
        lw=1.4,
        label="set-point w",
    )
    ax_y.plot(
        future,
        ctl["r_traj"][k],
        "^:",
        ms=4,
        mfc="white",
        color=REFERENCE_COLOR,
        lw=1.4,
        label="reference trajectory r(k+i|k)",
    )
    ax_y.plot(t[: k + 1], y[: k + 1], "o-", ms=3, color=COLORS["true"], label="past output y")
    ax_y.plot(
        future,
        np.r_[y[k], ctl["y_pred"][k]],
        "s--",
        ms=3,
        color=COLORS["estimate"],
        label="predicted output y(k+i|k)",
    )
    ax_u.step(t[: k + 1], u[: k + 1], where="post", color=COLORS["input"], label="past input u")
    plan = ctl["u_plan"][k]
    ax_u.step(
        future,
        np.r_[plan, plan[-1]],
        "--",
        where="post",
        color=COLORS["estimate"],
        label="planned input u(k+i|k)",
    )
    ax_u.plot(
        [tk, tk + ts],
        [plan[0], plan[0]],
        color=COLORS["input"],
        lw=3.5,
        label="first move u(k|k), applied",
    )
    if previous is not None:
        prev = trace.t[previous] + ts * np.arange(1, Np + 1)
        ax_y.plot(
            prev,
            ctl["y_pred"][previous],
            "--",
            color="0.6",
            lw=0.9,
            label="prediction made at k - 1",
        )
    bounds = trace.config["controller"]
    for b, label in (
        (bounds["u_max"], f"input bounds {bounds['u_min']:g} <= u <= {bounds['u_max']:g}"),
        (bounds["u_min"], None),
    ):
        ax_u.axhline(b, color=COLORS["bound"], lw=0.8, ls="-.", label=label)
    ax_u.set_ylim(min(0.0, float(np.min(u))) - 0.3, bounds["u_max"] + 0.3)
    ax_y.set_ylabel("output y [-]")
    ax_u.set_ylabel("input u [-]")
    ax_u.set_xlabel(f"time [{trace.t_units}]")
    ax_y.text(tk + 0.1, ax_y.get_ylim()[0] + 0.05, f"k = {k}", fontsize=8)
    ax_y.text(future[-1], ax_y.get_ylim()[0] + 0.05, "k + Np  ", ha="right", fontsize=8)


def draw_receding(trace: Trace) -> Figure:
    """Figure 2.1 from the receding trace: the plan at k (left) and at k + 1 (right)."""
    k = int(trace.config["figure"]["step_k"])
    fig, axes = new_figure(2, 2, height_in=5.4)
    _horizon_panel(trace, k, axes[0], axes[2], None)
    _horizon_panel(trace, k + 1, axes[1], axes[3], k)
    axes[0].set_title(f"(a) present time k = {k}", loc="left")
    axes[1].set_title("(b) k + 1: horizon moved", loc="left")
    handles, labels = [], []
    for ax in (axes[1], axes[3]):
        h, lab = ax.get_legend_handles_labels()
        handles, labels = handles + h, labels + lab
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=7)
    cfg = trace.config
    fig.suptitle(
        "Figure 2.1: Receding-horizon principle, from a closed-loop MPC run\n"
        f"(Np = {cfg['controller']['horizon']}, plant gain {cfg['plant']['gain']:g}, "
        f"model gain {cfg['model']['gain']:g})"
    )
    return fig

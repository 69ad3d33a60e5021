"""Chapter 3 figures: Figs 3.2-3.33 (state and estimate; input, output and trajectory) and
Figs 3.34-3.35 (Hessian condition number, C3 vs C4), drawn from AUV traces only."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from empc_cli.claims import wilson
from empc_cli.core.trace import Trace
from empc_cli.report.style import COLORS, new_figure

CONTROLLERS = {
    "C1": "LTI model, constant input weight",
    "C2": "LTI model, state-dependent input weight",
    "C3": "LTV model, constant input weight",
    "C4": "LTV model, state-dependent input weight",
    "C5": "LTV-LTI model, constant input weight",
    "C6": "LTV-LTI model, state-dependent input weight",
}
STATE_LABELS = {
    "u": "surge u [m/s]",
    "w": "heave w [m/s]",
    "q": "pitch rate q [rad/s]",
    "theta": "pitch theta [rad]",
    "kappa": "altitude error kappa [m]",
    "x_f": "floor filter x_f [rad/s]",
}


def _case(trace: Trace) -> tuple[str, float]:
    mpc = trace.config["mpc"]
    return mpc["controller"], float(trace.config["run"]["offset_m"])


def _number(fig_id: str) -> str:
    chapter, num = fig_id.removeprefix("fig").split("_")
    return f"{chapter}.{int(num)}"


def _caption(fig_id: str, trace: Trace, what: str) -> str:
    ctl, offset = _case(trace)
    return (
        f"Figure {_number(fig_id)}: {what}\n{ctl}: {CONTROLLERS[ctl]}, {offset:g} m initial offset"
    )


def draw_state(trace: Trace, fig_id: str) -> Figure:
    """Even figures 3.2-3.32: true state (solid) and EKF estimate (dashed), one panel each."""
    fig, axes = new_figure(3, 2, height_in=6.5)
    estimated = trace.x_hat is not None and "estimator" in trace.groups
    for ax, name in zip(axes, trace.x.names, strict=True):
        ax.plot(trace.t, trace.x.col(name), color=COLORS["true"], label="true")
        if estimated:
            ax.plot(
                trace.t, trace.x_hat.col(name), "--", color=COLORS["estimate"], label="EKF estimate"
            )
        ax.set_ylabel(STATE_LABELS[name])
        ax.set_xlabel(f"time [{trace.t_units}]")
    axes[0].legend(loc="best")
    what = "AUV real state and EKF state estimate" if estimated else "AUV real state"
    fig.suptitle(_caption(fig_id, trace, what))
    return fig


def draw_io_trajectory(trace: Trace, fig_id: str) -> Figure:
    """Odd figures 3.3-3.33: (a) rudder beta and measured y; (b) earth-fixed trajectory."""
    fig, (ax_b, ax_y, ax_p) = new_figure(3, 1, height_in=7.0)
    ax_b.step(trace.t, trace.u.values[:, 0], where="post", color=COLORS["input"])
    bound = trace.config["mpc"]["beta_max_rad"]
    for s in (-1, 1):
        ax_b.axhline(s * bound, color=COLORS["bound"], ls=":", lw=0.8)
    ax_b.set_ylabel("rudder beta [rad]")
    ax_b.set_title("(a) control input and measured output", loc="left")
    ax_y.plot(
        trace.t,
        trace.y.values[:, 0],
        color=COLORS["measurement"],
        lw=0.8,
        label="measured y = kappa + noise",
    )
    ax_y.axhline(0.0, color=COLORS["setpoint"], ls="--", lw=0.8, label="target (10 m altitude)")
    ax_y.set_ylabel("y [m]")
    ax_y.set_xlabel(f"time [{trace.t_units}]")
    ax_y.legend(loc="best")
    pos = trace.extra["position"]
    x_c, depth = pos.col("x_c"), -pos.col("z_c")
    ax_p.plot(x_c, depth, color=COLORS["true"], label="AUV trajectory")
    ax_p.axvline(
        x_c[0],
        color=COLORS["setpoint"],
        ls="--",
        lw=0.8,
        label="theta_v = -pi/2 (vertical descent)",
    )
    ax_p.plot(x_c[0], depth[0], "o", color=COLORS["true"], ms=4)
    ax_p.set_xlabel("x_c [m] (earth-fixed)")
    ax_p.set_ylabel("-z_c [m] (up)")
    ax_p.set_title("(b) trajectory in the earth-fixed frame", loc="left")
    ax_p.legend(loc="best")
    fig.suptitle(_caption(fig_id, trace, "control input, output and trajectory"))
    return fig


def draw_condition(const_weight: Trace, state_weight: Trace, fig_id: str) -> Figure:
    """Figs 3.34/3.35: condition number of the QP Hessian (3.43), constant vs (3.34) weight."""
    fig, (ax,) = new_figure(1, 1, height_in=3.2)
    for trace, color in ((const_weight, COLORS["estimate"]), (state_weight, COLORS["true"])):
        ctl, _ = _case(trace)
        ax.semilogy(
            trace.t,
            trace.groups["controller"]["cond_hessian"],
            color=color,
            label=f"{ctl}: {CONTROLLERS[ctl]}",
        )
    _, offset = _case(const_weight)
    ax.set_xlabel(f"time [{const_weight.t_units}]")
    ax.set_ylabel("cond(H), 2-norm [-]")
    ax.legend(loc="best")
    fig.suptitle(
        f"Figure {_number(fig_id)}: Hessian condition number (3.43), constant vs\n"
        f"state-dependent input weight (3.34), {offset:g} m initial offset"
    )
    return fig


def sweep_success(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (controller, offset) of the offset sweep's rows: runs, successes (``converged``:
    |kappa| < 1.5 m over the last 20 s and no loop), share with its Wilson 95 % interval,
    median settling time of the successes, failed (raised or lost) runs."""
    cells = []
    for (ctl, offset), cell in frame.groupby(["mpc.controller", "run.offset_m"]):
        ok = cell[cell["status"] == "ok"]
        success = ok["converged"] > 0.5
        n = len(ok)
        lo, hi = wilson(int(success.sum()), n) if n else (np.nan, np.nan)
        cells.append(
            {
                "controller": ctl,
                "offset_m": float(offset),
                "runs": n,
                "successes": int(success.sum()),
                "p_success": float(success.mean()) if n else np.nan,
                "ci_low": lo,
                "ci_high": hi,
                "median_settling_s": float(ok.loc[success, "settling_time_s"].median()),
                "failed_runs": int(len(cell) - n),
            }
        )
    return pd.DataFrame(cells)


REFERENCE_CONTROLLER = "C7"  # the nonlinear MPC: the yardstick of the closed-loop cost


def cost_ratio(frame: pd.DataFrame) -> pd.DataFrame:
    """Closed-loop cost of each run over C7's on the same offset and seed (paired), for the
    rows of the offset sweep that ran; columns controller, offset_m, seed, ratio."""
    ok = frame[frame["status"] == "ok"]
    keys = ["run.offset_m", "run.seed"]
    ref = ok[ok["mpc.controller"] == REFERENCE_CONTROLLER].set_index(keys)["closed_loop_cost"]
    paired = ok.join(ref.rename("reference_cost"), on=keys, how="inner")
    return pd.DataFrame(
        {
            "controller": paired["mpc.controller"],
            "offset_m": paired["run.offset_m"].astype(float),
            "seed": paired["run.seed"],
            "ratio": paired["closed_loop_cost"] / paired["reference_cost"],
        }
    )


def nmpc_sweep_rows(frame: pd.DataFrame) -> list[dict[str, object]]:
    """tableS3_2: C3 vs C4 vs C7 over the offset sweep (medians over the seeds)."""
    success = sweep_success(frame).set_index(["controller", "offset_m"])
    ratio = cost_ratio(frame).groupby(["controller", "offset_m"])["ratio"].median()
    ok = frame[frame["status"] == "ok"]
    rows = []
    for (ctl, offset), cell in ok.groupby(["mpc.controller", "run.offset_m"]):
        if ctl not in ("C3", "C4", "C7"):
            continue
        key = (ctl, float(offset))
        rows.append(
            {
                "controller": ctl,
                "offset_m": float(offset),
                "seeds": int(success.loc[key, "runs"]),
                "P(success)": float(success.loc[key, "p_success"]),
                "cost / C7 cost (median)": float(ratio.get(key, np.nan)),
                "settling_time_s (median)": float(success.loc[key, "median_settling_s"]),
                "input_total_variation_rad (median)": float(cell["input_total_variation"].median()),
                "median_step_time_ms": 1e3 * float(cell["median_step_time_s"].median()),
                "max_step_time_ms": 1e3 * float(cell["max_step_time_s"].max()),
            }
        )
    return sorted(rows, key=lambda r: (r["offset_m"], r["controller"]))


def draw_sweep(frame: pd.DataFrame) -> Figure:
    """figS3_1 (beyond the thesis): success probability per controller and initial offset
    (successes / seeds in each cell; Wilson intervals in tableS3_1), settling time and
    closed-loop cost over C7's, from the offset sweep's rows (one per run and seed)."""
    cells = sweep_success(frame)
    ratios = cost_ratio(frame).groupby(["controller", "offset_m"])["ratio"].median()
    fig, (ax_ok, ax_ts, ax_cost) = new_figure(3, 1, height_in=9.0)
    controllers = sorted(cells["controller"].unique())
    offsets = sorted(cells["offset_m"].unique())
    grid_p = cells.pivot(index="controller", columns="offset_m", values="p_success")
    grid_p = grid_p.reindex(index=controllers, columns=offsets)
    ax_ok.imshow(grid_p.to_numpy(), cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for c in cells.itertuples():
        i, j = controllers.index(c.controller), offsets.index(c.offset_m)
        text = f"{c.successes}/{c.runs}" + (f"\n{c.failed_runs} err" if c.failed_runs else "")
        ax_ok.text(j, i, text, ha="center", va="center", fontsize=6.5)
    ax_ok.set_xticks(range(len(offsets)), [f"{o:g}" for o in offsets])
    ax_ok.set_yticks(range(len(controllers)), controllers)
    ax_ok.grid(False)
    ax_ok.set_xlabel("initial offset [m]")
    seeds = int(cells["runs"].max() + cells["failed_runs"].max())
    ax_ok.set_title(
        f"(a) successes of {seeds} altimeter-noise seeds: |kappa| < 1.5 m over the last 20 s, "
        "no loop (colour: share)",
        loc="left",
        fontsize=8,
    )
    for ctl in controllers:
        c = cells[cells["controller"] == ctl].sort_values("offset_m")
        line = ax_ts.plot(c["offset_m"], c["median_settling_s"], "o-", ms=3, label=ctl)[0]
        if ctl in ratios.index.get_level_values(0):
            r = ratios.loc[ctl]
            ax_cost.plot(r.index, r.values, "o-", ms=3, color=line.get_color(), label=ctl)
    ax_ts.set_xlabel("initial offset [m]")
    ax_ts.set_ylabel("settling time [s]")
    ax_ts.set_title("(b) median settling time of the successful runs", loc="left")
    ax_ts.legend(loc="upper left", ncols=4, fontsize="small")
    ax_cost.set_yscale("log")
    ax_cost.axhline(1.0, color="0.5", lw=0.8)
    ax_cost.set_xlabel("initial offset [m]")
    ax_cost.set_ylabel(f"cost / {REFERENCE_CONTROLLER} cost")
    ax_cost.set_title(
        f"(c) closed-loop cost (3.30 with R = R_c, true state) over {REFERENCE_CONTROLLER}'s "
        "on the same seed, median",
        loc="left",
        fontsize=8,
    )
    fig.suptitle(
        f"Figure S3.1 (beyond the thesis): AUV offset sweep, {controllers[0]}-{controllers[-1]}"
    )
    return fig


def sweep_success_rows(frame: pd.DataFrame) -> list[dict[str, object]]:
    """tableS3_1: per controller and offset, successes of the seeds with the Wilson 95 %
    interval (the numbers of figS3_1 (a))."""
    return [
        {
            "controller": c.controller,
            "offset_m": c.offset_m,
            "seeds": c.runs,
            "successes": c.successes,
            "P(success)": c.p_success,
            "Wilson 95 % low": c.ci_low,
            "Wilson 95 % high": c.ci_high,
            "settling_time_s (median)": c.median_settling_s,
            "failed runs": c.failed_runs,
        }
        for c in sweep_success(frame).itertuples()
    ]


def table_rows(traces: list[Trace]) -> list[dict[str, object]]:
    """table3_1: one row per run, metrics recomputed from the datasets."""
    from empc_cli.metrics.auv import auv_metrics

    rows = []
    for trace in traces:
        ctl, offset = _case(trace)
        m = auv_metrics(trace)
        rows.append(
            {
                "controller": ctl,
                "offset_m": offset,
                "converged": bool(m["converged"]),
                "looped": bool(m["looped"]),
                "settling_time_s": m["settling_time_s"],
                "input_total_variation_rad": m["input_total_variation"],
                "max_abs_delta_beta_rad": m["max_abs_delta_beta"],
                "reversals": int(m["reversals"]),
                "median_cond_hessian": m["median_cond_hessian_transient"],
                "max_cond_hessian": m["max_cond_hessian_transient"],
                "median_step_time_ms": 1e3 * m["median_step_time_s"],
                "ekf_kappa_rms_error_m": m["ekf_kappa_rms_error_m"],
            }
        )
    return sorted(rows, key=lambda r: (r["controller"], r["offset_m"]))


def fmt(value: object) -> str:
    if isinstance(value, float):
        return "nan" if np.isnan(value) else f"{value:.3g}"
    return str(value)


def nmpc_rows(traces: list[Trace]) -> list[dict[str, object]]:
    """table3_2: C3 vs C4 vs C7 per offset (beyond the thesis)."""
    from empc_cli.metrics.auv import auv_metrics

    rows = []
    for trace in traces:
        ctl, offset = _case(trace)
        m = auv_metrics(trace)
        rows.append(
            {
                "controller": ctl,
                "offset_m": offset,
                "converged": bool(m["converged"]),
                "closed_loop_cost": m["closed_loop_cost"],
                "settling_time_s": m["settling_time_s"],
                "input_total_variation_rad": m["input_total_variation"],
                "non_optimal_steps": m["non_optimal_steps"],
                "median_step_time_ms": 1e3 * m["median_step_time_s"],
                "max_step_time_ms": 1e3 * m["max_step_time_s"],
            }
        )
    return sorted(rows, key=lambda r: (r["offset_m"], r["controller"]))


def draw_nmpc(*traces: Trace) -> Figure:
    """figS3_2 (beyond the thesis): altitude error of C3, C4, C7 per offset; step times."""
    from empc_cli.metrics.auv import closed_loop_cost

    offsets = sorted({_case(tr)[1] for tr in traces})
    fig, axes = new_figure(len(offsets) + 1, 1, height_in=2.0 * (len(offsets) + 1))
    styles = {"C3": ":", "C4": "--", "C7": "-"}
    for trace in traces:
        ctl, offset = _case(trace)
        ax = axes[offsets.index(offset)]
        cost = closed_loop_cost(trace)
        ax.plot(trace.t, trace.x.col("kappa"), styles[ctl], label=f"{ctl}: cost {cost:.3g}")
        ax.set_title(f"({chr(ord('a') + offsets.index(offset))}) from {offset:g} m", loc="left")
        ax.set_ylabel("kappa [m]")
        ax.legend(loc="upper right", fontsize="small")
        if offset == offsets[-1]:
            step_ms = 1e3 * trace.groups["controller"]["step_time_s"]
            axes[-1].plot(trace.t, step_ms, styles[ctl], lw=0.8, label=ctl)
    axes[-1].set_yscale("log")
    axes[-1].set_ylabel("step time [ms]")
    axes[-1].set_xlabel(f"time [{traces[0].t_units}]")
    letter = chr(ord("a") + len(offsets))
    axes[-1].set_title(f"({letter}) controller step time from {offsets[-1]:g} m", loc="left")
    axes[-1].legend(loc="upper right", fontsize="small")
    fig.suptitle(
        "Figure S3.2 (beyond the thesis): C3 (LTV, R_c) vs C4 (LTV, R(k))\n"
        "vs C7 (SQP nonlinear MPC, R_c)"
    )
    return fig

"""Figures 5.2-5.5, Table 5.3, the sensitivity map figS5_1 / tableS5_1 (section 5.3), and
the particle-filter companions figS5_3 / tableS5_3 (beyond the thesis)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from empc_cli.claims import run_metrics
from empc_cli.core.trace import Trace
from empc_cli.report.style import COLORS, new_figure, title

from .metrics import BAND, pbr_metrics

FILTER_LABELS = {
    "ekf": "EKF",
    "ukf": "UKF",
    "ukf-param": "UKF with mu_max estimation",
    "pf": "PF",
    "pf-param": "PF with mu_max estimation",
}
FILTER_COLORS = {
    "ekf": COLORS["model"],
    "ukf": COLORS["estimate"],
    "ukf-param": COLORS["input"],
    "pf": COLORS["setpoint"],
    "pf-param": COLORS["bound"],
}
THESIS_MSE = {"ekf": 13.60, "ukf": 6.12, "ukf-param": 6.12}  # Table 5.3
SWEEP_MEASUREMENTS = {  # run.measurement -> table cell
    "thesis": "thesis (UKF zero-order hold, EKF at samples)",
    "zoh": "zero-order hold, every filter",
    "samples": "sample instants, every filter",
}
NONE = "—"  # a table cell with no value (no thesis number, no mu_max estimate)


def _filter(trace: Trace) -> str:
    return str(trace.config["estimator"]["filter"])


def _source(trace: Trace) -> str:
    return str(trace.metrics.get("data_source", ""))


def _how(trace: Trace) -> str:
    """The run's handling of the irregular TIC samples, for a title."""
    return {
        "thesis": "zero-order hold for the UKFs, sample instants for the EKF (thesis)",
        "zoh": "zero-order hold for every filter",
        "samples": "sample instants for every filter",
    }[str(trace.config["run"]["measurement"])]


def _how_drawn(trace: Trace) -> str:
    """As :func:`_how`, for a figure of UKFs and particle filters only (no EKF drawn)."""
    measurement = str(trace.config["run"]["measurement"])
    if measurement == "thesis":
        return "zero-order hold (as the thesis's UKFs)"
    return _how(trace)


def _counts(ax, trace: Trace) -> None:
    data = trace.groups["data"]
    ax.plot(data["t_offline"], data["X_offline"], "*", ms=5, color="k", label="offline counts")


def draw_batch(trace: Trace) -> Figure:
    """Fig 5.2: UKF in simulated batch mode, biomass and TIC (estimate vs truth)."""
    fig, (ax_x, ax_c) = new_figure(2, height_in=5.0)
    t = trace.t
    ax_x.plot(t, trace.x.col("X"), color=COLORS["true"], label="true X")
    ax_x.plot(t, trace.x_hat.col("X"), "--", color=COLORS["estimate"], label="UKF estimate")
    ax_x.fill_between(
        t,
        (1 - BAND) * trace.x.col("X"),
        (1 + BAND) * trace.x.col("X"),
        alpha=0.15,
        color=COLORS["true"],
        label=f"±{BAND:.0%} of true X",
    )
    ax_x.set_ylabel("X [1e9 cell/l]")
    ax_x.legend(loc="upper left")
    ax_c.plot(
        t, 1e3 * trace.y.values[:, 0], ".", ms=2, color=COLORS["measurement"], label="TIC measured"
    )
    ax_c.plot(t, 1e3 * trace.x.col("TIC"), color=COLORS["true"], label="true TIC")
    ax_c.plot(t, 1e3 * trace.x_hat.col("TIC"), "--", color=COLORS["estimate"], label="UKF estimate")
    ax_c.set_ylabel("TIC [mmol/l]")
    ax_c.set_xlabel("time [h]")
    ax_c.legend(loc="upper right")
    for ax, letter in zip((ax_x, ax_c), "ab", strict=True):
        ax.set_title(f"({letter})", loc="left")
    title(fig, "fig5_02", f"UKF estimation, simulated batch mode (seed {trace.seed})")
    return fig


def draw_data(trace: Trace) -> Figure:
    """Fig 5.3: the continuous-mode inputs and measurements the filters receive."""
    fig, (ax_f, ax_c, ax_x) = new_figure(3, height_in=6.4)
    t = trace.t
    ax_f.step(t, trace.u.col("F_in"), where="post", color=COLORS["input"])
    ax_f.set_ylabel("F_in [l/h]")
    tic = trace.y.values[:, 0]
    k = np.isfinite(tic)
    ax_c.plot(t[k], 1e3 * tic[k], ".", ms=3, color=COLORS["measurement"], label="TIC samples")
    ax_c.step(
        t[k],
        1e3 * tic[k],
        where="post",
        lw=0.6,
        color=COLORS["measurement"],
        label="zero-order hold",
    )
    ax_c.set_ylabel("TIC [mmol/l]")
    ax_c.legend(loc="upper right")
    _counts(ax_x, trace)
    if trace.x is not None:
        ax_x.plot(t, trace.x.col("X"), color=COLORS["true"], label="true X (surrogate)")
    ax_x.set_ylabel("X [1e9 cell/l]")
    ax_x.set_xlabel("time [h]")
    ax_x.legend(loc="upper left")
    for ax, letter in zip((ax_f, ax_c, ax_x), "abc", strict=True):
        ax.set_title(f"({letter})", loc="left")
    what = _source(trace).upper() if _source(trace) == "synthetic surrogate" else _source(trace)
    title(
        fig,
        "fig5_03",
        f"continuous-mode input and output data\n{what}, seed {trace.seed}\n"
        "(the laboratory data of Becerra-Celis et al. 2008 are not public)",
    )
    return fig


def draw_estimates(*traces: Trace) -> Figure:
    """Fig 5.4: (a) biomass estimates of the three filters and the counts, (b) errors."""
    fig, (ax_x, ax_e) = new_figure(2, height_in=5.5)
    first = traces[0]
    if first.x is not None:
        ax_x.plot(first.t, first.x.col("X"), color=COLORS["true"], lw=1.6, label="true X")
    _counts(ax_x, first)
    for tr in traces:
        f = _filter(tr)
        ax_x.plot(tr.t, tr.x_hat.col("X"), color=FILTER_COLORS[f], label=FILTER_LABELS[f])
        ref = (
            tr.x.col("X")
            if tr.x is not None
            else np.interp(tr.t, tr.groups["data"]["t_offline"], tr.groups["data"]["X_offline"])
        )
        ax_e.plot(tr.t, tr.x_hat.col("X") - ref, color=FILTER_COLORS[f], label=FILTER_LABELS[f])
    ax_x.set_ylabel("X [1e9 cell/l]")
    ax_x.legend(loc="lower right")
    ax_e.axhline(0.0, color=COLORS["bound"], lw=0.8)
    ax_e.set_ylabel("X_hat - X [1e9 cell/l]")
    ax_e.set_xlabel("time [h]")
    ax_e.legend(loc="best")
    ax_x.set_title("(a) biomass estimates", loc="left")
    ref_name = "true X" if first.x is not None else "interpolated counts"
    ax_e.set_title(f"(b) estimation error against the {ref_name}", loc="left")
    title(
        fig,
        "fig5_04",
        f"biomass estimation, continuous culture\n{_source(first)}, seed {first.seed}; "
        f"TIC samples: {_how(first)}",
    )
    return fig


def draw_mu(trace: Trace) -> Figure:
    """Fig 5.5: mu_max estimate with ±2 sd, identified (model) and true (surrogate) value."""
    fig, (ax_m, ax_s) = new_figure(2, height_in=5.0)
    t = trace.t
    mu = trace.x_hat.col("mu_max")
    sd = np.sqrt(trace.groups["estimator"]["P"][:, 2, 2])
    ax_m.fill_between(
        t, mu - 2 * sd, mu + 2 * sd, color=COLORS["estimate"], alpha=0.2, label="±2 sd"
    )
    ax_m.plot(t, mu, color=COLORS["estimate"], label="UKF estimate")
    ax_m.axhline(
        trace.config["model"]["mu_max"],
        color=COLORS["model"],
        ls="--",
        label="identified (model) value",
    )
    if trace.x is not None:
        ax_m.axhline(
            trace.config["continuous"]["mu_max_true"],
            color=COLORS["true"],
            label="true value (surrogate)",
        )
    ax_m.set_ylabel("mu_max [1/h]")
    ax_m.legend(loc="lower right", ncol=2)
    ax_s.plot(t, sd**2, color=COLORS["estimate"])
    ax_s.set_ylabel("var(mu_max) [1/h^2]")
    ax_s.set_xlabel("time [h]")
    ax_m.set_title("(a) estimate", loc="left")
    ax_s.set_title("(b) UKF error covariance", loc="left")
    title(
        fig,
        "fig5_05",
        f"mu_max estimate, continuous culture\n{_source(trace)}, seed {trace.seed}; "
        f"TIC samples: {_how(trace)}",
    )
    return fig


def _samples_of(trace: Trace) -> str:
    """How the filter of ``trace`` saw the irregular TIC samples (table cell)."""
    from .run import holds_samples

    how = "zero-order hold" if holds_samples(trace.config) else "sample instants"
    m = str(trace.config["run"]["measurement"])
    return how + (" (thesis)" if m == "thesis" else "")


def _quartiles(values: list[float]) -> tuple[float, float, float]:
    if not values:
        return (float("nan"),) * 3
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return float(med), float(q1), float(q3)


def _num(value: float, digits: int) -> str:
    return NONE if not np.isfinite(value) else f"{value:.{digits}f}"


def table5_3_rows(
    figure: list[Trace], seeds: list[dict[str, Trace]]
) -> tuple[list[dict[str, object]], list[dict[str, str]]]:
    """Table 5.3: per filter, the figure seed's MSE and the median [quartiles] over the claim
    seeds (``seeds``: one {case: trace} per seed, same cases as ``figure``); (CSV rows,
    printed rows). MSE with two decimals as in the thesis, times in whole hours."""
    rows, shown = [], []
    n = len(seeds)
    for tr in figure:
        f = _filter(tr)
        m = run_metrics(tr, pbr_metrics)
        per_seed = [run_metrics(batch[tr.case], pbr_metrics) for batch in seeds]

        def stat(key: str, per_seed=per_seed) -> tuple[float, float, float]:
            return _quartiles([float(x.get(key, float("nan"))) for x in per_seed])

        mse, counts, late, enter = (
            stat(k) for k in ("mse_true", "mse_counts", "mse_true_after_300h", "t_enter15_h")
        )
        thesis = THESIS_MSE[f] if tr.config["run"]["measurement"] == "thesis" else float("nan")
        rows.append(
            {
                "filter": FILTER_LABELS[f],
                "TIC samples": _samples_of(tr),
                "seed": tr.seed,
                "MSE vs true X (seed)": m.get("mse_true", float("nan")),
                "MSE vs counts (seed)": m["mse_counts"],
                "seeds": n,
                "MSE vs true X median": mse[0],
                "MSE vs true X q1": mse[1],
                "MSE vs true X q3": mse[2],
                "MSE vs counts median": counts[0],
                "MSE vs true X after 300 h median": late[0],
                "t to enter ±15 % median [h]": enter[0],
                "thesis MSE (Table 5.3)": thesis,
            }
        )
        shown.append(
            {
                "filter": FILTER_LABELS[f],
                "TIC samples": _samples_of(tr),
                f"MSE vs true X, seed {tr.seed}": _num(m.get("mse_true", float("nan")), 2),
                f"MSE vs true X, median [quartiles] of {n} seeds": (
                    f"{_num(mse[0], 2)} [{_num(mse[1], 2)}, {_num(mse[2], 2)}]" if n else NONE
                ),
                "MSE vs counts, median": _num(counts[0], 2),
                "MSE after 300 h, median": _num(late[0], 2),
                "t to enter ±15 % [h], median": _num(enter[0], 0),
                "thesis MSE (Table 5.3)": _num(thesis, 2),
            }
        )
    return rows, shown


def tableS5_3_rows(traces: list[Trace]) -> list[dict[str, object]]:
    """Companion of Table 5.3 with the particle filters and the time per filter step.

    Table 5.3 itself keeps the thesis's three filters and its column of thesis values; the
    particle filters have no thesis value (section 5.1 sets them aside for their cost).
    """
    rows = []
    for tr in traces:
        m = run_metrics(tr, pbr_metrics)
        step = m.get("median_filter_step_time_s", float("nan"))
        rows.append(
            {
                "filter": FILTER_LABELS[_filter(tr)],
                "MSE vs counts": m["mse_counts"],
                "MSE vs true X": m.get("mse_true", float("nan")),
                "MSE vs true X after 300 h": m.get("mse_true_after_300h", float("nan")),
                "t to enter ±15 % [h]": m.get("t_enter15_h", float("nan")),
                "mu_max at the end [1/h]": m.get("mu_max_end", NONE),
                "median time per filter step [ms]": 1e3 * step,
                "thesis MSE (Table 5.3)": THESIS_MSE.get(_filter(tr), NONE),
            }
        )
    return rows


def draw_pf(ukf: Trace, ukf_param: Trace, pf: Trace, pf_param: Trace) -> Figure:
    """figS5_3: particle filters vs UKFs, biomass estimates and mu_max with ±2 sd."""
    fig, (ax_x, ax_m) = new_figure(2, height_in=5.5)
    if ukf.x is not None:
        ax_x.plot(ukf.t, ukf.x.col("X"), color=COLORS["true"], lw=1.6, label="true X")
    _counts(ax_x, ukf)
    for tr in (ukf, ukf_param, pf, pf_param):
        f = _filter(tr)
        ax_x.plot(tr.t, tr.x_hat.col("X"), color=FILTER_COLORS[f], label=FILTER_LABELS[f])
    ax_x.set_ylabel("X [1e9 cell/l]")
    ax_x.legend(loc="upper left", ncol=2)
    for tr in (ukf_param, pf_param):
        f, mu = _filter(tr), tr.x_hat.col("mu_max")
        sd = np.sqrt(tr.groups["estimator"]["P"][:, 2, 2])
        ax_m.fill_between(tr.t, mu - 2 * sd, mu + 2 * sd, color=FILTER_COLORS[f], alpha=0.1)
        ax_m.plot(tr.t, mu, color=FILTER_COLORS[f], label=f"{FILTER_LABELS[f]} (±2 sd)")
    ax_m.axhline(ukf.config["model"]["mu_max"], color=COLORS["model"], ls="--", label="model")
    if ukf.x is not None:
        ax_m.axhline(ukf.config["continuous"]["mu_max_true"], color=COLORS["true"], label="true")
    ax_m.set_ylabel("mu_max [1/h]")
    ax_m.set_xlabel("time [h]")
    ax_m.legend(loc="lower right", ncol=2)
    ax_x.set_title("(a) biomass estimates", loc="left")
    ax_m.set_title("(b) mu_max estimates (5.53b)", loc="left")
    n = int(pf.config["estimator"]["pf_particles"])
    title(
        fig,
        "figS5_3",
        f"particle filter ({n} particles) vs UKF, beyond the thesis\n"
        f"{_source(ukf)}, seed {ukf.seed}; TIC: {_how_drawn(ukf)}",
    )
    return fig


def sensitivity_rows(frame: pd.DataFrame) -> list[dict[str, object]]:
    """Per (TIC handling, X_hat0, sd X0) of the sensitivity sweep's rows (one per run,
    metrics only): median MSE vs true X per filter and the share of seeds where the UKF beats
    the EKF."""
    frame = frame.assign(**{"run.measurement": frame.get("run.measurement", "thesis")})
    keys = ["run.measurement", "continuous.X_hat0", "continuous.sd_X0"]
    ok = frame[frame["status"] == "ok"]
    failed_runs = frame[frame["status"] != "ok"].groupby(keys).size()
    rows = []
    for (how, x0, sd), cell in ok.groupby(keys, sort=False):
        mse = cell.pivot(index="run.seed", columns="estimator.filter", values="mse_true")
        paired = mse.dropna(subset=["ekf", "ukf"])
        row: dict[str, object] = {
            "TIC samples": SWEEP_MEASUREMENTS.get(str(how), str(how)),
            "X_hat0 [1e9 cell/l]": float(x0),
            "sd X in P0 [1e9 cell/l]": float(sd),
        }
        for f in mse.columns:
            row[f"median MSE {FILTER_LABELS[f]}"] = float(mse[f].median())
        row["median EKF/UKF MSE ratio"] = float((paired["ekf"] / paired["ukf"]).median())
        row["UKF < EKF (share of seeds)"] = float((paired["ukf"] < paired["ekf"]).mean())
        if "ukf-param" in mse:
            row["UKF+mu < EKF (share of seeds)"] = float(
                (paired["ukf-param"] < paired["ekf"]).mean()
            )
        row["seeds"] = len(paired)
        row["failed runs"] = int(failed_runs.get((how, x0, sd), 0))
        rows.append(row)
    return rows


def draw_sensitivity(frame: pd.DataFrame) -> Figure:
    """figS5_1: EKF/UKF MSE ratio and share of UKF wins over X_hat0 x sd(X) in P0, from the
    rows of the sensitivity sweep (metrics-only table)."""
    rows = sensitivity_rows(frame)
    handling = rows[0]["TIC samples"]  # the spec's first handling (the thesis's)
    rows = [r for r in rows if r["TIC samples"] == handling]
    xs = sorted({float(r["X_hat0 [1e9 cell/l]"]) for r in rows})
    sds = sorted({float(r["sd X in P0 [1e9 cell/l]"]) for r in rows})
    ratio = np.full((len(sds), len(xs)), np.nan)
    wins = np.full_like(ratio, np.nan)
    for r in rows:
        i = sds.index(float(r["sd X in P0 [1e9 cell/l]"]))
        j = xs.index(float(r["X_hat0 [1e9 cell/l]"]))
        ratio[i, j] = float(r["median EKF/UKF MSE ratio"])
        wins[i, j] = float(r["UKF < EKF (share of seeds)"])
    fig, axes = new_figure(1, 2, height_in=3.9)
    limit = float(np.nanmax(np.abs(np.log2(ratio))))
    for ax, values, name, fmt, bar in (
        (axes[0], np.log2(ratio), "(a) median MSE ratio EKF/UKF", "{:.2f}", "log2(EKF/UKF) [-]"),
        (axes[1], wins, "(b) seeds with UKF < EKF", "{:.0%}", "share of seeds [-]"),
    ):
        ratio_panel = fmt == "{:.2f}"
        im = ax.imshow(
            values,
            origin="lower",
            cmap="RdBu",
            aspect="auto",
            vmin=-limit if ratio_panel else 0.0,
            vmax=limit if ratio_panel else 1.0,
        )
        for i in range(len(sds)):
            for j in range(len(xs)):
                cell = ratio[i, j] if ratio_panel else wins[i, j]
                strong = abs(im.norm(values[i, j]) - 0.5) > 0.3  # dark cell: white text
                ax.text(
                    j,
                    i,
                    fmt.format(cell),
                    ha="center",
                    va="center",
                    fontsize=9,
                    color="white" if strong else "black",
                )
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(sds)), [f"{s:g}" for s in sds])
        ax.set_xlabel("X_hat0 [1e9 cell/l] (true X0 = 1.8)")
        ax.set_ylabel("sd of X in P0 [1e9 cell/l]")
        ax.set_title(name, loc="left")
        ax.grid(False)
        fig.colorbar(im, ax=ax, location="bottom", label=bar, shrink=0.8)
    n = max(int(r["seeds"]) for r in rows)
    title(
        fig,
        "figS5_1",
        "the EKF/UKF ordering depends on the initial guess and P0\n"
        f"surrogate, {n} seeds per cell, MSE vs true X; TIC samples: {handling}",
    )
    return fig

"""Robustness figures (figS3_3, figS4_1, figS5_4) and tables (tableS3_3, tableS4_1, tableS5_4):
per claim, the share of plausible parameter sets on which the thesis's statement holds
(``empc robustness``; rows from ``runs.robustness.summarise``)."""

from __future__ import annotations

import pandas as pd
from matplotlib.figure import Figure

from empc_cli.core.robustness import HOLDS_ROBUSTLY, LABELS, STRUCTURAL
from empc_cli.report.style import new_figure, title

LABEL_COLORS = dict(zip(LABELS, ("#2e8b57", "#edae49", "#d1495b"), strict=True))


def draw(frame: pd.DataFrame, fig_id: str, experiment: str) -> Figure:
    """Claim x share with its Wilson 95 % interval; colour = label, open marker = a claim
    that is a FINDING on the spec's own calibration."""
    n = len(frame)
    fig, (ax,) = new_figure(1, 1, height_in=max(2.5, 0.22 * n + 1.2))
    y = list(range(n))[::-1]
    for yi, row in zip(y, frame.itertuples(index=False), strict=True):
        color = LABEL_COLORS[row.label]
        finding = row[2] == "FINDING"  # "default verdict"
        ax.plot([row.ci95_low, row.ci95_high], [yi, yi], color=color, lw=2.0, solid_capstyle="butt")
        ax.plot(
            row.share,
            yi,
            "o",
            ms=5,
            color=color,
            markerfacecolor="white" if finding else color,
        )
    for x in (STRUCTURAL, HOLDS_ROBUSTLY):
        ax.axvline(x, color="0.5", lw=0.8, ls="--")
    ax.set_yticks(y, [f"{c} ({s})" for c, s in zip(frame["claim"], frame["sets"], strict=True)])
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("share of parameter sets on which the thesis's statement holds")
    handles = [ax.plot([], [], "s", color=c, label=lbl)[0] for lbl, c in LABEL_COLORS.items()] + [
        ax.plot([], [], "o", color="0.3", markerfacecolor="white", label="FINDING on the spec")[0]
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize="small")
    sets = int(frame["sets"].max())
    title(fig, fig_id, f"claims of {experiment} over {sets} parameter sets from the priors")
    ax.set_title(
        "n per claim in brackets; bars: Wilson 95 % interval; dashed: 10 %, 90 %",
        loc="left",
        fontsize=8,
    )
    return fig


def table_rows(frame: pd.DataFrame) -> list[dict[str, object]]:
    return frame.to_dict("records")

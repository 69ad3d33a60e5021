"""One figure style for every chapter: fonts readable at thesis print size, fixed colours."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

COLORS = {
    "true": "#1f3b73",  # true plant state
    "estimate": "#d1495b",  # estimator output
    "setpoint": "#2e8b57",  # reference / set-point
    "model": "#edae49",  # model parameters used by the controller
    "input": "#00798c",
    "measurement": "#7f7f7f",
    "bound": "#444444",
}

RC = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "figure.titlesize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
    "savefig.dpi": 150,
    "figure.constrained_layout.use": True,
}


def new_figure(nrows: int, ncols: int = 1, height_in: float | None = None) -> tuple[Figure, list]:
    """A figure of thesis text width (6.3 in) with ``nrows x ncols`` axes, flattened."""
    with plt.rc_context(RC):
        fig, axes = plt.subplots(
            nrows, ncols, figsize=(6.3, height_in or 1.7 * nrows + 0.6), squeeze=False
        )
    return fig, list(axes.ravel())


def save(fig: Figure, out_dir: Path, fig_id: str) -> list[Path]:
    """Write ``<fig_id>.png`` and ``.pdf`` and close the figure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{fig_id}.{ext}" for ext in ("png", "pdf")]
    with plt.rc_context(RC):
        for p in paths:
            fig.savefig(p)
    plt.close(fig)
    return paths

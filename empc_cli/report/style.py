"""One figure style for every chapter: fonts readable at thesis print size, fixed colours.

The rules every figure follows (``tests/test_figure_layout.py`` checks them on every
registered figure):

- one title format, ``Figure 4.9: ...`` / ``Figure S5.2: ...`` (:func:`title`);
- every text inside the canvas: :func:`finish` wraps a title wider than its figure or axes;
- legends off the data: a legend covering more than ``LEGEND_MAX_SHARE`` of a line's points
  in its axes is moved outside the axes, to the right (:func:`finish`);
- dimensionless axes are labelled ``[-]``; PNG at ``DPI`` (>= 150) dots per inch.

A library's manners: figures are :class:`~matplotlib.figure.Figure` objects on their own Agg
canvas (no pyplot, no backend switched: a notebook's inline backend stays as it is), and the
style ``RC`` applies only to the rcParams the caller left at matplotlib's defaults, so a
user's ``matplotlibrc``, ``rcParams`` or ``--style`` wins. How a figure is exported
(formats, dpi, style, title) is a :class:`Look`; PDFs embed TrueType (Type 42) fonts.
"""

from __future__ import annotations

import io
import re
import textwrap
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import NamedTuple

import matplotlib
import matplotlib.style
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.text import Text

from empc_cli.core.files import atomic_write
from empc_cli.core.overrides import closest
from empc_cli.errors import EmpcError

DPI = 150
LEGEND_MAX_SHARE = 0.01  # a legend may cover at most 1 % of any line's points in its axes
LEGEND_LABEL_CHARS = 28  # labels of a legend moved outside the axes wrap at this width
_FIG_ID = re.compile(r"^fig(S?)(\d+)_0*(\d+)$")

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
    "savefig.dpi": DPI,
    "figure.constrained_layout.use": True,
}


_NO_LAYOUT = {"figure.autolayout": False, "figure.constrained_layout.use": False}
# every export: text stays text in a PDF (TrueType, Type 42), not Type 3 glyph procedures
_EXPORT = {"pdf.fonttype": 42, "ps.fonttype": 42}
FORMATS = ("png", "pdf", "svg")


class Look(NamedTuple):
    """How figures are exported: file formats, raster dpi, a matplotlib style (a name of
    ``matplotlib.style.available`` or a file, applied over ``RC``), the title drawn or not."""

    formats: tuple[str, ...] = ("png", "pdf")
    dpi: int = DPI
    style: str | None = None
    title: bool = True


DEFAULT_LOOK = Look()


def check_style(style: str) -> str:
    """``style`` as a name of matplotlib's styles or an existing style file (absolute)."""
    if style in matplotlib.style.available or style == "default":
        return style
    path = Path(style).expanduser()
    if path.is_file():
        try:
            matplotlib.rc_params_from_file(str(path), use_default_template=False)
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise EmpcError(f"--style {style}: not a matplotlib style file ({exc})") from None
        return str(path.absolute())
    names = sorted(matplotlib.style.available)
    raise EmpcError(
        f"--style {style!r} is neither a file nor a matplotlib style{closest(style, names)}"
    )


def rc() -> dict[str, object]:
    """``RC`` less the rcParams the caller has set (those that differ from matplotlib's
    defaults: a ``matplotlibrc``, ``rcParams[...] = ...`` or a style)."""
    params, defaults = matplotlib.rcParams, matplotlib.rcParamsDefault
    return {k: v for k, v in RC.items() if params[k] == defaults[k]}


@contextmanager
def rc_context(look: Look = DEFAULT_LOOK) -> Iterator[None]:
    """The figure style for drawing and saving: ``look.style`` (if any) over the caller's
    rcParams, ``RC`` where neither set a value; restored on exit."""
    with ExitStack() as stack:
        if look.style is not None:
            stack.enter_context(matplotlib.style.context(look.style))
        stack.enter_context(matplotlib.rc_context(rc()))
        yield


def new_figure(nrows: int, ncols: int = 1, height_in: float | None = None) -> tuple[Figure, list]:
    """A figure of thesis text width (6.3 in) with ``nrows x ncols`` axes, flattened, on its
    own Agg canvas (pyplot and its backend untouched)."""
    with matplotlib.rc_context(rc()):
        fig = Figure(figsize=(6.3, height_in or 1.7 * nrows + 0.6))
        FigureCanvasAgg(fig)
        axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, list(axes.ravel())


def figure_number(fig_id: str) -> str:
    """``fig4_09`` -> ``4.9``, ``figS5_2`` -> ``S5.2``."""
    match = _FIG_ID.match(fig_id)
    if not match:
        raise ValueError(f"not a figure id: {fig_id!r}")
    supplement, chapter, number = match.groups()
    return f"{supplement}{chapter}.{number}"


def title(fig: Figure, fig_id: str, text: str) -> Text:
    """The figure's title in the one format: ``Figure 5.4: <text>``."""
    return fig.suptitle(f"Figure {figure_number(fig_id)}: {text}")


def _wrap_to(text: Text, width_px: float, renderer, fig: Figure) -> None:
    """Re-wrap ``text`` (paragraph by paragraph) until its extent fits ``width_px``; ``fig``
    is the root figure (a text of a subfigure cannot redraw on its own)."""
    lines = text.get_text().split("\n")
    chars = max(len(line) for line in lines)
    while text.get_window_extent(renderer).width > width_px and chars > 20:
        chars = int(chars * 0.9)
        text.set_text("\n".join(textwrap.fill(line, chars) for line in lines))
        lay_out(fig)


def line_points_covered(legend: Legend, line: Line2D) -> float:
    """Share of ``line``'s points inside the legend's box (display coordinates). A line
    drawn with a line style is sampled along its segments (10 points each), so a straight
    line of two points (axhline) counts where it runs under the legend."""
    xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if not xy.size:
        return 0.0
    if line.get_linestyle() not in ("None", "", " ") and len(xy) > 1:
        f = np.linspace(0.0, 1.0, 10, endpoint=False)[None, :, None]
        xy = np.concatenate(
            [(xy[:-1, None, :] + f * (xy[1:, None, :] - xy[:-1, None, :])).reshape(-1, 2), xy]
        )
    box = legend.get_window_extent()
    inside = (xy[:, 0] >= box.x0) & (xy[:, 0] <= box.x1) & (xy[:, 1] >= box.y0)
    return float(np.mean(inside & (xy[:, 1] <= box.y1)))


def legend_covers_data(ax: Axes) -> bool:
    """The axes' legend (inside the axes) covers more than LEGEND_MAX_SHARE of a line."""
    legend = ax.get_legend()
    if legend is None or legend.get_bbox_to_anchor() is not ax.bbox:
        return False  # no legend, or one anchored outside the axes
    return any(line_points_covered(legend, line) > LEGEND_MAX_SHARE for line in ax.lines)


def lay_out(fig: Figure) -> None:
    """Lay the figure out for its current texts: its layout engine's pass, the one a draw
    starts with, without the draw (a draw's artists would be drawn into a renderer that
    keeps nothing; the files are each drawn once more anyway). A figure without an engine
    is drawn (its texts' and legends' places are fixed by a draw)."""
    engine = fig.get_layout_engine()
    if engine is None or not fig.axes:
        fig.draw_without_rendering()
        return
    try:
        engine.execute(fig)
    except ValueError:  # as Figure.draw: a layout that cannot be made leaves the last one
        pass


def finish(fig: Figure) -> Figure:
    """Apply the layout rules of the module docstring to a drawn figure.

    The figure is laid out (:func:`lay_out`), titles are wrapped (that changes the layout;
    :func:`_wrap_to` lays out again after each change, so the figure is laid out for its
    final texts), then legends are checked on that layout; a legend placed by
    ``loc="best"`` is placed anew for every layout, so the check is repeated after each move
    until nothing moves.
    """
    lay_out(fig)
    renderer = fig.canvas.get_renderer()
    if fig._suptitle is not None:
        _wrap_to(fig._suptitle, 0.98 * fig.bbox.width, renderer, fig)
    for ax in fig.axes:
        for t in (ax.title, ax._left_title, ax._right_title):
            if t.get_text():
                _wrap_to(t, ax.bbox.width, renderer, fig)
    for attempt in range(3):
        if attempt:  # the layout after a move (the first check sees the last layout above)
            lay_out(fig)
        covering = [ax for ax in fig.axes if legend_covers_data(ax)]
        if not covering:
            break
        for ax in covering:
            _move_legend_outside(ax)
    return fig


def _move_legend_outside(ax: Axes) -> None:
    """The axes' legend to the right of the axes, labels wrapped, same font size."""
    legend = ax.get_legend()
    size = legend.texts[0].get_fontsize() if legend.texts else None
    labels = [textwrap.fill(t.get_text(), LEGEND_LABEL_CHARS) for t in legend.texts]
    ax.legend(
        legend.legend_handles,
        labels,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=size,
        title=legend.get_title().get_text() or None,
    )


def save(fig: Figure, out_dir: Path, fig_id: str, look: Look = DEFAULT_LOOK) -> list[Path]:
    """Apply :func:`finish`, write ``<fig_id>.<format>`` for each of ``look.formats`` (raster
    at ``look.dpi``), without its title when ``look.title`` is false."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{fig_id}.{ext}" for ext in look.formats]
    if not look.title and fig._suptitle is not None:
        fig._suptitle.remove()
        fig._suptitle = None
    with rc_context(look):
        finish(fig)
    # finish's last layout pass laid the figure out; keep that layout for every file. No
    # layout engine at all (not "none", whose placeholder engine makes savefig draw the figure once
    # more before printing it): each file is one draw (docs/performance.md, fifth pass).
    # Each file through the guarded writer (core/files.py): drawn into memory, then written
    # atomically, so a killed or failed report never leaves a torn figure (not fsynced: a
    # figure is redrawn when its cache key does not match).
    with rc_context(look), matplotlib.rc_context({**_NO_LAYOUT, **_EXPORT}):
        fig.set_layout_engine(None)
        for p in paths:
            buffer = io.BytesIO()
            fig.savefig(buffer, format=p.suffix[1:], dpi=look.dpi)
            atomic_write(p, buffer.getvalue(), sync=False)
    return paths

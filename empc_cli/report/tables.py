"""Tables written as CSV, Markdown and LaTeX next to the figures (``results/tables/``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd


def write_table(
    rows: list[dict[str, object]],
    out_dir: Path,
    table_id: str,
    fmt: Callable[[object], str] = str,
    note: str = "",
    latex: bool = True,
    caption: str = "",
    display: list[dict[str, str]] | None = None,
) -> list[Path]:
    """``<table_id>.csv`` (full precision), ``.md`` and ``.tex`` (formatted by ``fmt``).

    ``display``: the Markdown / LaTeX cells instead of ``fmt`` of ``rows`` (a table whose
    printed cell joins several CSV columns, e.g. a median with its quartiles); ``caption``:
    the LaTeX caption. A "±" in a header or cell is written as ``\\pm`` in LaTeX.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / f"{table_id}.csv", out_dir / f"{table_id}.md"
    pd.DataFrame(rows).to_csv(csv_path, index=False)
    shown = display if display is not None else [{h: fmt(v) for h, v in r.items()} for r in rows]
    header = list(shown[0]) if shown else []
    lines = [f"| {' | '.join(header)} |", f"|{'---|' * len(header)}"]
    lines += [f"| {' | '.join(r[h] for h in header)} |" for r in shown]
    md_path.write_text((note + "\n\n" if note else "") + "\n".join(lines) + "\n")
    if not latex:
        return [csv_path, md_path]
    tex_path = out_dir / f"{table_id}.tex"
    frame = pd.DataFrame(shown, columns=header)
    tex = frame.to_latex(
        index=False, escape=True, label=f"tab:{table_id}", caption=caption or None
    ).replace("±", "$\\pm$")
    tex_path.write_text((f"% {note}\n" if note else "") + tex)
    return [csv_path, md_path, tex_path]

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
) -> list[Path]:
    """``<table_id>.csv`` (full precision), ``.md`` and ``.tex`` (formatted by ``fmt``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / f"{table_id}.csv", out_dir / f"{table_id}.md"
    pd.DataFrame(rows).to_csv(csv_path, index=False)
    header = list(rows[0]) if rows else []
    lines = [f"| {' | '.join(header)} |", f"|{'---|' * len(header)}"]
    lines += [f"| {' | '.join(fmt(r[h]) for h in header)} |" for r in rows]
    md_path.write_text((note + "\n\n" if note else "") + "\n".join(lines) + "\n")
    if not latex:
        return [csv_path, md_path]
    tex_path = out_dir / f"{table_id}.tex"
    frame = pd.DataFrame([{h: fmt(r[h]) for h in header} for r in rows])
    tex = frame.to_latex(index=False, escape=True, label=f"tab:{table_id}")
    tex_path.write_text((f"% {note}\n" if note else "") + tex)
    return [csv_path, md_path, tex_path]

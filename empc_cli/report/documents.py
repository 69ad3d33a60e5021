"""The gallery and the report, rendered from one collection of records."""

from __future__ import annotations

from pathlib import Path

from empc_cli.report.gallery import write_gallery
from empc_cli.report.markdown import write_report
from empc_cli.report.records import collect


def write_documents(results: Path, out: Path) -> tuple[Path, Path]:
    """The gallery ``index.html`` and the report ``REPORT.md``, rendered from one
    :func:`~empc_cli.report.records.collect` of ``results`` (figures and tables in ``out``)."""
    data = collect(results, out)
    return write_gallery(results, out, data), write_report(results, out, data)

"""Every figure of the figure catalogue (a team note kept beside the checkout, not part of it;
skipped when absent) is registered in figure_specs()."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from empc_cli.report.catalogue import figure_specs
from empc_cli.report.gallery import THESIS_FIGURES

CATALOGUE = Path(__file__).resolve().parents[2] / "shared" / "FIGURES.md"
# Fig 3.1 (AUV reference frames) is in the thesis and in issue 6 (Build 2) but in no table
# of the catalogue; with it the thesis has the 62 figures issue 6 counts.
NOT_IN_TABLES = {"fig3_01"}
THESIS_COUNT = 62


def catalogue_ids(text: str) -> set[str]:
    """Figure ids in the first column of the catalogue's tables: 1.1, 3.2, 3.3, 3.22-3.33."""
    ids: set[str] = set()
    for line in text.splitlines():
        if not line.startswith("|"):
            continue
        first = line.split("|")[1].strip()
        if first.lower().startswith("table"):
            continue
        for a, b, c in re.findall(r"(\d+)\.(\d+)(?:\s*-\s*\d+\.(\d+))?", first):
            ids.update(f"fig{a}_{n:02d}" for n in range(int(b), int(c or b) + 1))
    return ids


def _catalogue() -> set[str]:
    if not CATALOGUE.is_file():
        pytest.skip(f"catalogue {CATALOGUE} not found (outside the project checkout)")
    return catalogue_ids(CATALOGUE.read_text()) | NOT_IN_TABLES


def test_parser_reads_single_lists_and_ranges():
    text = "| fig | x |\n|---|---|\n| 1.1 | a |\n| 3.2, 3.3 | b |\n| 3.22-3.25 | c |\n"
    text += "| 4.14 (a, b) | d |\n| Table 5.3 | e |\n| figs | prose 9.9 |\n"
    assert catalogue_ids(text) == {
        "fig1_01",
        "fig3_02",
        "fig3_03",
        "fig3_22",
        "fig3_23",
        "fig3_24",
        "fig3_25",
        "fig4_14",
    }


def test_catalogue_has_the_62_thesis_figures_and_the_gallery_lists_them():
    ids = _catalogue()
    assert len(ids) == THESIS_COUNT, sorted(ids)
    assert set(THESIS_FIGURES) == ids


def test_every_catalogue_figure_is_registered():
    missing = sorted(_catalogue() - set(figure_specs()))
    assert not missing, f"figures in FIGURES.md not in figure_specs(): {', '.join(missing)}"

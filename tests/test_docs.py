"""The documents stay true: links and paths exist, the generated documents are current, the
README stays a front door, and no file points outside the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from empc_cli import docs
from empc_cli.report.markdown import REPORT_FILE, chapter_anchors
from empc_cli.report.records import slug

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# Written by `make all-figures` or the examples (never committed): a link or path may name them.
GENERATED = (
    f"results/{REPORT_FILE}",
    "results/index.html",
    "results/claims.json",
    "results/traces/",
    "results/figures/",
    "results/tables/",
    "results/sweeps/",
    "results/examples/",  # examples/*.py write their figures there
)
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\s]+)`")
TOP_LEVEL = ("empc_cli/", "tests/", "experiments/", "docs/", "benchmarks/", "results/", ".ci/")
# Built from parts so that this file does not match itself.
OUTSIDE = re.compile(
    "shared" + "/" + r"|(?<![\w.~:/-])/(?:work|root|home|Users|mnt|opt|srv)/",
)


def _repository_files() -> list[Path]:
    """Tracked files (or, outside a git checkout, the source folders)."""
    try:
        listed = subprocess.run(
            ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.split()
        files = [ROOT / name for name in listed]
    except (OSError, subprocess.CalledProcessError):
        files = [
            p
            for folder in ("empc_cli", "tests", "experiments", "docs", "benchmarks", ".ci")
            for p in (ROOT / folder).rglob("*")
        ] + [ROOT / n for n in ("README.md", "Makefile", "pyproject.toml")]
    new = [ROOT / "docs" / p.name for p in (ROOT / "docs").glob("*.md")]  # not added yet
    return sorted({p for p in [*files, *new] if p.is_file()})


def _anchors(path: Path) -> set[str]:
    """Heading anchors (GitHub slugs) and explicit ``id``s of a Markdown file."""
    text = path.read_text()
    headings = {slug(m[1]) for m in re.finditer(r"^#+ (.+)$", text, flags=re.M)}
    return headings | set(re.findall(r'<a id="([^"]+)"', text))


def _generated(rel: str) -> bool:
    return any(rel == g or (g.endswith("/") and rel.startswith(g)) for g in GENERATED)


def _link_problems(document: Path) -> list[str]:
    problems = []
    for target in LINK.findall(document.read_text()):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto: not checked offline
        path_part, _, anchor = target.partition("#")
        path = (document.parent / path_part).resolve() if path_part else document
        rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
        if _generated(rel):
            if rel == f"results/{REPORT_FILE}" and anchor and anchor not in chapter_anchors():
                problems.append(f"{target}: the report has no anchor {anchor!r}")
            continue
        if not path.exists():
            problems.append(f"{target}: no such file")
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            problems.append(f"{target}: no heading or id {anchor!r} in {rel}")
    return problems


def _path_problems(document: Path) -> list[str]:
    problems = []
    for token in CODE.findall(document.read_text()):
        if not token.startswith(TOP_LEVEL) or re.search(r"[<>*{}\[\]|]", token):
            continue  # not a path, or a pattern (results/traces/<experiment>/...)
        rel = token.split(":", 1)[0].rstrip(".,")
        if not _generated(rel) and not (ROOT / rel).exists():
            problems.append(f"`{token}`: no such path")
    return problems


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: p.name)
def test_every_relative_link_and_named_path_exists(document):
    assert not _link_problems(document) + _path_problems(document)


def test_the_link_check_can_fail():
    bad = ROOT / "docs" / ".probe.md"  # in docs/, so that its relative links resolve there
    bad.write_text(
        "[x](nowhere.md) [y](trace-format.md#no-such-heading) "
        "[z](../results/REPORT.md#no-anchor) `empc_cli/none.py:f` [ok](sweeps.md)\n"
    )
    try:
        assert len(_link_problems(bad)) == 3 and len(_path_problems(bad)) == 1
    finally:
        bad.unlink()


def test_readme_is_a_front_door():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 150
    head = "\n".join(lines[:25])  # the two commands come first
    assert "make all-figures" in head and "make test" in head


def test_no_file_names_a_path_outside_the_repository():
    offenders = []
    for path in _repository_files():
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue  # binary
        for n, line in enumerate(text.splitlines(), start=1):
            if OUTSIDE.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:80]}")
    assert not offenders, "\n".join(offenders)


def test_outside_pattern_matches_what_it_should():
    assert OUTSIDE.search("see " + "shared" + "/NOTES.md")
    assert OUTSIDE.search("(see /" + "work/x)") and OUTSIDE.search('"/' + 'home/me"')
    assert not OUTSIDE.search("results/traces/auv/x.h5 and docs/trace-format.md")
    assert not OUTSIDE.search("https://example.org/home/x")


def test_cli_doc_is_the_generated_text():
    assert (ROOT / "docs" / "cli.md").read_text() == docs.cli_markdown(), (
        "docs/cli.md is stale: run `make docs` (python -m empc_cli.docs)"
    )


def test_cli_doc_lists_every_command_and_option():
    text = docs.cli_markdown()
    for command in ("empc run auv", "empc sweep", "empc check", "empc report", "empc all"):
        assert f"`{command}`" in text
    for option in ("`--controller`", "`--offset`", "`--seeds`", "`--scheduler`", "`--only`"):
        assert option in text


def test_equation_index_is_the_generated_one():
    page = (ROOT / "docs" / "architecture.md").read_text()
    assert docs.with_index(page) == page, (
        "the equation index of docs/architecture.md is stale: run `make docs`"
    )


def test_equation_index_finds_citations_in_their_function(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "m.py").write_text(
        '"""Module text (2.8)."""\n\n\nclass A:\n    def f(self):\n'
        "        return 1  # prediction (3.42), not (10.5) nor (0.9, 0.3)\n\n\n"
        "def g():\n    pass  # PE split (4.28b)\n"
    )
    sites = docs.equation_sites(package)
    expected = {"2.8": ["pkg/m.py:(module)"], "3.42": ["pkg/m.py:A.f"], "4.28b": ["pkg/m.py:g"]}
    assert sites == expected


def test_robustness_blocks_are_generated_from_the_studies():
    """README's count of structural FINDINGs, docs/robustness.md's results and the
    alternative calibrations of docs/deviations.md are the text generated from the
    committed studies (results/robustness/), never typed."""
    for path, text in docs.robustness_blocks().items():
        assert path.read_text() == text, (
            f"the robustness block of {path.relative_to(ROOT)} is stale: run `make docs`"
        )


def test_a_robustness_block_needs_its_markers():
    start, end = docs._markers("robustness summary")
    assert docs.with_block(f"a {start} old {end} b", "robustness summary", "new") == (
        f"a {start}\n\nnew\n\n{end} b"
    )
    with pytest.raises(ValueError, match="markers"):
        docs.with_block("no markers", "robustness summary", "new")

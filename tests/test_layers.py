"""Import contracts of the layout (docs/architecture.md): read from the source, every import
counted (module level and inside functions, so a lazy import cannot hide a back-edge).

1. The library (everything outside ``empc_cli/studies/`` and the front) imports no study.
2. A study imports the library only: never another study, never the front.
3. The front (``cli.py``, ``api.py``, ``docs.py``, the report's catalogue, records, gallery,
   markdown and ledger) reaches studies only through the registry (``core/registry.py``).
4. No import cycle between modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "empc_cli"
STUDIES = "empc_cli.studies"
FRONT = {
    "empc_cli",
    "empc_cli.__main__",
    "empc_cli.cli",
    "empc_cli.api",
    "empc_cli.docs",
    *(
        f"empc_cli.report.{m}"
        for m in (
            "catalogue",
            "records",
            "gallery",
            "markdown",
            "documents",
            "ledger",
            "thesis_like",
        )
    ),
}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str, source: str, known: set[str], package: bool = False) -> set[str]:
    """The empc_cli modules that module ``name`` (its ``source``) imports: ``from a import b``
    counts as ``a.b`` when that is a module, else as ``a``."""
    package = name if package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in known else base)
    return {m for m in found if m in known and m != name}


def graph(extra: dict[str, str] | None = None) -> dict[str, set[str]]:
    """Module -> the modules it imports; ``extra``: more modules (name -> source), for tests."""
    sources = {
        n: (p.read_text(encoding="utf-8"), p.name == "__init__.py") for n, p in modules().items()
    }
    sources |= {n: (s, False) for n, s in (extra or {}).items()}
    return {n: imports(n, s, set(sources), init) for n, (s, init) in sources.items()}


def study_of(module: str) -> str | None:
    """``auv`` for ``empc_cli.studies.auv.run``; None outside a study package."""
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[:2] == ["empc_cli", "studies"] else None


def is_study(module: str) -> bool:
    return module == STUDIES or module.startswith(STUDIES + ".")


def violations(extra: dict[str, str] | None = None) -> list[str]:
    found = []
    for module, targets in graph(extra).items():
        for target in sorted(targets):
            edge = f"{module} -> {target}"
            if is_study(module):
                other = study_of(target)
                if target in FRONT:
                    found.append(f"study imports the front: {edge}")
                elif other is not None and other != study_of(module):
                    found.append(f"study imports another study: {edge}")
            elif is_study(target):
                where = "front" if module in FRONT else "library"
                found.append(f"{where} imports a study (not through the registry): {edge}")
    return found


def cycles() -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan). Left out: the
    package root (``empc_cli/__init__`` only re-exports the API, lazily) and an import of
    a module's own parent package (importing a module imports its parents anyway)."""
    edges = {
        m: {t for t in ts if t != "empc_cli" and not m.startswith(t + ".")}
        for m, ts in graph().items()
        if m != "empc_cli"
    }
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


# Back-edges not yet removed: none may be added, and the test fails when one disappears
# too, so these lists stay true (both empty since issue 17).
KNOWN_BREACHES: set[str] = set()
KNOWN_CYCLES: list[list[str]] = []


def test_the_import_contracts_hold():
    assert set(violations()) == KNOWN_BREACHES


def test_no_import_cycle():
    assert cycles() == KNOWN_CYCLES


@pytest.mark.parametrize(
    "source, expected",
    [
        ("from empc_cli.studies.pbr import model\n", "library imports a study"),
        ("def f():\n    from empc_cli.studies.auv.run import run\n", "library imports a study"),
    ],
)
def test_a_back_edge_is_caught(source, expected):
    """The checker can fail: a lazy or module-level import of a study from core is found."""
    found = violations({"empc_cli.core.probe": source})
    assert any(v.startswith(expected) and "core.probe" in v for v in found)


def test_a_cycle_is_caught():
    edges = graph(
        {
            "empc_cli.core.probe_a": "import empc_cli.core.probe_b\n",
            "empc_cli.core.probe_b": "from empc_cli.core import probe_a\n",
        }
    )
    assert edges["empc_cli.core.probe_b"] == {"empc_cli.core.probe_a"}


def main() -> int:
    """``python tests/test_layers.py``: the contracts for ``make lint``, one line per breach."""
    problems = [v for v in violations() if v not in KNOWN_BREACHES]
    problems += [" -> ".join(c) for c in cycles() if c not in KNOWN_CYCLES]
    for line in problems:
        print(line)
    print(f"import contracts: {len(problems)} breaches")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What a worker process imports before its first task: the modules of the studies it will
run (their run, metrics and claims modules), by name. Used by the local cluster's launcher
(``core/local_cluster.py``, before it forks the workers) and by the engine's worker plugin
(``core/engine.py``, on a worker that joins a cluster)."""

from __future__ import annotations

from collections.abc import Sequence


def warm_process(names: Sequence[str]) -> None:
    """What a worker's first run of these studies would import: their run, metrics and
    claims modules (and the compiled C kernels those load). numba's kernels still load from
    their cache on their first call."""
    import importlib

    from empc_cli.core.runner import EXPERIMENTS

    for module in study_modules(names):
        importlib.import_module(module)
    for name in names:
        EXPERIMENTS[name].claims()


def study_modules(names: Sequence[str]) -> list[str]:
    """The modules of these studies' runs and claims, by name (a study package's ``run``
    module too, which its declaration imports only on the first run)."""
    import sys
    from importlib.util import find_spec

    from empc_cli.core.runner import EXPERIMENTS

    modules: list[str] = []
    for name in names:
        try:
            exp = EXPERIMENTS[name]
        except Exception:  # noqa: BLE001 - the task itself reports an unknown study
            continue
        for fn in (exp.run, exp.claims, exp.steps_of):
            module = getattr(fn, "__module__", None)
            if module and module not in modules:
                modules.append(module)
            # a study package declares its run lazily (its __init__ imports .run on the first
            # call): the run module itself is what a worker's first task would import
            package = sys.modules.get(module or "")
            run = f"{module}.run"
            if getattr(package, "__path__", None) and run not in modules and find_spec(run):
                modules.append(run)
    return modules

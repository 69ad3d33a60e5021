"""A study's callables imported on first use: :class:`Deferred` calls ``module.name`` (a
study's run, tables, claims, ...) importing ``module`` only then, so that declaring a study
(``empc list``, ``empc run`` of another study) imports none of its run, figure or claim
modules (start-up, docs/performance.md)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from empc_cli.errors import EmpcError


def _call(function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    return function(*args, **kwargs)


class Deferred:
    """``via(module.name, *args)`` on every call, ``module`` imported on the first; ``via``
    calls the attribute unless given (``list``: a fresh list of a module's ``CLAIMS``).
    A module or attribute that cannot be loaded is an :class:`EmpcError` naming both.

    Its ``__module__`` is ``module``, as for the attribute itself: the engine warms its
    workers with the modules of a study's run and claims by that name
    (``core/warm.py``, ``study_modules``). Pickled by its names (Dask ships the tasks
    that carry it)."""

    def __init__(self, module: str, name: str, via: Callable[..., Any] = _call) -> None:
        self.__module__ = module
        self._name, self._via = name, via
        self._target: Any = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self._target is None:
            try:  # a plug-in naming a module or attribute it lacks: one line, exit code 2
                self._target = getattr(importlib.import_module(self.__module__), self._name)
            except (ImportError, AttributeError) as exc:
                raise EmpcError(
                    f"study callable {self.__module__}.{self._name} cannot be loaded: {exc}"
                ) from None
        return self._via(self._target, *args, **kwargs)

    def __reduce__(self) -> tuple[type[Deferred], tuple[str, str, Callable[..., Any]]]:
        return Deferred, (self.__module__, self._name, self._via)

    def __repr__(self) -> str:
        return f"Deferred({self.__module__}.{self._name})"

"""The options of ``empc run <study>``, declared by the study (its ``OPTIONS``) as data: the
command line builds each study's command from them (no list of choices written twice)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Option:
    """One option: ``--name`` (or ``flag``), its type, choices or range, help text and the
    spec key its value overrides (None: the study's ``run_cases`` reads it)."""

    name: str  # Python name of the value ("all_cases"); --name with "_" -> "-" unless flag
    help: str
    key: str | None = None
    kind: type = str  # str, int, float, bool or Path
    choices: tuple[str, ...] | None = None
    required: bool = False
    minimum: int | None = None  # int: closed range
    maximum: int | None = None
    within: tuple[float, float] | None = None  # float: finite and in (low, high]
    flag: str | None = None  # the flag when it is not --name ("--all")

    def overrides(self, value: Any) -> dict[str, Any]:
        """``{key: value}`` for the spec (a Path as its text), {} without a key."""
        if self.key is None:
            return {}
        return {self.key: str(value) if isinstance(value, Path) else value}


def plain_cases(options: tuple[Option, ...], values: dict[str, Any]) -> list[dict[str, Any]]:
    """One case: each option with a spec key sets it (None: the spec's value)."""
    case: dict[str, Any] = {}
    for option in options:
        case |= option.overrides(values[option.name])
    return [case]

"""The exceptions that reach the user as one line: bad input (exit 2), a failed run (exit 1)."""

from __future__ import annotations

import sys


class EmpcError(Exception):
    """Bad input (unknown name, malformed spec, missing or corrupt trace): exit code 2."""


class RunFailed(Exception):
    """A run that started but could not finish (e.g. a non-finite state): exit code 1."""


def note(message: str) -> None:
    """One line on stderr that does not stop the command (a shifted time axis, outliers)."""
    print(f"empc: note: {message}", file=sys.stderr)


def interrupted(exc: BaseException | None) -> bool:
    """``exc`` is, or was caused by, a Ctrl-C: a KeyboardInterrupt, or an exception raised
    from one (typer's Exit(130); a SystemError when the signal tripped inside compiled code,
    numba's or a C extension's), which must stop the command, not count as a failed run."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False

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

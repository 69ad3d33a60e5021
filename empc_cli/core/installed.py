"""What is installed, read from the metadata folders on ``sys.path`` as importlib.metadata
finds them, without importing it: importlib.metadata, with the email parser, zipfile and
socket it imports, costs ~40 ms of every command's start-up, and its scan of every
distribution's entry points ~15 ms more (docs/performance.md, start-up). Wherever the path
holds what these functions do not read, they answer None and the caller asks
importlib.metadata itself.
"""

from __future__ import annotations

import os
import sys
from importlib.machinery import PathFinder

# importlib.metadata's read_text leaves these out (a distribution without that file)
_ABSENT = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)


def metadata_folders() -> list[str] | None:
    """The ``.dist-info`` and ``.egg-info`` entries of the folders on ``sys.path``, in
    importlib.metadata's order (the path's order, each folder's listing); None when the path
    holds what this does not read: a zip archive or an egg, or a distribution finder other
    than the path's."""
    finders = [f for f in sys.meta_path if hasattr(f, "find_distributions")]
    if finders != [PathFinder]:
        return None
    found = []
    for entry in sys.path:
        folder = entry or "."
        if os.path.isfile(folder) or folder.lower().endswith(".egg"):
            return None
        try:
            names = os.listdir(folder)
        except OSError:  # not a folder (importlib.metadata skips it too)
            continue
        found += [
            os.path.join(folder, name)
            for name in names
            if name.lower().endswith((".dist-info", ".egg-info"))
        ]
    return found


def _text(folder: str, name: str) -> str | None:
    """The file ``name`` of a metadata folder, "" when it has none (as importlib.metadata
    reads it); None when it cannot be read."""
    try:
        with open(os.path.join(folder, name), encoding="utf-8") as file:
            return file.read()
    except _ABSENT:
        return ""
    except (OSError, UnicodeDecodeError):
        return None


def version(distribution: str) -> str | None:
    """importlib.metadata's ``version(distribution)`` for a name without ``-``, ``_`` or
    ``.``: the first ``Version`` header of the first folder named ``distribution-*.dist-info``
    or ``distribution*.egg-info`` (any case), its METADATA, else its PKG-INFO; None when this
    cannot tell (see :func:`metadata_folders`; no such folder; a header block without a
    version)."""
    folders = metadata_folders()
    for folder in folders or ():
        stem = os.path.basename(folder).lower().rpartition(".")[0].partition("-")[0]
        if stem != distribution:
            continue
        text = _text(folder, "METADATA") or _text(folder, "PKG-INFO")
        for line in (text or "").splitlines(keepends=True):
            if line in ("\n", "\r\n"):  # the end of the headers
                break
            key, _, value = line.partition(":")
            if key.lower() == "version":  # the first, as email's parser takes it
                return value.lstrip(" \t").rstrip("\r\n")
        return None
    return None


def may_declare(group: str) -> bool | None:
    """False when no distribution on the path declares entry points of ``group`` (no
    entry_points.txt holds its name), True when one may; None when this cannot tell."""
    folders = metadata_folders()
    if folders is None:
        return None
    for folder in folders:
        text = _text(folder, "entry_points.txt")
        if text is None:
            return None
        if group in text:
            return True
    return False

"""``KEY=VALUE`` overrides of a spec from the command line (``empc run --set``, ``--grid``).

A key is a dotted spec key (``mpc.horizon``) or its unique leaf (``horizon``) or leaf stem
(``offset`` for ``run.offset_m``). A value is typed like the spec's default: numbers, booleans
(``true``/``false``), strings, and lists in TOML syntax (``[0.9, 0.3]``).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterable
from typing import Any

from empc_cli.errors import EmpcError


def flat_keys(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted key -> leaf value of a nested spec."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flat_keys(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def nearest(name: str, known: Iterable[str]) -> list[str]:
    """Up to three of the ``known`` dotted keys nearest to ``name``: by whole key, then by
    leaf name (every key with a near leaf)."""
    known = list(known)
    leaves: dict[str, list[str]] = {}
    for key in known:
        leaves.setdefault(key.rsplit(".", 1)[-1], []).append(key)
    near = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
    for leaf in difflib.get_close_matches(name.rsplit(".", 1)[-1], leaves, n=3, cutoff=0.6):
        near += leaves[leaf]
    return list(dict.fromkeys(near))[:3]


def closest(key: str, known: Iterable[str]) -> str:
    """``" (closest: a, b)"`` for an error message, or ``""`` when nothing is close."""
    near = nearest(key, known)
    return f" (closest: {', '.join(near)})" if near else ""


def dotted_key(name: str, key: str, defaults: dict[str, Any]) -> str:
    """The dotted key of ``key`` among the flat ``defaults`` of experiment ``name``."""
    if key in defaults:
        return key
    leaf = [k for k in defaults if k.rsplit(".", 1)[-1] == key]
    stem = [k for k in defaults if k.rsplit(".", 1)[-1].startswith(f"{key}_")]
    found = leaf or stem
    if len(found) == 1:
        return found[0]
    if found:
        raise EmpcError(f"ambiguous key {key!r} for {name}: {', '.join(found)}")
    raise EmpcError(f"unknown key {key!r} for {name}{closest(key, list(defaults))}")


def typed_value(dotted: str, default: Any, text: str) -> Any:
    """``text`` as a value of the type of ``default`` (the spec's value at ``dotted``)."""
    text = text.strip()
    if isinstance(default, bool):
        if text.lower() not in ("true", "false"):
            raise EmpcError(f"{dotted} takes true or false, got {text!r}")
        return text.lower() == "true"
    if isinstance(default, int | float):
        kind = type(default)
        try:
            value = kind(text) if kind is float else int(text)
        except ValueError:
            raise EmpcError(
                f"{dotted} takes {'a number' if kind is float else 'an integer'}, got {text!r}"
            ) from None
        if not math.isfinite(value):
            raise EmpcError(f"{dotted} must be finite, got {text!r}")
        return value
    if isinstance(default, list):
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            raise EmpcError(f"{dotted} takes a list like {default!r}, got {text!r}") from None
        if not isinstance(value, list):
            raise EmpcError(f"{dotted} takes a list like {default!r}, got {text!r}")
        return value
    return text


def parse_set(name: str, items: list[str], defaults: dict[str, Any]) -> dict[str, Any]:
    """``["mpc.horizon=40", "offset=50"]`` -> ``{"mpc.horizon": 40, "run.offset_m": 50.0}``."""
    flat = flat_keys(defaults)
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise EmpcError(f"malformed --set {item!r} (use KEY=VALUE, e.g. mpc.horizon=40)")
        dotted = dotted_key(name, key.strip(), flat)
        out[dotted] = typed_value(dotted, flat[dotted], text)
    return out


def coerce(dotted: str, default: Any, value: Any) -> Any:
    """A Python ``value`` for ``dotted`` checked against the type of the spec's ``default``
    (a string is parsed as on the command line; an int is accepted for a float)."""
    if isinstance(value, str) and not isinstance(default, str):
        return typed_value(dotted, default, value)
    if isinstance(default, bool) or isinstance(value, bool):
        if not (isinstance(default, bool) and isinstance(value, bool)):
            raise EmpcError(f"{dotted} takes {type(default).__name__}, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int | float):
        if not math.isfinite(value):
            raise EmpcError(f"{dotted} must be finite, got {value!r}")
        return float(value)
    if not isinstance(value, type(default)):
        raise EmpcError(f"{dotted} takes {type(default).__name__}, got {value!r}")
    return value

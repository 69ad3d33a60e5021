"""Experiment specs: TOML files in ``experiments/``, CLI overrides, canonical hashing.

A spec is a nested dict of tables. ``resolve`` applies overrides (dotted keys that must
already exist in the spec, so a typo is an error rather than a silently ignored value) and
returns the fully resolved config that goes into the trace.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import tomllib
from pathlib import Path
from typing import Any

from empc_cli.errors import EmpcError

EXPERIMENTS_DIR = Path(__file__).resolve().parent.parent / "experiments"
PRIORS_TABLE = "priors"
CLAIMS_FILE = "claims.json"  # the claim ledger, in the results folder
BASELINE_FILE = Path("results/baseline/metrics.json")  # the committed metric baseline


def spec_path(experiment: str, directory: Path | None = None) -> Path:
    """Path of the spec file of an experiment family (``pe-mpc`` -> ``pe_mpc.toml``)."""
    return (directory or EXPERIMENTS_DIR) / f"{experiment.replace('-', '_')}.toml"


def load_spec(path: Path) -> dict[str, Any]:
    """Read a TOML spec; any problem becomes a one-line :class:`EmpcError`."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise EmpcError(f"cannot read spec {path}: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise EmpcError(f"malformed spec {path}: {exc}") from None


def load_priors(experiment: str, directory: Path | None = None) -> dict[str, Any]:
    """The ``[priors]`` table of an experiment's spec (dotted key -> range or options), {} if
    none. It describes the robustness draws (``empc robustness``), never a run:
    ``runs.resolve_config`` validates and drops it, so it is never hashed nor passed to a
    run."""
    path = spec_path(experiment, directory)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise EmpcError(f"cannot read priors of {path}: {exc}") from None
    return dict(raw.get(PRIORS_TABLE, {}))


def resolve(spec: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Copy of ``spec`` with dotted-key ``overrides`` applied (``None`` values are skipped)."""
    config = pickle.loads(pickle.dumps(spec))  # a deep copy (of TOML data), ~10x deepcopy's speed
    for dotted, value in overrides.items():
        if value is None:
            continue
        *parents, leaf = dotted.split(".")
        table = config
        for key in parents:
            if not isinstance(table.get(key), dict):
                raise EmpcError(f"spec has no table [{key}] for override {dotted}")
            table = table[key]
        if leaf not in table:
            raise EmpcError(f"spec has no key {dotted}")
        table[leaf] = value
    return config


def get(config: dict[str, Any], dotted: str) -> Any:
    """Value at a dotted key, with a clear error when the spec lacks it."""
    node: Any = config
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise EmpcError(f"spec is missing {dotted}")
        node = node[key]
    return node


def canonical_json(config: dict[str, Any]) -> str:
    """The JSON text that is stored in a trace and hashed (sorted keys, no spaces)."""
    return json.dumps(config, sort_keys=True, separators=(",", ":"))


def config_sha256(config: dict[str, Any]) -> str:
    """SHA-256 of the canonical config JSON (docs/trace-format.md)."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()

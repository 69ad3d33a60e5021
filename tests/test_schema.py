"""The parameter schema: every default spec and case valid, priors stripped from the config,
overrides validated with the closest names, docs/parameters.md generated from it."""

from __future__ import annotations

from pathlib import Path

import pytest

from empc_cli.core.config import config_sha256, spec_path
from empc_cli.core.runner import EXPERIMENTS, resolve_config
from empc_cli.core.schema import validate_config, validate_overrides
from empc_cli.docs import parameters_markdown
from empc_cli.errors import EmpcError

ROOT = Path(__file__).resolve().parent.parent


def test_committed_parameter_reference_is_generated():
    committed = (ROOT / "docs" / "parameters.md").read_text()
    assert committed == parameters_markdown(), "regenerate: python -m empc_cli.docs"


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_every_registered_case_is_valid(name):
    exp = EXPERIMENTS[name]
    for overrides in exp.cases.values():
        validate_config(name, resolve_config(name, overrides))


def test_overrides_name_the_closest_key():
    with pytest.raises(EmpcError, match="closest known: mpc.horizon"):
        validate_overrides("auv", {"mpc.horizn": 12})
    with pytest.raises(EmpcError, match=r"run.offset_m = inf must be finite"):
        validate_overrides("auv", {"run.offset_m": float("inf")})
    with pytest.raises(EmpcError, match="must be an integer"):
        validate_overrides("auv", {"mpc.horizon": 12.5})
    with pytest.raises(EmpcError, match="must be one of C1"):
        validate_overrides("auv", {"mpc.controller": "C8"})
    validate_overrides("auv", {"mpc.horizon": 12, "run.offset_m": 50, "run.seed": None})


def _with_priors(tmp_path: Path, table: str) -> Path:
    """The default AUV spec with its own [priors] table (the last table) replaced by ``table``."""
    spec = tmp_path / "auv.toml"
    text = spec_path("auv").read_text()
    spec.write_text(f"[priors]\n{table}\n\n" + text[: text.index("\n[priors]")] + "\n")
    return spec


def test_priors_are_validated_and_not_part_of_the_config(tmp_path):
    spec = _with_priors(
        tmp_path, '"plant.mass_kg" = [150.0, 210.0]\n"mpc.qp_solver" = ["daqp", "clarabel"]'
    )
    config = resolve_config("auv", {}, spec)
    assert "priors" not in config
    assert config_sha256(config) == config_sha256(resolve_config("auv", {}))


@pytest.mark.parametrize(
    "table, fragment",
    [
        ('"plant.mass" = [150.0, 210.0]', "closest known: plant.mass_kg"),
        ('"plant.mass_kg" = [210.0, 150.0]', "low < high"),
        ('"plant.mass_kg" = [-1.0, 150.0]', "must be > 0"),
        ('"plant.mass_kg" = [inf, 150.0]', "finite"),
        ('"plant.mass_kg" = []', "[low, high]"),
        ('"mpc.qp_solver" = ["daqp", "osqp"]', "must be one of"),
    ],
)
def test_bad_priors(tmp_path, table, fragment):
    with pytest.raises(EmpcError, match="priors") as info:
        resolve_config("auv", {}, _with_priors(tmp_path, table))
    assert fragment in str(info.value)


@pytest.mark.parametrize("name", ["pbr", "pe-mpc", "unobservable", "auv"])
def test_a_seed_run_resolves_as_the_whole_spec_does(name: str):
    """resolve_config of a seed run (the validated config without the seed, then run.seed)
    gives the config the whole resolve and validation give; a bad seed is refused."""
    from empc_cli.core.config import load_spec, resolve

    exp = EXPERIMENTS[name]
    spec = load_spec(spec_path(name))
    spec.pop("sweep", None), spec.pop("priors", None)
    for case in list(exp.cases)[:4]:
        for seed in (0, 3, 2**40):
            overrides = {**exp.cases[case], "run.seed": seed}
            whole = resolve(spec, overrides)
            validate_config(name, whole)
            got = resolve_config(name, overrides)
            assert got == whole and config_sha256(got) == config_sha256(whole)
            assert got["run"]["seed"] == seed
    for bad in (-1, 1.5, True, "3", 2**64):
        with pytest.raises(EmpcError, match="run.seed"):
            resolve_config(name, {**exp.cases[case], "run.seed": bad})


def test_the_key_patterns_match_as_fnmatch_does():
    """schema.matches is fnmatch.fnmatchcase on every pattern of the schema's tables and
    every key of every spec (and on edge cases of '*': empty, repeated, overlapping)."""
    import fnmatch

    from empc_cli.core import schema
    from empc_cli.core.config import load_spec
    from empc_cli.core.overrides import flat_keys

    patterns = {p for table in (schema.RULES, schema.SHAPES) for e, p, _ in table}
    patterns |= {e for table in (schema.RULES, schema.SHAPES) for e, _, _ in table}
    patterns |= {r.left for r in schema.RELATIONS} | {r.experiment for r in schema.RELATIONS}
    patterns |= {"*", "**", "a*a", "*a*a*", "ab*ba", "x", "", "*?", "[ab]*"}
    names = {"", "a", "aa", "aba", "abba", "aXa", *EXPERIMENTS}
    for name in EXPERIMENTS:
        names |= set(flat_keys(load_spec(spec_path(name))))
    wrong = [
        (n, p) for n in names for p in patterns if schema.matches(n, p) != fnmatch.fnmatchcase(n, p)
    ]
    assert not wrong, wrong[:5]

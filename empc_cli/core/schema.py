"""Parameter schema of every experiment, derived from its default spec (experiments/*.toml).

The default spec declares the keys (every key it has is known and required, no other key is
allowed) and each key's type (that of its default value); :data:`RULES` adds the accepted
range or choices; the spec's comments on a key are its documentation (unit, provenance).
Every number must be finite. :func:`validate_config` checks a resolved run config,
:func:`validate_overrides` a set of dotted-key overrides (CLI options, ``--grid`` values,
``empc run --set``), :func:`validate_priors` the optional ``[priors]`` table of a spec.
docs/parameters.md is generated from it: ``python -m empc_cli.core.schema > docs/parameters.md``.
"""

from __future__ import annotations

import fnmatch
import math
import re
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from typing import Any

from empc_cli.core.config import spec_path
from empc_cli.core.overrides import flat_keys, nearest
from empc_cli.errors import EmpcError

SEED_MAX = 2**63 - 1  # seeds are stored as int64 HDF5 attributes
STEPS_MAX = 1_000_000  # closed-loop steps of one run (memory: arrays of steps x states)
# prediction horizon: the condensed QP's dense matrices grow as horizon^2 (10^4 took minutes
# and ~1 GiB to build before the first step); 1,000 is 33x the largest horizon of a spec
HORIZON_MAX = 1_000


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


@dataclass(frozen=True)
class Rule:
    """Accepted values of a parameter (each element of a list parameter)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False  # low itself excluded
    choices: tuple[str, ...] = ()
    pattern: str = ""  # text: a regular expression the whole value must match
    what: str = ""  # the pattern in words

    def text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.pattern:
            return self.what
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {_num(self.low)}")
        if self.high is not None:
            parts.append(f"<= {_num(self.high)}")
        return " and ".join(parts) or "finite"

    def problem(self, value: Any) -> str | None:
        """Why ``value`` (a scalar of the right type) is not accepted, or None."""
        if self.choices:
            return None if value in self.choices else f"must be {self.text()}"
        if self.pattern and isinstance(value, str):
            return None if re.fullmatch(self.pattern, value) else f"must be {self.text()}"
        if isinstance(value, str | bool):
            return None
        if not math.isfinite(value):
            return "must be finite"
        too_low = self.low is not None and (
            value <= self.low if self.low_open else value < self.low
        )
        if too_low or (self.high is not None and value > self.high):
            return f"must be {self.text()}"
        return None


POSITIVE = Rule(0.0, low_open=True)
# the usual range of the UKF's alpha is 1e-4 to 1 (Wan and van der Merwe); 1e-300 squared is 0
UKF_ALPHA = Rule(1e-4, 10.0)
# a label or case name becomes a file name: no separator, no "..", no leading dot or dash
NAME_PATTERN = r"(?!.*\.\.)[A-Za-z0-9_+=][A-Za-z0-9_.+=-]{0,99}|"
NAME_TEXT = "letters, digits and _ . + = - (no / or .., at most 100 characters), or empty"
NON_NEGATIVE = Rule(0.0)
PROBABILITY = Rule(0.0, 1.0)
FINITE = Rule()

# (experiment, dotted-key pattern) -> rule; the first match wins. "*" matches across dots.
RULES: tuple[tuple[str, str, Rule], ...] = (
    # choices
    ("auv", "mpc.controller", Rule(choices=("C1", "C2", "C3", "C4", "C5", "C6", "C7"))),
    ("auv", "plant.surge", Rule(choices=("held", "dynamic"))),
    ("auv", "mpc.terminal_weight", Rule(choices=("Q", "dare"))),
    ("auv", "mpc.input_matrix", Rule(choices=("3.42", "3.44"))),
    ("auv", "plant.crossflow", Rule(choices=("abs", "literal"))),
    ("auv", "run.estimator", Rule(choices=("ekf", "true"))),
    ("*", "*qp_solver", Rule(choices=("daqp", "clarabel"))),
    ("*", "*qp_method", Rule(choices=("daqp", "clarabel"))),
    ("unobservable", "estimator.filter", Rule(choices=("ekf", "ukf", "pf"))),
    ("pbr", "estimator.filter", Rule(choices=("ekf", "ukf", "ukf-param", "pf", "pf-param"))),
    ("pbr", "run.mode", Rule(choices=("batch", "continuous"))),
    ("pbr", "run.measurement", Rule(choices=("thesis", "zoh", "samples"))),
    ("pe-mpc", "run.model", Rule(choices=("fir", "ss"))),
    (
        "pe-mpc",
        "run.scenario",
        Rule(
            choices=("regulation", "setpoint", "base", "long-horizon", "small-rho")
            + ("full-state", "kalman", "full-state-arma", "kalman-arma")
        ),
    ),
    ("pe-mpc", "*pe_regressor", Rule(choices=("inputs", "arma"))),
    ("pe-mpc", "*pe_signal", Rule(choices=("input", "steady", "mean"))),
    ("pe-mpc", "*.estimator", Rule(choices=("none", "kalman"))),
    # counts, seeds, step indices
    ("pe-mpc", "*change_steps", NON_NEGATIVE),
    ("*", "*seed", Rule(0, SEED_MAX)),
    ("*", "*pf_stream", Rule(0, SEED_MAX)),
    ("*", "*pf_particles", Rule(2, 10_000_000)),
    ("*", "*steps", Rule(1, STEPS_MAX)),
    ("*", "*substeps", Rule(1, 1000)),
    ("*", "*horizon", Rule(1, HORIZON_MAX)),
    ("*", "*max_iterations", Rule(1, 10_000)),
    ("*", "*update_every", Rule(1)),
    ("*", "*n_lags", Rule(1, 100)),
    ("pe-mpc", "*.P", Rule(1, 10_000)),  # PE period
    ("*", "*step_k", NON_NEGATIVE),
    ("pe-mpc", "*sine_start", Rule(-1)),
    ("pe-mpc", "*setpoint_times", NON_NEGATIVE),
    # probabilities and fractions
    ("*", "*threshold", PROBABILITY),
    ("*", "*reference_alpha", PROBABILITY),
    # variances, standard deviations, covariances: > 0
    ("*", "*var*", POSITIVE),
    ("*", "*covariance", POSITIVE),
    ("*", "*Q_w", POSITIVE),
    ("*", "*R_v", POSITIVE),
    ("*", "*P0", POSITIVE),
    ("*", "*sd*", POSITIVE),
    ("pbr", "estimator.q_*", POSITIVE),
    ("*", "*count_cv", NON_NEGATIVE),
    # weights: >= 0
    ("*", "*weight*", NON_NEGATIVE),
    ("*", "controller.q", NON_NEGATIVE),
    ("*", "controller.r", NON_NEGATIVE),
    ("pe-mpc", "*.Q", NON_NEGATIVE),
    ("pe-mpc", "*.R", NON_NEGATIVE),
    ("pe-mpc", "*.rho0", POSITIVE),
    # times
    ("*", "*sample_time_s", Rule(0.0, 10.0, low_open=True)),
    ("*", "*dt_h", Rule(0.0, 10.0, low_open=True)),
    ("*", "*tau*_s", POSITIVE),
    ("auv", "run.duration_s", Rule(0.0, 100_000.0, low_open=True)),
    ("pbr", "*duration_h", Rule(0.0, 100_000.0, low_open=True)),
    ("pbr", "*gap*_h", POSITIVE),
    ("pbr", "*switch_h", NON_NEGATIVE),
    ("pe-mpc", "*sine_period", POSITIVE),
    # AUV geometry and physics
    ("auv", "run.offset_m", Rule(0.0, 1000.0, low_open=True)),
    ("auv", "mpc.beta_max_rad", Rule(0.0, math.pi / 2, low_open=True)),
    ("auv", "nmpc.step_tol_rad", POSITIVE),
    ("auv", "plant.water_density_kg_m3", POSITIVE),
    ("auv", "plant.surge_speed_m_s", POSITIVE),
    ("auv", "plant.mass_kg", POSITIVE),
    ("auv", "plant.pitch_inertia_kg_m2", POSITIVE),
    ("auv", "plant.fin_span_m", POSITIVE),
    ("auv", "plant.fin_chord_m", POSITIVE),
    ("auv", "plant.propeller_diameter_m", POSITIVE),
    ("auv", "plant.propeller_speed_rev_s", NON_NEGATIVE),
    # photobioreactor physics and inputs
    ("pbr", "model.C*", FINITE),
    ("pbr", "model.X_in", NON_NEGATIVE),
    ("pbr", "model.TIC_in", NON_NEGATIVE),
    ("pbr", "model.*", POSITIVE),
    ("pbr", "*.pH", Rule(0.0, 14.0)),
    ("pbr", "*.PCO2", PROBABILITY),
    ("pbr", "*.I_in", NON_NEGATIVE),
    ("pbr", "*.F_levels", NON_NEGATIVE),
    ("pbr", "*X0", Rule(0.0, 1e4, low_open=True)),  # 1e9 cell/l (1e13 cell/l: a paste)
    ("pbr", "*TIC0", Rule(0.0, 2.0, low_open=True)),  # mol/l (bicarbonate saturates ~1.2)
    ("pbr", "*X_hat0", Rule(0.0, 1e4, low_open=True)),
    ("pbr", "*mu_max_true", POSITIVE),
    ("pbr", "estimator.scale", POSITIVE),
    ("*", "estimator.ukf_alpha", UKF_ALPHA),
    ("*", "estimator.ukf_beta", NON_NEGATIVE),
    ("pbr", "run.data_sha256", Rule(pattern=r"([0-9a-f]{64})?", what="empty or 64 hex digits")),
    ("pbr", "run.label", Rule(pattern=NAME_PATTERN, what=NAME_TEXT)),
    ("pbr", "run.data", Rule(pattern=r"[^\x00]*", what="a file name without NUL")),
)


@dataclass(frozen=True)
class Shape:
    """Shape of a list parameter: its length (a number, or ``KEY`` the integer value of
    another parameter, or ``len(KEY)`` / ``len(KEY)+1`` the length of another list; a KEY is
    looked up in the parameter's own table, then in each enclosing one), the length of each
    inner list, a minimum length, and order (``strict``: increasing, ``pair``: ``[low,
    high]`` with low <= high)."""

    length: int | str | None = None
    inner: int | str | None = None
    min_length: int = 0
    order: str = ""  # "", "strict", "pair"

    def text(self) -> str:
        parts = [f"length {self.length}"] if self.length is not None else []
        parts += [f"rows of length {self.inner}"] if self.inner is not None else []
        parts += [f"at least {self.min_length} value(s)"] if self.min_length else []
        order = {"strict": "increasing", "pair": "[low, high], low <= high"}
        parts += [order[self.order]] if self.order else []
        return ", ".join(parts)


# (experiment, dotted-key pattern) -> shape of a list parameter; the first match wins
SHAPES: tuple[tuple[str, str, Shape], ...] = (
    ("auv", "plant.damping_matrix", Shape(3, 3)),
    ("auv", "plant.thrust_coeffs", Shape(4)),
    ("auv", "ekf.*", Shape(5)),  # the EKF's state: w, q, theta, kappa, x_f (docs/trace-format)
    ("pe-mpc", "*theta_true", Shape("n_lags")),
    ("pe-mpc", "*theta_model0", Shape("n_lags")),
    ("pe-mpc", "*rls_theta0", Shape("n_lags")),
    ("pe-mpc", "fir.x0", Shape("n_lags")),
    ("pe-mpc", "*setpoint_times", Shape(min_length=1, order="strict")),
    ("pe-mpc", "*setpoint_values", Shape("len(setpoint_times)")),
    ("pe-mpc", "*change_steps", Shape(min_length=1, order="strict")),
    ("pe-mpc", "*thetas", Shape("len(change_steps)", "n_lags")),
    ("pbr", "*tic_gap_h", Shape(2, order="pair")),
    ("pbr", "*count_gaps_h", Shape(min_length=1)),
    ("pbr", "*F_switch_h", Shape(order="strict")),
    ("pbr", "*F_levels", Shape("len(F_switch_h)+1")),
    ("pbr", "estimator.scale", Shape(3)),
    ("receding", "plant.x0", Shape(2)),
)


@dataclass(frozen=True)
class Relation:
    """A rule between parameters: ``left OP right`` where each side is a dotted key (``*``
    stands for the same table on both sides) times an optional factor, or a named
    quantity of :data:`QUANTITIES`."""

    experiment: str
    left: str
    op: str  # "<", "<=", ">", ">="
    right: str
    why: str = ""


RELATIONS: tuple[Relation, ...] = (
    Relation("*", "*.u_min", "<", "*.u_max", "input bounds ordered"),
    Relation("pbr", "batch.duration_h", ">=", "2 * run.dt_h", "at least two filter steps"),
    Relation("pbr", "continuous.duration_h", ">=", "2 * run.dt_h", "at least two filter steps"),
    Relation("pbr", "batch.duration_h", "<=", f"{STEPS_MAX} * run.dt_h", "steps of one run"),
    Relation("pbr", "continuous.duration_h", "<=", f"{STEPS_MAX} * run.dt_h", "steps of one run"),
    Relation("auv", "run.duration_s", ">=", "2 * mpc.sample_time_s", "at least two MPC steps"),
    Relation("auv", "run.duration_s", "<=", f"{STEPS_MAX} * mpc.sample_time_s", "steps of one run"),
    Relation("pbr", "ukf_spread", ">", "0", "UKF spread alpha^2 (n + kappa), (5.27)"),
    Relation("unobservable", "ukf_spread", ">", "0", "UKF spread alpha^2 (n + kappa), (5.27)"),
)


def _ukf_n(experiment: str, flat: dict[str, Any]) -> int:
    """The UKF's state dimension n: PBR X, TIC (+ mu_max for ukf-param), unobservable x."""
    if experiment == "pbr":
        return 3 if str(flat.get("estimator.filter", "")).endswith("-param") else 2
    return 1


# named quantities of RELATIONS: (experiment, flat config) -> value
QUANTITIES = {
    "ukf_spread": (
        "estimator.ukf_alpha^2 (n + estimator.ukf_kappa)",
        lambda e, f: f["estimator.ukf_alpha"] ** 2 * (_ukf_n(e, f) + f["estimator.ukf_kappa"]),
    ),
}

UNITS = (  # key suffix -> unit (a key that says its unit in its name)
    ("_kg_m3", "kg/m^3"),
    ("_kg_m2", "kg m^2"),
    ("_m_s", "m/s"),
    ("_rev_s", "rev/s"),
    ("_per_s", "1/s"),
    ("_per_rad", "1/rad"),
    ("_mmol_per_l", "mmol/l"),
    ("_kg", "kg"),
    ("_rad", "rad"),
    ("_m", "m"),
    ("_s", "s"),
    ("_h", "h"),
)


@dataclass(frozen=True)
class Param:
    """One parameter of an experiment's spec."""

    path: str  # dotted key, e.g. "mpc.horizon"
    kind: str  # bool, int, float, str, list[int], list[float], list[str], list[list[float]]
    default: Any
    rule: Rule
    note: str  # the spec's comments on the key: meaning, unit, provenance

    @property
    def unit(self) -> str:
        leaf = self.path.rsplit(".", 1)[-1]
        return next((unit for suffix, unit in UNITS if leaf.endswith(suffix)), "")


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, list):
        inner = [_kind(v) for v in value]
        kinds = set(inner) - {"int"} if "float" in inner else set(inner)
        return f"list[{kinds.pop() if len(kinds) == 1 else 'float'}]"
    raise EmpcError(f"unsupported spec value {value!r}")


_TABLE = re.compile(r"^\[([^\]]+)\]")
_KEY = re.compile(r'^("[^"]+"|[A-Za-z0-9_-]+)\s*=')


def _notes(text: str) -> dict[str, str]:
    """Comments per dotted key: the key line's own comment and the comment lines that follow
    it (up to the next key, table or blank line)."""
    notes: dict[str, list[str]] = {}
    table, current = "", None
    for raw in text.splitlines():
        line = raw.strip()
        if m := _TABLE.match(line):
            table, current = m.group(1).strip() + ".", None
        elif m := _KEY.match(line):
            current = table + m.group(1).strip('"')
            _, _, comment = line.partition(" #")
            notes[current] = [comment.strip().lstrip("#").strip()] if comment else []
        elif line.startswith("#") and current:
            notes[current].append(line.lstrip("#").strip())
        elif not line:
            current = None
    return {k: " ".join(p for p in v if p) for k, v in notes.items()}


def matches(name: str, pattern: str) -> bool:
    """``fnmatch.fnmatchcase(name, pattern)``, without compiling a regular expression for a
    pattern whose only wildcard is ``*`` (every table's here: the first ``schema()`` of a
    process compiled ~50, ~5 ms of a run's start-up; tests/test_schema.py checks it against
    fnmatch on every key and pattern)."""
    if "?" in pattern or "[" in pattern:
        return fnmatch.fnmatchcase(name, pattern)
    if "*" not in pattern:
        return name == pattern
    first, *middle, last = pattern.split("*")
    start, end = len(first), len(name) - len(last)
    if end < start or not name.startswith(first) or not name.endswith(last):
        return False
    for part in middle:  # leftmost first: '*' matches any characters in between
        found = name.find(part, start, end)
        if found < 0:
            return False
        start = found + len(part)
    return True


def rule_of(experiment: str, path: str) -> Rule:
    for exp, pattern, rule in RULES:
        if matches(experiment, exp) and matches(path, pattern):
            return rule
    return FINITE


@cache
def schema(experiment: str) -> dict[str, Param]:
    """Dotted key -> :class:`Param` of every run parameter of ``experiment``."""
    path = spec_path(experiment)
    text = path.read_text(encoding="utf-8")
    spec = tomllib.loads(text)
    spec.pop("sweep", None)  # describes a sweep, not a run
    spec.pop("priors", None)  # plausible ranges of run parameters, not parameters
    notes = _notes(text)
    return {
        key: Param(key, _kind(value), value, rule_of(experiment, key), notes.get(key, ""))
        for key, value in flat_keys(spec).items()
    }


def _closest(name: str, known: dict[str, Param]) -> str:
    near = nearest(name, known)
    return f" (closest known: {', '.join(near)})" if near else ""


def _type_problem(kind: str, value: Any) -> str | None:
    def scalar_ok(k: str, v: Any) -> bool:
        if k == "bool":
            return isinstance(v, bool)
        if k == "int":
            return isinstance(v, int) and not isinstance(v, bool)
        if k == "float":
            return isinstance(v, int | float) and not isinstance(v, bool)
        return isinstance(v, str)

    names = {"bool": "true or false", "int": "an integer", "float": "a number", "str": "text"}
    if kind.startswith("list["):
        inner = kind[5:-1]
        if not isinstance(value, list) or not all(_type_problem(inner, v) is None for v in value):
            what = names.get(inner, "a list of numbers" if "list" in inner else inner)
            return f"must be a list of {what.removeprefix('an ').removeprefix('a ')}s"
        return None
    return None if scalar_ok(kind, value) else f"must be {names[kind]}"


def _scalars(value: Any) -> list[Any]:
    return [s for v in value for s in _scalars(v)] if isinstance(value, list) else [value]


def value_problem(param: Param, value: Any) -> str | None:
    """Why ``value`` is not a valid value of ``param`` (type, finiteness, range), or None."""
    problem = _type_problem(param.kind, value)
    if problem:
        return problem
    for scalar in _scalars(value):
        if problem := param.rule.problem(scalar):
            return problem
    return None


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def check_value(
    experiment: str, key: str, value: Any, where: str, flat: dict[str, Any] | None = None
) -> None:
    """One dotted key and its value (type, range, the list's shape with lengths tied to the
    other values of ``flat``, the defaults when None); an unknown key names the closest."""
    known = schema(experiment)
    if key not in known:
        raise EmpcError(f"{where}: unknown {experiment} parameter {key}{_closest(key, known)}")
    problem = value_problem(known[key], value)
    shape = shape_of(experiment, key)
    if problem is None and shape is not None and isinstance(value, list):
        context = flat if flat is not None else {k: p.default for k, p in known.items()}
        problem = shape_problem(shape, key, value, {**context, key: value})
    if problem:
        raise EmpcError(f"{where}: {key} = {_show(value)} {problem}")


def _lookup(flat: dict[str, Any], key: str, ref: str) -> Any:
    """``ref`` in the table of ``key``, else in each enclosing table (None if nowhere)."""
    parts = key.split(".")[:-1]
    for i in range(len(parts), -1, -1):
        dotted = ".".join([*parts[:i], ref])
        if dotted in flat:
            return flat[dotted]
    return None


_LENGTH = re.compile(r"(len\()?([A-Za-z0-9_.-]+)\)?(\+1)?")


def _length(flat: dict[str, Any], key: str, spec: int | str) -> tuple[int | None, str]:
    """The length ``spec`` asks of ``key``'s list, and how it is said."""
    if isinstance(spec, int):
        return spec, str(spec)
    m = _LENGTH.fullmatch(spec)
    assert m, spec
    ref = _lookup(flat, key, m.group(2))
    if m.group(1):
        n = len(ref) if isinstance(ref, list) else None
    else:
        n = ref if isinstance(ref, int) and not isinstance(ref, bool) else None
    if n is None:
        return None, spec
    return n + (1 if m.group(3) else 0), f"{spec} = {n + (1 if m.group(3) else 0)}"


@cache  # SHAPES is a constant table; validating a config asks ~130 keys (~2 ms unmemoised)
def shape_of(experiment: str, path: str) -> Shape | None:
    for exp, pattern, shape in SHAPES:
        if matches(experiment, exp) and matches(path, pattern):
            return shape
    return None


def shape_problem(shape: Shape, key: str, value: list[Any], flat: dict[str, Any]) -> str | None:
    """Why the list ``value`` of ``key`` has not the declared ``shape`` (lengths tied to other
    values of ``flat``, which may lack them: then only the fixed parts are checked)."""
    if len(value) < shape.min_length:
        return f"must have at least {shape.min_length} value{'s' * (shape.min_length > 1)}"
    if shape.length is not None:
        n, said = _length(flat, key, shape.length)
        if n is not None and len(value) != n:
            return f"must have {said} values, has {len(value)}"
    if shape.inner is not None:
        n, said = _length(flat, key, shape.inner)
        for row in value:
            if n is not None and isinstance(row, list) and len(row) != n:
                return f"must have {said} values in each row, a row has {len(row)}"
    pairs = list(zip(value[:-1], value[1:], strict=True))
    if shape.order == "pair" and len(value) == 2 and not value[0] <= value[1]:
        return "must be [low, high] with low <= high"
    if shape.order == "strict" and any(b <= a for a, b in pairs):
        return "must be strictly increasing"
    return None


_OPS = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b}
_OPS[">="] = lambda a, b: a >= b


def _side(text: str, prefix: str, experiment: str, flat: dict[str, Any]) -> tuple[Any, str]:
    """The value of one side of a relation (``2 * run.dt_h``, ``*.u_max``, ``0``)."""
    factor, _, name = text.rpartition(" * ")
    name = name.replace("*", prefix, 1)
    if name in QUANTITIES:
        name, quantity = QUANTITIES[name]
        value = quantity(experiment, flat)
        name += f" with n = {_ukf_n(experiment, flat)}"
    elif name in flat:
        value = flat[name]
    else:
        try:
            value = float(name)
        except ValueError:
            return None, name
    said = f"{factor} * {name}" if factor else name
    return (float(factor) * value if factor else value), said


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def relation_problems(experiment: str, flat: dict[str, Any], where: str) -> None:
    """Every :data:`RELATIONS` rule of ``experiment`` that the flat config ``flat`` has the
    keys of; a broken one is a one-line :class:`EmpcError` naming both sides and the rule."""
    for rel in RELATIONS:
        if not matches(experiment, rel.experiment):
            continue
        if "*" in rel.left:
            head, tail = rel.left.split("*", 1)
            prefixes = [k[len(head) : -len(tail)] for k in flat if matches(k, rel.left)]
        else:
            prefixes = [""]
        for prefix in prefixes:
            try:
                left, left_text = _side(rel.left, prefix, experiment, flat)
                right, right_text = _side(rel.right, prefix, experiment, flat)
            except (KeyError, TypeError):
                continue  # a key of the rule is absent or not a number: checked elsewhere
            numbers = all(isinstance(v, int | float) for v in (left, right))
            if left is None or right is None or not numbers:
                continue
            if not _OPS[rel.op](left, right):
                why = f" ({rel.why})" if rel.why else ""
                raise EmpcError(
                    f"{where}: {left_text} = {_show(left)} must be {rel.op} {right_text}"
                    f"{'' if _is_number(right_text) else ' = ' + _show(right)}{why}"
                )


def validate_overrides(experiment: str, overrides: dict[str, Any], where: str = "") -> None:
    """Dotted-key overrides (``None`` values skipped): known keys, valid values."""
    for key, value in overrides.items():
        if value is not None:
            check_value(experiment, key, value, where or "override", {})


def validate_config(experiment: str, config: dict[str, Any], where: str = "") -> None:
    """A resolved run config: every key known, every key of the schema present, every
    value of its type, finite and in range."""
    where = where or f"{experiment} config"
    if not isinstance(config, dict):
        raise EmpcError(f"{where} is not a table of parameters ({type(config).__name__})")
    flat = flat_keys(config)
    known = schema(experiment)
    for key, value in flat.items():
        check_value(experiment, key, value, where, flat)
    missing = [k for k in known if k not in flat]
    if missing:
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise EmpcError(f"{where}: missing {', '.join(missing[:3])}{more}")
    relation_problems(experiment, flat, where)


def validate_priors(experiment: str, priors: Any, where: str = "") -> None:
    """The ``[priors]`` table of a spec: dotted parameter keys -> ``[low, high]`` (finite,
    low < high, both valid values) or a list of options (each a valid value)."""
    where = f"{where or experiment} [priors]"
    if not isinstance(priors, dict):
        raise EmpcError(f'{where} must be a table of "dotted.key" = [low, high] or [options]')
    known = schema(experiment)
    for key, value in priors.items():
        base, _, index = key.partition("[")  # an element of a list: plant.damping_matrix[1][2]
        if base not in known:
            raise EmpcError(f"{where}: unknown parameter {key}{_closest(base, known)}")
        param = known[base]
        if index:
            param = _element(param, key, f"[{index}", where)
        if not isinstance(value, list) or not value:
            raise EmpcError(f"{where}: {key} must be [low, high] or a list of options")
        numeric = param.kind in ("int", "float")
        if numeric and len(value) == 2 and all(isinstance(v, int | float) for v in value):
            low, high = value
            if not (math.isfinite(low) and math.isfinite(high)):
                raise EmpcError(f"{where}: {key} = {_show(value)}: bounds must be finite")
            if not low < high:
                raise EmpcError(f"{where}: {key} = {_show(value)}: need low < high")
        for option in value:
            if problem := value_problem(param, option):
                raise EmpcError(f"{where}: {key} option {_show(option)} {problem}")


def _element(param: Param, key: str, index: str, where: str) -> Param:
    """The parameter of one element ``key`` (``path[i][j]``) of the list ``param``."""
    element: Any = param.default
    try:
        for i in re.findall(r"\[(\d+)\]", index):
            element = element[int(i)]
    except (IndexError, TypeError):
        element = None
    if re.fullmatch(r"(\[\d+\])+", index) is None or isinstance(element, list | None):
        raise EmpcError(f"{where}: {key} names no number of {param.path} ({_show(param.default)})")
    return Param(key, _kind(element), element, param.rule, param.note)


def markdown(names: Iterable[str]) -> str:
    """docs/parameters.md: one table per experiment of ``names``, from the schema."""
    lines = [
        "# Parameter reference",
        "",
        "Generated by `python -m empc_cli.docs` from the schema in",
        "`empc_cli/core/schema.py` (keys, types and defaults from `experiments/*.toml`, ranges",
        "from `schema.RULES`, notes from the spec's comments). Do not edit by hand:",
        "`tests/test_schema.py` checks this file.",
        "Every number must be finite; a list parameter's range applies to each element.",
        "",
    ]
    for name in names:
        lines += [
            f"## {name} (`experiments/{spec_path(name).name}`)",
            "",
            "| key | type | default | accepted | unit | notes (meaning, provenance) |",
            "|---|---|---|---|---|---|",
        ]
        for p in schema(name).values():
            note = p.note.replace("|", "\\|")
            default = _show(p.default).replace("|", "\\|")
            shape = shape_of(name, p.path) if p.kind.startswith("list") else None
            accepted = p.rule.text() + (f"; {shape.text()}" if shape else "")
            lines.append(
                f"| `{p.path}` | {p.kind} | `{default}` | {accepted} | {p.unit} | {note} |"
            )
        rules = [r for r in RELATIONS if matches(name, r.experiment)]
        if rules:
            lines += ["", "Rules between parameters (`schema.RELATIONS`):", ""]
            for r in rules:
                left = QUANTITIES[r.left][0] if r.left in QUANTITIES else r.left
                lines.append(f"- `{left} {r.op} {r.right}`: {r.why}")
        lines.append("")
    return "\n".join(lines)

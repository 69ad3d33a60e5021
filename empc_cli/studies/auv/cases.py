"""The cases of chapter 3: the thesis runs C1-C6 x 20, 50, 100 m, C7 at the same offsets,
the readings of the printed equations (tableS3_6) and the figures each case feeds. Light to
import (no numpy): ``empc list`` reads them without importing the run."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from . import CONTROLLERS, NONLINEAR_CONTROLLER

THESIS_OFFSETS_M = (20, 50, 100)
# Figure ids of each thesis case (FIGURES.md): even = state and estimate, odd = input, output
# and trajectory, then the condition-number figures 3.34 (100 m) and 3.35 (20 m).
FIGURES: dict[str, tuple[str, ...]] = {
    "C1-offset20": ("fig3_02", "fig3_03"),
    "C2-offset20": ("fig3_04", "fig3_05"),
    "C1-offset50": ("fig3_06", "fig3_07"),
    "C2-offset50": ("fig3_08", "fig3_09"),
    "C3-offset20": ("fig3_10", "fig3_11", "fig3_35"),
    "C4-offset20": ("fig3_12", "fig3_13", "fig3_35"),
    "C3-offset50": ("fig3_14", "fig3_15"),
    "C4-offset50": ("fig3_16", "fig3_17"),
    "C3-offset100": ("fig3_18", "fig3_19", "fig3_34"),
    "C4-offset100": ("fig3_20", "fig3_21", "fig3_34"),
    "C5-offset20": ("fig3_22", "fig3_23"),
    "C6-offset20": ("fig3_24", "fig3_25"),
    "C5-offset50": ("fig3_26", "fig3_27"),
    "C6-offset50": ("fig3_28", "fig3_29"),
    "C5-offset100": ("fig3_30", "fig3_31"),
    "C6-offset100": ("fig3_32", "fig3_33"),
}


def case_name(controller: str, offset_m: float) -> str:
    """Trace case, e.g. ``C4-offset100``."""
    return f"{controller}-offset{offset_m:g}"


def case_of(config: Mapping[str, Any]) -> str:
    """Case name of a resolved config."""
    return case_name(config["mpc"]["controller"], float(config["run"]["offset_m"]))


def thesis_cases() -> dict[str, dict[str, Any]]:
    """The 18 runs of section 3.3 (C1-C6 x 20, 50, 100 m) as spec overrides."""
    return {
        case_name(c, o): {"mpc.controller": c, "run.offset_m": float(o)}
        for c in CONTROLLERS
        for o in THESIS_OFFSETS_M
    }


def nmpc_cases() -> dict[str, dict[str, Any]]:
    """C7 (SQP nonlinear MPC, beyond the thesis) from the thesis offsets, for table3_2."""
    return {
        case_name(NONLINEAR_CONTROLLER, o): {
            "mpc.controller": NONLINEAR_CONTROLLER,
            "run.offset_m": float(o),
        }
        for o in THESIS_OFFSETS_M
    }


# Readings of chapter 3's printed equations (docs/deviations.md, chapter 3; tableS3_6): the
# terminal weight S ([mpc].terminal_weight), the prediction matrix Bhat ([mpc].input_matrix)
# and the horizon Np, which the thesis does not give. provenance: chosen, the range of the
# robustness prior on mpc.horizon (4-8 s at delta = 0.2 s) with the spec's 6 s in the middle.
READING_HORIZONS = (20, 30, 40)
READING_WEIGHTS = ("Q", "dare")
READING_MATRICES = ("3.42", "3.44")
Reading = tuple[str, str, int]  # (terminal_weight, input_matrix, horizon)
READINGS: tuple[Reading, ...] = tuple(
    (s, b, n) for s in READING_WEIGHTS for b in READING_MATRICES for n in READING_HORIZONS
)


def reading_label(reading: Reading) -> str:
    """e.g. ``S=Q, Bhat (3.42), Np=30``."""
    s, b, n = reading
    return f"S={s}, Bhat ({b}), Np={n}"


def reading_case(case: str, reading: Reading) -> str:
    """Trace case of a thesis or C7 case under a reading, e.g. ``C4-offset50-SQ-B344-Np20``;
    C7 (the nonlinear model, no Bhat) only by S and Np."""
    s, b, n = reading
    if case.startswith(NONLINEAR_CONTROLLER):
        return f"{case}-S{s}-Np{n}"
    return f"{case}-S{s}-B{b.replace('.', '')}-Np{n}"


def reading_cases() -> dict[str, dict[str, Any]]:
    """The 18 thesis runs and the three C7 runs under every reading (one noise seed, the
    figures' seed 0; the spec's own reading included, a copy of its figure runs), for
    tableS3_6."""
    base = {**thesis_cases(), **nmpc_cases()}
    cases = {}
    for reading in READINGS:
        s, b, n = reading
        for case, overrides in base.items():
            name = reading_case(case, reading)
            settings = {"mpc.terminal_weight": s, "mpc.horizon": n}
            if not case.startswith(NONLINEAR_CONTROLLER):
                settings["mpc.input_matrix"] = b
            cases.setdefault(name, {**overrides, **settings})
    return cases


def steps_of(config: Mapping[str, Any]) -> int:
    """Closed-loop steps: duration / delta."""
    return int(round(config["run"]["duration_s"] / config["mpc"]["sample_time_s"]))

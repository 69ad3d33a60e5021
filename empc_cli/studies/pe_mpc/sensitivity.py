"""tableS4_4: is a chapter-4 figure's outcome set by rounding?

The PE-MPC loop lives on the boundary Omega_k = rho0 I and amplifies a difference in the
last bits about 1.3x per step (fir-regulation, seed 0: 1e-17 at step 16, 1e-9 at step 86),
so one seed's limit cycle may be one of several the same spec can reach. Each figure run is
therefore run again with its initial plant state moved by 1e-12 (case ``<case>-perturbed``,
``run.x0_perturbation``) and its headline statistics compared; a statistic that moves by
more than ``CHANGED`` (relative, with an absolute floor) marks the figure as decided by
rounding, and the claims over 50 seeds are then the result, not the picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from empc_cli.core.runner import trace_path
from empc_cli.core.trace import Trace
from empc_cli.report.tables import fmt, from_traces

from .claims import segment_offsets
from .scenarios import FIGURES, PERTURBATION

CHANGED = 0.01  # relative change of a headline statistic that counts (floor: ABS_FLOOR)
ABS_FLOOR = 1e-3


def headlines(trace: Trace) -> dict[str, float]:
    """The statistics the chapter-4 figures and claims read off one run."""
    ad = trace.groups["adaptation"]
    half = trace.steps // 2
    return {
        "offset |mean(y - y_s)|": max(segment_offsets(trace)),
        "final ||theta_hat - theta||": float(
            np.linalg.norm(ad["theta_hat"][-1] - ad["theta_true"][-1])
        ),
        "input rms, 2nd half": float(np.sqrt(np.mean(trace.u.values[half:, 0] ** 2))),
    }


def changed(a: float, b: float) -> bool:
    return abs(a - b) > CHANGED * max(abs(a), abs(b)) + ABS_FLOOR


def rows(traces: list[Trace]) -> list[dict[str, object]]:
    """One row per figure case and statistic: spec run, perturbed run, decided by rounding."""
    out: list[dict[str, object]] = []
    for spec_run, moved in zip(traces[::2], traces[1::2], strict=True):
        a, b = headlines(spec_run), headlines(moved)
        for name in a:
            out.append(
                {
                    "case": spec_run.case,
                    "figures": ", ".join(FIGURES[spec_run.case]),
                    "seed": spec_run.seed,
                    "statistic": name,
                    "spec run": a[name],
                    f"x0 + {PERTURBATION:g}": b[name],
                    "set by rounding": "yes" if changed(a[name], b[name]) else "no",
                }
            )
    return out


def caption_note(results: Path, fig_id: str) -> str:
    """For the caption of a chapter-4 figure whose headline statistics rounding changes
    (tableS4_4): that it shows one of the spec's limit cycles; empty otherwise (or while the
    perturbed run is not there)."""
    from empc_cli.core.trace import read_trace

    case = next((c for c, ids in FIGURES.items() if fig_id in ids), None)
    if case is None:
        return ""
    paths = [trace_path(results, "pe-mpc", c) for c in (case, f"{case}-perturbed")]
    if not all(p.exists() for p in paths):
        return ""
    a, b = (headlines(read_trace(p)) for p in paths)
    moved = [f"{k} {a[k]:.3g} vs {b[k]:.3g}" for k in a if changed(a[k], b[k])]
    if not moved:
        return ""
    return (
        f"This seed's limit cycle depends on the last bit: with x0 moved by {PERTURBATION:g}, "
        f"{'; '.join(moved)} (tableS4_4); the claims over the seeds are the result."
    )


def write(results: Path, out: Path) -> list[Path]:
    note = (
        "tableS4_4 (beyond the thesis): each chapter-4 figure run against the same run with "
        f"its initial plant state moved by {PERTURBATION:g} (x0_perturbation); a statistic "
        f"that moves by more than {CHANGED:.0%} (floor {ABS_FLOOR:g}) is set by rounding: the "
        "loop amplifies a last-bit difference ~1.3x per step, so that figure shows one of the "
        "limit cycles the spec reaches and the claim over 50 seeds is the result."
    )
    cases = [c for case in FIGURES for c in (case, f"{case}-perturbed")]
    paths = [trace_path(results, "pe-mpc", c) for c in cases]
    return from_traces(paths, rows, out, "tableS4_4", fmt, note, latex=True)

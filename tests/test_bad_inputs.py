# ruff: noqa: E501  (one hostile input per line: the table reads best unwrapped)
"""Table of hostile inputs (issue 14): each row is argv, the expected exit code and a fragment
of the one-line message; every row must end without a traceback.

The rows run in this process through ``empc_cli.cli.main`` (the console entry point, so the
exit code and stderr are the user's; tests/helpers.py), not in a subprocess: an exception
that escapes ``main`` is exit 1 with its traceback on stderr and fails the row.
``benchmarks/bad_inputs_survey.py`` runs the same table in subprocesses and counts clean /
traceback / silent outcomes by category.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from empc_cli.core.config import spec_path
from tests.helpers import empc

Setup = Callable[[Path], None]


@dataclass(frozen=True)
class Case:
    id: str
    category: str
    argv: tuple[str, ...]  # "{d}" is the case's scratch folder
    code: int
    fragment: str
    setup: Setup | None = None

    def args(self, d: Path) -> list[str]:
        return [a.replace("{d}", str(d)) for a in self.argv]


def spec_edit(experiment: str, old: str, new: str, name: str = "spec.toml") -> Setup:
    """Write the default spec of ``experiment`` with ``old`` (at a line start) replaced."""

    def setup(d: Path) -> None:
        text = spec_path(experiment).read_text()
        assert f"\n{old}" in text, old
        (d / name).write_text(text.replace(f"\n{old}", f"\n{new}", 1))

    return setup


def write(name: str, text: str | bytes) -> Setup:
    def setup(d: Path) -> None:
        path = d / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text if isinstance(text, bytes) else text.encode())

    return setup


def csv_edit(edit: Callable[[list[str]], list[str]]) -> Setup:
    """The surrogate data set of seed 0 as CSV lines (header first), edited by ``edit``."""

    def setup(d: Path) -> None:
        from empc_cli.core.runner import resolve_config
        from empc_cli.studies.pbr.data import surrogate, write_csv

        config = resolve_config("pbr", {"run.mode": "continuous"})
        write_csv(surrogate(config, 0), d / "data.csv")
        lines = (d / "data.csv").read_text().splitlines()
        (d / "data.csv").write_text("\n".join(edit(lines)) + "\n")

    return setup


def set_cell(column: str, value: str, rows: range) -> Callable[[list[str]], list[str]]:
    def edit(lines: list[str]) -> list[str]:
        header = lines[0].split(",")
        j = header.index(column)
        out = [lines[0]]
        for i, line in enumerate(lines[1:]):
            cells = line.split(",")
            if i in rows:
                cells[j] = value
            out.append(",".join(cells))
        return out

    return edit


def shift_time(lines: list[str]) -> list[str]:
    out = [lines[0]]
    for line in lines[1:]:
        t, rest = line.split(",", 1)
        out.append(f"{float(t) + 1000.0:.10g},{rest}")
    return out


def receding_trace(d: Path, drop: str | None = None) -> None:
    """A receding-horizon trace in ``d/res``, optionally with one dataset deleted."""
    import h5py

    from empc_cli.core.runner import EXPERIMENTS, execute, resolve_config, trace_path

    exp = EXPERIMENTS["receding"]
    path = trace_path(d / "res", "receding", "horizon")
    execute(exp, resolve_config("receding", {}), path)
    if drop:
        from tests.test_trace import reseal

        with h5py.File(path, "a") as h5:
            del h5[drop]
        reseal(path)  # a complete trace without that dataset, not a torn one


RUN_UNO = ("run", "unobservable", "--filter", "ekf", "--steps", "3", "--out", "{d}/o.h5")
RUN_SPEC = (
    "run",
    "unobservable",
    "--filter",
    "ekf",
    "--out",
    "{d}/o.h5",
    "--spec",
    "{d}/spec.toml",
)
RUN_AUV = ("run", "auv", "--controller", "C1", "--offset", "20", "--out", "{d}/o.h5")
RUN_PBR = ("run", "pbr", "--mode", "continuous", "--filter", "ekf", "--out", "{d}/o.h5")
PBR_DATA = (*RUN_PBR, "--data", "{d}/data.csv")
SWEEP_REC = ("sweep", "receding", "--metrics-only", "--out", "{d}/t.h5", "--workers", "0")
SWEEP_UNO = ("sweep", "unobservable", "--metrics-only", "--out", "{d}/t.h5", "--workers", "0")

CASES = [
    # 1. spec validation
    Case("spec-unknown-key", "spec", RUN_SPEC, 2, "horizonn", spec_edit("unobservable", "horizon = 10", "horizon = 10\nhorizonn = 10")),
    Case("spec-typo-key", "spec", RUN_SPEC, 2, "closest known: controller.horizon", spec_edit("unobservable", "horizon = 10", "horizonn = 10")),
    Case("spec-extra-table", "spec", RUN_SPEC, 2, "bogus", spec_edit("unobservable", "[run]", "[bogus]\nx = 1\n\n[run]")),
    Case("spec-horizon-0", "spec", RUN_SPEC, 2, "controller.horizon", spec_edit("unobservable", "horizon = 10", "horizon = 0")),
    Case("spec-horizon-neg", "spec", RUN_SPEC, 2, ">= 1", spec_edit("unobservable", "horizon = 10", "horizon = -3")),
    Case("spec-horizon-float", "spec", RUN_SPEC, 2, "integer", spec_edit("unobservable", "horizon = 10", "horizon = 2.5")),
    Case("spec-horizon-str", "spec", RUN_SPEC, 2, "integer", spec_edit("unobservable", "horizon = 10", 'horizon = "10"')),
    Case("spec-steps-bool", "spec", RUN_SPEC, 2, "run.steps", spec_edit("unobservable", "steps = 200", "steps = true")),
    Case("spec-q-nan", "spec", RUN_SPEC, 2, "finite", spec_edit("unobservable", "q = 2.0", "q = nan")),
    Case("spec-R-inf", "spec", RUN_SPEC, 2, "finite", spec_edit("unobservable", "R_v = 0.1", "R_v = inf")),
    Case("spec-list-nan", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "finite", spec_edit("auv", "initial_estimate = [0.0, 0.0,", "initial_estimate = [0.0, nan,")),
    Case("spec-x0-str", "spec", RUN_SPEC, 2, "plant.x0", spec_edit("unobservable", "x0 = 0.5", 'x0 = "abc"')),
    Case("spec-missing-key", "spec", RUN_SPEC, 2, "missing", spec_edit("unobservable", "r = 1.0 ", "# r = 1.0 ")),
    Case("spec-malformed", "spec", RUN_SPEC, 2, "malformed spec", write("spec.toml", "[run\nsteps = 3")),
    Case("spec-absent", "spec", RUN_SPEC, 2, "cannot read spec"),
    Case("spec-var-neg", "spec", RUN_SPEC, 2, "plant.var_v", spec_edit("unobservable", "var_v = 0.1", "var_v = -0.1")),
    Case("spec-P0-zero", "spec", RUN_SPEC, 2, "> 0", spec_edit("unobservable", "P0 = 0.02", "P0 = 0.0")),
    Case("spec-particles-1", "spec", RUN_SPEC, 2, ">= 2", spec_edit("unobservable", "pf_particles = 1000", "pf_particles = 1")),
    Case("spec-probability", "spec", RUN_SPEC, 2, "<= 1", spec_edit("unobservable", "pf_resample_threshold = 0.5", "pf_resample_threshold = 1.5")),
    Case("spec-choice", "spec", (*RUN_PBR, "--spec", "{d}/spec.toml"), 2, "one of", spec_edit("pbr", 'measurement = "thesis"', 'measurement = "hold"')),
    Case("spec-qp-solver", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "mpc.qp_solver", spec_edit("auv", 'qp_solver = "daqp"', 'qp_solver = "osqp"')),
    Case("spec-duration-neg", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "run.duration_s", spec_edit("auv", "duration_s = 200.0", "duration_s = -5.0")),
    Case("spec-pe-steps-0", "spec", ("run", "pe-mpc", "--model", "fir", "--scenario", "regulation", "--spec", "{d}/spec.toml", "--out", "{d}/o.h5"), 2, "fir.regulation.steps", spec_edit("pe_mpc", "steps = 400", "steps = 0")),
    Case("spec-pbr-sd-neg", "spec", (*RUN_PBR, "--spec", "{d}/spec.toml"), 2, "estimator.q_X", spec_edit("pbr", "q_X = 0.01", "q_X = -0.01")),
    Case("priors-unknown", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "priors", spec_edit("auv", "[priors]", '[priors]\n"vehicle.mass_kg" = [100.0, 200.0]')),
    Case("priors-low-high", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "low < high", spec_edit("auv", '"plant.mass_kg" = [150.0, 210.0]', '"plant.mass_kg" = [200.0, 100.0]')),
    Case("priors-nan", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "finite", spec_edit("auv", '"plant.mass_kg" = [150.0, 210.0]', '"plant.mass_kg" = [nan, 100.0]')),
    Case("priors-not-list", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "priors", spec_edit("auv", '"plant.mass_kg" = [150.0, 210.0]', '"plant.mass_kg" = 3.0')),
    # 1. --grid values
    Case("grid-horizon-0", "grid", (*SWEEP_REC, "--grid", "horizon=0,5"), 2, "controller.horizon"),
    Case("grid-nan", "grid", (*SWEEP_REC, "--grid", "controller.q=nan"), 2, "finite"),
    Case("grid-overflow", "grid", (*SWEEP_REC, "--grid", "controller.q=1e400"), 2, "finite"),
    Case("grid-unknown-key", "grid", (*SWEEP_REC, "--grid", "horizonn=3"), 2, "horizon"),
    Case("grid-choice", "grid", (*SWEEP_UNO, "--grid", "estimator.filter=kf"), 2, "estimator.filter"),
    Case("grid-particles", "grid", (*SWEEP_UNO, "--grid", "estimator.pf_particles=1"), 2, ">= 2"),
    Case("grid-seed-neg", "grid", (*SWEEP_REC, "--grid", "run.seed=-1"), 2, "run.seed"),
    Case("grid-malformed", "grid", (*SWEEP_REC, "--grid", "controller.q=a,b"), 2, "malformed"),
    Case("grid-controller", "grid", ("sweep", "auv", "--controllers", "C9", "--offsets", "20", "--metrics-only", "--out", "{d}/t.h5"), 2, "controller"),
    # 2. CLI numbers
    Case("seed-neg", "cli", (*RUN_UNO, "--seed", "-1"), 2, "--seed"),
    Case("seed-float", "cli", (*RUN_UNO, "--seed", "1e26"), 2, "--seed"),
    Case("seed-huge", "cli", (*RUN_UNO, "--seed", "99999999999999999999999999"), 2, "--seed"),
    Case("steps-float", "cli", ("run", "unobservable", "--filter", "ekf", "--steps", "1e20", "--out", "{d}/o.h5"), 2, "--steps"),
    Case("steps-huge", "cli", ("run", "unobservable", "--filter", "ekf", "--steps", "100000000000", "--out", "{d}/o.h5"), 2, "--steps"),
    Case("steps-0", "cli", ("run", "unobservable", "--filter", "ekf", "--steps", "0", "--out", "{d}/o.h5"), 2, "--steps"),
    Case("offset-inf", "cli", ("run", "auv", "--controller", "C1", "--offset", "inf", "--out", "{d}/o.h5"), 2, "--offset"),
    Case("offset-1e308", "cli", ("run", "auv", "--controller", "C1", "--offset", "1e308", "--out", "{d}/o.h5"), 2, "--offset"),
    Case("offset-nan", "cli", ("run", "auv", "--controller", "C1", "--offset", "nan", "--out", "{d}/o.h5"), 2, "--offset"),
    Case("offset-neg", "cli", ("run", "auv", "--controller", "C1", "--offset", "-5", "--out", "{d}/o.h5"), 2, "--offset"),
    Case("duration-inf", "cli", (*RUN_AUV, "--duration", "inf"), 2, "--duration"),
    Case("duration-nan", "cli", (*RUN_AUV, "--duration", "nan"), 2, "--duration"),
    Case("duration-huge", "cli", (*RUN_AUV, "--duration", "1e12"), 2, "--duration"),
    Case("pbr-seed-neg", "cli", (*RUN_PBR, "--seed", "-5"), 2, "--seed"),
    Case("check-seeds-0", "cli", ("check", "--seeds", "0", "--results", "{d}/r"), 2, "--seeds"),
    Case("sweep-seeds-0", "cli", (*SWEEP_REC, "--grid", "controller.q=1", "--seeds", "0"), 2, "--seeds"),
    Case("bench-steps-0", "cli", ("bench", "auv", "--steps", "0"), 2, "--steps"),
    Case("bench-offset-inf", "cli", ("bench", "auv", "--offset", "inf"), 2, "--offset"),
    Case("export-seed-neg", "cli", ("data", "export", "pbr", "--out", "{d}/x.csv", "--seed", "-1"), 2, "--seed"),
    # 3. runtime NaN guard: finite, in-range spec values whose run overflows
    Case("nan-unobservable", "nan", RUN_SPEC, 1, "non-finite", spec_edit("unobservable", "x0 = 0.5", "x0 = 1e200")),
    Case("spec-mass-singular", "spec", (*RUN_AUV, "--spec", "{d}/spec.toml"), 2, "added_inertia_pitch_kg_m2 must be > 0", spec_edit("auv", "added_mass_heave_kg = -170.0", "added_mass_heave_kg = 180.0")),
    Case("spec-X0-huge", "spec", ("run", "pbr", "--mode", "batch", "--filter", "ekf", "--out", "{d}/o.h5", "--spec", "{d}/spec.toml"), 2, "batch.X0", spec_edit("pbr", "X0 = 2.44", "X0 = 1e300")),
    Case("nan-pe-mpc", "nan", ("run", "pe-mpc", "--model", "fir", "--scenario", "regulation", "--steps", "60", "--out", "{d}/o.h5", "--spec", "{d}/spec.toml"), 1, "non-finite", spec_edit("pe_mpc", "var_v = 6.25e-4", "var_v = 1e300")),
    # 4. output paths
    Case("out-directory", "paths", (*RUN_UNO[:-2], "--out", "{d}"), 2, "is a directory"),
    Case("out-under-file", "paths", (*RUN_UNO[:-2], "--out", "{d}/f/x.h5"), 2, "not a directory", write("f", "x")),
    Case("results-file", "paths", (*RUN_UNO[:-2], "--results", "{d}/f"), 2, "not a directory", write("f", "x")),
    Case("out-readonly", "paths", (*RUN_UNO[:-2], "--out", "/proc/empc-x.h5"), 2, "cannot write"),
    Case("export-out-dir", "paths", ("data", "export", "pbr", "--out", "{d}"), 2, "is a directory"),
    Case("sweep-out-dir", "paths", (*SWEEP_REC[:-4], "--out", "{d}", "--grid", "controller.q=1"), 2, "is a directory"),
    # 7. resource limits
    Case("workers-huge", "limits", (*SWEEP_REC[:-2], "--grid", "controller.q=1", "--workers", "100000"), 2, "--workers"),
    Case("workers-neg", "limits", (*SWEEP_REC[:-2], "--grid", "controller.q=1", "--workers", "-1"), 2, "--workers"),
    Case("grid-too-many", "limits", (*SWEEP_REC, "--grid", "run.seed=0:100000000:1"), 2, "--max-runs"),
    Case("grid-product-too-many", "limits", (*SWEEP_REC, "--grid", "run.seed=0:2000:1", "--grid", "controller.q=1:1000:1"), 2, "--max-runs"),
    Case("offsets-too-many", "limits", ("sweep", "auv", "--offsets", "1:1e8:1", "--metrics-only", "--out", "{d}/t.h5"), 2, "--max-runs"),
    # 8. corrupt traces, empty results
    Case("report-missing-dir", "traces", ("report", "--results", "{d}/nowhere"), 2, "empc run all"),
    Case("report-empty-dir", "traces", ("report", "--results", "{d}", "--only", "fig2_01"), 2, "horizon.h5"),
    Case("report-garbage", "traces", ("report", "--results", "{d}/res", "--only", "fig2_01"), 2, "horizon.h5", write("res/traces/receding/horizon.h5", b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 8)),
    Case("report-dir-trace", "traces", ("report", "--results", "{d}/res", "--only", "fig2_01"), 2, "horizon.h5", lambda d: (d / "res/traces/receding/horizon.h5").mkdir(parents=True)),
    Case("report-no-x", "traces", ("report", "--results", "{d}/res", "--only", "fig2_01"), 2, "missing dataset 'x'", lambda d: receding_trace(d, "x")),
    # 9. --data CSV
    Case("csv-negative-F", "csv", PBR_DATA, 2, "F_in_l_per_h", csv_edit(set_cell("F_in_l_per_h", "-0.01", range(100)))),
    Case("csv-tic-1e6", "csv", PBR_DATA, 2, "TIC_mol_per_l", csv_edit(set_cell("TIC_mol_per_l", "1e6", range(5, 6)))),
    Case("csv-nan-text", "csv", PBR_DATA, 2, "nan", csv_edit(set_cell("TIC_mol_per_l", "nan", range(3, 4)))),
    Case("csv-inf-text", "csv", PBR_DATA, 2, "inf", csv_edit(set_cell("F_in_l_per_h", "inf", range(3, 4)))),
    Case("csv-ph-20", "csv", PBR_DATA, 2, "pH", csv_edit(set_cell("pH", "20", range(7, 8)))),
    Case("csv-X-neg", "csv", PBR_DATA, 2, "X_1e9cell_per_l", csv_edit(set_cell("X_1e9cell_per_l", "-1", range(0, 1)))),
    Case("csv-dup-column", "csv", PBR_DATA, 2, "duplicated", csv_edit(lambda ls: [f"{ln},{ln.split(',')[2]}" for ln in ls])),
    Case("csv-truncated", "csv", PBR_DATA, 2, "last line", csv_edit(lambda ls: [*ls[:-1], ls[-1][:5]])),
    Case("csv-time-shift", "csv", PBR_DATA, 0, "shifted", csv_edit(shift_time)),
    Case("csv-missing-file", "csv", PBR_DATA, 2, "data.csv"),
]  # fmt: skip


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``empc ARGV`` in this process (tests/helpers.py): (exit code, stdout, stderr)."""
    res = empc(*argv, cwd=Path.cwd())
    return res.returncode, res.stdout, res.stderr


def test_table_has_60_rows_and_unique_ids():
    assert len(CASES) >= 60
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, tmp_path: Path):
    if case.setup:
        case.setup(tmp_path)
    code, out, err = run_cli(case.args(tmp_path))
    assert "Traceback" not in out + err
    assert code == case.code, (out, err)
    text = err if case.code else out + err
    assert case.fragment in text, text
    if case.code == 2:
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith("empc: error: ")

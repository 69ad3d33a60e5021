"""What a command imports (start-up, docs/performance.md): `empc run` of an AUV case and
`empc list` load no plotting, no pandas, no numba (sys.modules after the command, in a fresh
interpreter; not a timing: benchmarks/bench_startup.py measures the time)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.helpers import ROOT

# plotting, tables, the compiled kernels' compiler, Dask, the QP oracle, and numpy.ma (which
# np.median imports: the AUV metrics take their medians without it)
NOT_FOR_A_RUN = (
    "matplotlib",
    "pandas",
    "numba",
    "tables",
    "dask",
    "distributed",
    "cvxpy",
    "numpy.ma",
)
# listing reads the studies' declarations only: no solver, no CasADi, no scipy either, and
# shows no progress bar (rich)
NOT_FOR_LIST = (*NOT_FOR_A_RUN, "scipy", "casadi", "daqp", "clarabel", "rich")


def imported_after(argv: list[str], then: str = "") -> list[str]:
    """The modules of NOT_FOR_LIST in ``sys.modules`` after ``empc ARGV`` (its entry point,
    in a fresh ``python -c``) and the statements ``then``."""
    code = (
        "import sys\n"
        f"sys.argv = ['empc', *{argv!r}]\n"
        "from empc_cli.cli import main\n"
        "try:\n    main()\nexcept SystemExit as exc:\n    assert not exc.code, exc.code\n"
        f"{then}\n"
        f"print(sorted(m for m in {NOT_FOR_LIST!r} if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert out.returncode == 0, out.stderr
    return eval(out.stdout.strip().splitlines()[-1])  # the printed list of names


def auv_run(results: str) -> list[str]:
    """A short C4 run from 100 m (5 steps) into a fresh results folder."""
    return ["run", "auv", "--controller=C4", "--offset=100", "--duration=1", f"--results={results}"]


def test_auv_run_imports_no_plotting_pandas_or_numba(tmp_path):
    # C4 with its EKF: the controller (DAQP), nothing of the figures, tables, sweeps or the
    # chapter 5 kernels
    found = imported_after(auv_run(str(tmp_path)))
    assert (tmp_path / "traces" / "auv" / "C4-offset100.h5").is_file()
    assert not set(found) & {*NOT_FOR_A_RUN, "scipy"}, found  # C4 (LTV, S = Q): no scipy
    assert "daqp" in found  # what the run does need


def test_an_indexed_auv_run_imports_no_casadi(tmp_path):
    # the compiled functions (`empc warm`) are loaded by ctypes once the index names them
    # (studies/auv/native.py): the first run after an edit of any source indexes them
    first = imported_after(auv_run(str(tmp_path / "a")))
    from empc_cli.studies.auv import native

    if not any(native.NATIVE_CACHE.glob("auv_plant_step_*.so")):
        pytest.skip("no compiled AUV functions: 'empc warm' compiles them")
    assert "casadi" not in imported_after(auv_run(str(tmp_path / "b"))), first


def test_a_quiet_run_imports_no_progress_bar(tmp_path):
    # rich only where a bar is shown: not with --quiet (a run without it shows its bar, also
    # when standard output is not a terminal, as here: its last state, once)
    assert "rich" not in imported_after([*auv_run(str(tmp_path / "a")), "--quiet"])
    assert "rich" in imported_after(auv_run(str(tmp_path / "b")))


def test_list_imports_no_solver_plotting_pandas_or_numba():
    assert imported_after(["list"]) == []


def test_the_check_sees_what_a_later_use_imports(tmp_path):
    # the checks above can fail: the same process, once it reads the AUV's figures and
    # claims and loads the PBR run, holds matplotlib, pandas and numba
    then = (
        "from empc_cli.core.runner import EXPERIMENTS\n"
        "EXPERIMENTS['auv'].figure_specs()\n"
        "EXPERIMENTS['auv'].claims()\n"
        "import empc_cli.studies.auv.tables, empc_cli.studies.pbr.run\n"
        "import numpy; numpy.median([1.0])\n"
    )
    found = imported_after(auv_run(str(tmp_path)), then)
    assert {"matplotlib", "pandas", "numba", "numpy.ma"} <= set(found), found

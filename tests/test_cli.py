"""The command line: errors are one line with exit code 2; runs are written and kept."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from empc_cli.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[1]


def empc(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "empc_cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["run", "nosuch"], "No such command"),
        (["run", "unobservable", "--filter", "xyz"], "'xyz' is not one of"),
        (["run", "unobservable", "--filter", "ekf", "--steps", "-5"], "--steps"),
        (
            ["run", "unobservable", "--filter", "ekf", "--spec", "/nonexistent.toml"],
            "cannot read spec",
        ),
        (["check", "--seeds", "0"], "--seeds"),
        (["report", "--only", "fig9_99"], "unknown figure 'fig9_99'"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, fragment, tmp_path):
    res = empc(*args, "--results", str(tmp_path)) if args[0] == "report" else empc(*args)
    assert res.returncode == 2, res.stderr
    assert fragment in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.stderr


def test_malformed_spec(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\nvar_w = 1\n")
    res = empc("run", "unobservable", "--filter", "ekf", "--spec", str(bad))
    assert res.returncode == 2 and "malformed spec" in res.stderr


def test_missing_trace_for_report(tmp_path):
    res = empc("report", "--results", str(tmp_path), "--only", "fig5_06")
    assert res.returncode == 2 and "does not exist" in res.stderr


def test_run_writes_trace_and_second_run_is_kept(tmp_path):
    out = tmp_path / "ekf.h5"
    res = empc(
        "run",
        "unobservable",
        "--filter",
        "ekf",
        "--steps",
        "12",
        "--seed",
        "4",
        "--out",
        str(out),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    trace = read_trace(out)
    assert trace.steps == 12 and trace.seed == 4 and trace.config["run"]["steps"] == 12
    again = empc(
        "run", "unobservable", "--filter", "ekf", "--steps", "12", "--seed", "4", "--out", str(out)
    )
    assert "kept" in again.stdout


def test_list_names_figures():
    res = empc("list")
    assert res.returncode == 0 and "fig5_06" in res.stdout and "fig5_07" in res.stdout


HEAVY_MODULES = ("cvxpy", "matplotlib", "dask", "distributed", "pandas", "numba", "h5py")


@pytest.mark.parametrize("argv", [["version"], ["--help"], ["run", "--help"]])
def test_start_up_imports_no_heavy_library(argv):
    # `empc version` / `empc --help` import the command line only: the solvers, plotting,
    # Dask, pandas and numba are imported by the commands that use them (docs/performance.md)
    code = (
        "import sys\n"
        f"sys.argv = ['empc', *{argv!r}]\n"
        "from empc_cli.cli import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        f"print(sorted(m for m in {HEAVY_MODULES!r} if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_running_a_command_imports_what_it_uses():
    # the check above can fail: loading the PBR family does import numba and pandas
    code = (
        "import sys\n"
        "from empc_cli.core.runner import experiment\n"
        "experiment('pbr')\n"
        "print('numba' in sys.modules, 'pandas' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert out.stdout.split() == ["True", "True"], out.stderr

"""The command line: errors are one line with exit code 2; runs are written and kept.

Most tests call the entry point in this process (tests/helpers.py); the ones about the
process itself (the exit code and stderr a shell sees, what a fresh process imports) start
a real ``python -m empc_cli``.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from empc_cli.core.trace import read_trace
from tests.helpers import ROOT, empc, empc_process

BAD_INPUTS = [
    (["run", "nosuch"], "No such command"),
    (["run", "unobservable", "--filter", "xyz"], "'xyz' is not one of"),
    (["run", "unobservable", "--filter", "ekf", "--steps", "-5"], "--steps"),
    (
        ["run", "unobservable", "--filter", "ekf", "--spec", "/nonexistent.toml"],
        "cannot read spec",
    ),
    (["check", "--seeds", "0"], "--seeds"),
    (["report", "--only", "fig9_99"], "unknown figure 'fig9_99'"),
]


def _one_line_exit_2(res: subprocess.CompletedProcess, fragment: str) -> None:
    assert res.returncode == 2, res.stderr
    assert fragment in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize("args, fragment", BAD_INPUTS)
def test_bad_input_is_one_line_exit_2(args, fragment, tmp_path):
    res = empc(*args, "--results", str(tmp_path)) if args[0] == "report" else empc(*args)
    _one_line_exit_2(res, fragment)


@pytest.mark.parametrize(
    "args, fragment",
    [
        BAD_INPUTS[0],
        BAD_INPUTS[3],
        (["run", "unobservable", "--filter", "ekf", "--spec", "{bad}"], "malformed spec"),
    ],
    ids=["usage-error", "empc-error", "malformed-spec"],
)
def test_bad_input_in_a_real_process(args, fragment, tmp_path):
    """The shell's view: exit status 2 and one line from a fresh interpreter (a usage error
    of click, an EmpcError raised before any run, a spec that does not parse)."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\nvar_w = 1\n")
    _one_line_exit_2(empc_process(*(a.replace("{bad}", str(bad)) for a in args)), fragment)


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


def test_warm_runs_the_figure_cases_of_the_studies_with_numba_kernels(monkeypatch, tmp_path):
    # make venv runs `empc warm` to fill numba's kernel cache; it runs each figure case of
    # the studies that declare numba kernels, and writes no trace
    import empc_cli.api
    from empc_cli.core.runner import EXPERIMENTS

    calls: list[tuple[str, str]] = []
    monkeypatch.setattr(empc_cli.api, "run", lambda name, case: calls.append((name, case)))
    res = empc("warm", "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    expected = [(e.name, c) for e in EXPERIMENTS.values() if e.numba_kernels for c in e.cases]
    assert calls == expected
    assert {name for name, _ in calls} == {"pbr", "unobservable"}
    assert not any(tmp_path.iterdir())


def test_make_rewarms_after_an_edit_of_any_file_with_numba_code():
    # the Makefile's warm stamp depends on the files its grep pattern finds; numba's cache
    # misses edits of register_jitable helpers in other files, so every file that imports
    # numba must be among them
    import re

    makefile = (ROOT / "Makefile").read_text()
    pattern = re.search(
        r"NUMBA_SOURCES := \$\(shell grep -rlE --include='\*.py' '([^']+)'", makefile
    )
    assert pattern, "the Makefile lists no numba sources"
    uses_numba = {
        p
        for p in (ROOT / "empc_cli").rglob("*.py")
        # core/compiled.py reads numba's cache locators only (no kernel of its own)
        if re.search(r"^\s*(from|import) numba\b(?!\.core\.caching)", p.read_text(), re.M)
    }
    assert len(uses_numba) >= 5
    missed = sorted(str(p) for p in uses_numba if not re.search(pattern[1], p.read_text()))
    assert not missed
    assert re.search(
        r"^\$\(WARM\): \$\(STAMP\) \$\(NUMBA_SOURCES\) \$\(NATIVE_SOURCES\)\n"
        r"\tfind empc_cli .*-delete\n\trm -rf empc_cli/studies/auv/__pycache__/casadi$",
        makefile,
        re.M,
    )
    # and the AUV runs' compiled CasADi functions (model_casadi.native) are rebuilt after an
    # edit of the model, its CasADi form, the EKF's equations or the spec their constants
    # come from
    native = re.search(r"^NATIVE_SOURCES := (.+)$", makefile, re.M)
    assert native and set(native[1].split()) >= {
        "empc_cli/studies/auv/model.py",
        "empc_cli/studies/auv/model_casadi.py",
        "empc_cli/estimation/ekf.py",
        "experiments/auv.toml",
    }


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
    # the check above can fail: loading the PBR family's run and tables does import numba and
    # pandas (loading the family alone does not: tests/test_imports.py)
    code = (
        "import sys\n"
        "from empc_cli.core.runner import experiment\n"
        "experiment('pbr')\n"
        "import empc_cli.studies.pbr.run, empc_cli.studies.pbr.tables\n"
        "print('numba' in sys.modules, 'pandas' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert out.stdout.split() == ["True", "True"], out.stderr


def test_runs_and_claims_do_not_import_the_reference_solver():
    # cvxpy (1.1-1.8 s to import) is the QP's test oracle only: loading every experiment with
    # its run module and claims (what a worker or the claim evaluation does) leaves it out;
    # the oracle itself imports it (so the check can fail)
    code = (
        "import sys\n"
        "import importlib\n"
        "from empc_cli.core.runner import EXPERIMENTS, claims\n"
        "for name in EXPERIMENTS:\n"
        "    importlib.import_module(EXPERIMENTS.study(name).__name__ + '.run')\n"
        "claims()\n"
        "print('cvxpy' in sys.modules)\n"
        "from empc_cli.control.qp import solve_box_qp_cvxpy\n"
        "solve_box_qp_cvxpy([[1.0]], [1.0], [-1.0], [1.0])\n"
        "print('cvxpy' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert out.stdout.split() == ["False", "True"], out.stderr


def test_in_process_runner_shows_an_escaped_exception(monkeypatch):
    # the in-process empc() of the tests can fail: an exception escaping main is exit 1 with
    # its traceback on stderr (as the interpreter prints it), not a silent pass
    import empc_cli

    class Broken:
        def __str__(self) -> str:
            raise RuntimeError("broken version")

    # the command looks the version up when it prints it (empc_cli.__version__)
    monkeypatch.setattr(empc_cli, "__version__", Broken(), raising=False)
    res = empc("version")
    assert res.returncode == 1 and "Traceback" in res.stderr
    assert "RuntimeError: broken version" in res.stderr
    with pytest.raises(AssertionError):
        _one_line_exit_2(res, "version")


def _help_texts() -> dict[str, str]:
    """``empc ... --help`` of every command and group, as printed."""
    from empc_cli.cli import command

    texts, todo = {}, [[]]
    while todo:
        path = todo.pop()
        res = empc(*path, "--help")
        assert res.returncode == 0, res.stderr
        texts[" ".join(path)] = res.stdout
        node = command()
        for name in path:
            node = node.commands[name]
        todo += [[*path, name] for name in getattr(node, "commands", {})]
    return texts


def test_help_texts_are_clean():
    """No text eaten as markup, no value placeholder on a flag, no 19-digit range."""
    texts = _help_texts()
    assert len(texts) > 20
    assert "(default: spec [sweep])" in " ".join(texts["sweep"].split())
    for where, text in texts.items():
        assert "<bool>" not in text, where
        assert "9223372036854775807" not in text, where
        assert "make " not in text and "docs/" not in text, where


def test_version_option():
    from empc_cli import __version__

    res = empc("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"empc {__version__}"


def test_the_api_is_listed_by_dir_and_all():
    import empc_cli

    names = {"run", "load", "check", "sweep", "diff", "resolved_config"}
    assert names <= set(empc_cli.__all__) and names <= set(dir(empc_cli))
    assert all(callable(getattr(empc_cli, n)) for n in names)


def test_the_progress_bar_shows_a_trace_name_as_written(tmp_path):
    # a bar's description is the trace's name, not rich markup ("[bold]" was eaten)
    out = tmp_path / "a[bold]b.h5"
    res = empc_process(
        "run", "auv", "--controller=C4", "--offset=100", "--duration=1", f"--out={out}"
    )
    assert res.returncode == 0, res.stderr
    assert "auv a[bold]b " in res.stdout

"""Running ``empc`` from the tests: in this process (the default) or as a real subprocess.

``empc(*args)`` calls the console entry point ``empc_cli.cli.main`` in this process with
``sys.argv``, stdout and stderr redirected, so a test pays no interpreter start-up and no
import of empc (~0.5 s each on 2 idle cores, several seconds under load). Its result looks
like a finished subprocess (``returncode``, ``stdout``, ``stderr``): ``main`` ends with
``sys.exit(code)``, and an exception that escapes ``main`` (a bug: the user would see a
traceback) becomes exit code 1 with the traceback on stderr, as the interpreter would print
it, so a test asserting exit 2 and no traceback still fails on it.

``empc_process(*args)`` starts ``python -m empc_cli`` for the tests that are about the process
itself: the exit code the shell sees, no traceback printed by the interpreter, what a fresh
process imports (tests/test_cli.py keeps these).
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def empc(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """``empc ARGS`` in this process, run from ``cwd``."""
    from empc_cli.cli import main

    out, err = io.StringIO(), io.StringIO()
    argv = ["empc", *args]
    old = sys.argv
    sys.argv = argv
    try:
        with (
            contextlib.chdir(cwd),
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
        ):
            try:
                main()
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except Exception:  # escaped main: the interpreter would print it, exit 1
                traceback.print_exc(file=err)
                code = 1
    finally:
        sys.argv = old
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


def empc_process(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """``python -m empc_cli ARGS`` as a subprocess (the process boundary itself)."""
    return subprocess.run(
        [sys.executable, "-m", "empc_cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def auv_settings(spec: dict, controller: str, **changes: object):
    """The spec's MPC settings of ``controller`` with ``changes`` (the AUV's mpc table)."""
    from empc_cli.studies.auv.mpc import MpcSettings

    return MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": controller, **changes}})


def auv_state(params, w=0.0, q=0.0, theta=0.0, kappa=0.0, x_f=0.0):
    """An AUV state at the vehicle's surge speed."""
    import numpy as np

    return np.array([params.surge_speed_m_s, w, q, theta, kappa, x_f])


def bare_claim(expected: bool = True, seeded: bool = True, min_fraction: float = 0.9):
    """A claim of the section-5.4 experiment whose predicate always holds (for the verdict
    and ledger rules, which read only its fields)."""
    from empc_cli.claims import Claim

    return Claim(
        id="x",
        figure="fig5_06",
        statement="s",
        statistic="t",
        threshold="< 1",
        experiment="unobservable",
        cases=("ukf",),
        predicate=lambda traces: (True, 0.0),
        seeded=seeded,
        min_fraction=min_fraction,
        expected=expected,
    )


def sigint_as_at_a_terminal() -> None:
    """``preexec_fn`` of a child that a test interrupts: SIGINT at its default, as a shell at
    a terminal starts a command (a shell that runs the suite as a background job, ``make test
    &``, starts it with SIGINT ignored, which Python and so the child would keep)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)

"""Chapter 3: AUV bottom following, MPC C1-C6 with a state-dependent input weight, the EKF,
cond(H); beyond the thesis the SQP nonlinear MPC C7 and the offset sweep.

The study's one declaration: name, title, place in the thesis and ``experiment()`` (run,
cases, figures, tables, claims, sweep). Light to import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from empc_cli.core.deferred import Deferred
from empc_cli.core.options import Option
from empc_cli.errors import EmpcError

if TYPE_CHECKING:
    from empc_cli.core.runner import Experiment, FigureSpec

NAME = "auv"
TITLE = "AUV bottom following, MPC C1-C6 with state-dependent input weight (chapter 3)"
ORDER = "3"
CONDITION_FIGURES = {"fig3_34": 100, "fig3_35": 20}  # C3 vs C4 at this offset (m)
# controller -> (prediction model, input weight) of section 3.3
CONTROLLERS: dict[str, tuple[str, str]] = {
    "C1": ("lti", "constant"),
    "C2": ("lti", "state"),
    "C3": ("ltv", "constant"),
    "C4": ("ltv", "state"),
    "C5": ("ltv-lti", "constant"),
    "C6": ("ltv-lti", "state"),
}
NONLINEAR_CONTROLLER = "C7"  # SQP nonlinear MPC, beyond the thesis (nmpc.py)
ESTIMATORS = ("ekf", "true")
OFFSET_RANGE_M = (0.0, 1000.0)  # as run.offset_m in core/schema.py

HELP = "Chapter 3: AUV bottom following with MPC C1-C6 and an EKF (one case, or --all)."
OPTIONS = (  # of 'empc run auv'
    Option(
        "controller",
        "MPC C1-C6 (section 3.3); C7: SQP nonlinear MPC (beyond the thesis).",
        choices=(*CONTROLLERS, NONLINEAR_CONTROLLER),
    ),
    Option(
        "offset",
        "Initial height above the 10 m target altitude (m, in (0, 1000]).",
        kind=float,
        within=OFFSET_RANGE_M,
    ),
    Option(
        "all_cases", "The 18 thesis runs C1-C6 and C7 x 20, 50, 100 m.", kind=bool, flag="--all"
    ),
    Option(
        "estimator",
        "EKF, or the true state (full state feedback).",
        "run.estimator",
        choices=ESTIMATORS,
    ),
    Option(
        "duration", "Run length (s, in (0, 100000]).", "run.duration_s", kind=float, within=(0, 1e5)
    ),
)


def run_cases(values: dict[str, Any], exp: Experiment) -> list[dict[str, Any]]:
    """One case (--controller and --offset) or the thesis and C7 cases (--all; tableS3_6's
    reading runs are built by ``empc all``)."""
    from .cases import nmpc_cases, thesis_cases

    common = {o.key: values[o.name] for o in OPTIONS if o.key is not None}
    if values["all_cases"]:
        cases = {**thesis_cases(), **nmpc_cases()}
        if values["controller"] is not None or values["offset"] is not None or values["out"]:
            raise EmpcError(
                f"--all runs the {len(cases)} registered cases: drop --controller, --offset, --out"
            )
        return [{**case, **common} for case in cases.values()]
    if (values["controller"] is None or values["offset"] is None) and not values["print_config"]:
        raise EmpcError("give --controller and --offset, or --all")  # --print-config: the spec's
    return [{"mpc.controller": values["controller"], "run.offset_m": values["offset"], **common}]


def experiment() -> Experiment:
    """The study; its run, claims, tables, figures and sweep are imported when first used
    (``empc list`` reads the cases only; a run imports no plotting, no pandas: start-up,
    docs/performance.md)."""
    from empc_cli.core.runner import Experiment

    from . import cases

    return Experiment(
        name=NAME,
        title=TITLE,
        run=Deferred(f"{__name__}.run", "run"),
        case_of=cases.case_of,
        cases={**cases.thesis_cases(), **cases.nmpc_cases(), **cases.reading_cases()},
        figures=cases.FIGURES,
        steps_of=cases.steps_of,
        figure_specs=_figure_specs,
        tables=Deferred(f"{__name__}.tables", "write"),
        claims=Deferred(f"{__name__}.claims", "CLAIMS", list),
        sweep_points=_sweep_points,
        sweep_figure="figS3_1",
        benchmark=_benchmark,
        derive=Deferred(f"{__name__}.robustness", "derive"),
        invalid=Deferred(f"{__name__}.robustness", "invalid"),
        captions=_captions,
        warm=_warm,
    )


def _sweep_points(seeds: int | None) -> list[dict[str, Any]]:
    from empc_cli.core.sweep import auv_grid, spec_seeds, with_seeds

    return with_seeds(auv_grid(), seeds or spec_seeds(NAME))


def _warm() -> None:
    """``empc warm``: the per-step CasADi functions of the AUV runs compiled to C for the
    spec's parameters (``model_casadi.native_of``: the libraries and their index), by one
    short run of each model that has its own: C3 (LTV: the models along the plan; also the
    plant's RK4 step and the EKF's update and predict, which every controller shares), C5
    (LTV-LTI: the model at one point) and C7 (its SQP's two). Runs with other parameters
    (the robustness draws) use CasADi's virtual machine, with the same values. A function
    that could not be compiled (a cache folder that cannot be written, no C compiler) is
    said in one note: the runs still work, in the VM."""
    from empc_cli.core.runner import resolve_config
    from empc_cli.errors import note

    from . import model_casadi, run
    from .cases import nmpc_cases, thesis_cases

    cases = {**thesis_cases(), **nmpc_cases()}
    model_casadi.COMPILE_MISSING = True
    try:
        for case in (cases["C3-offset20"], cases["C5-offset20"], cases["C7-offset20"]):
            run.run(resolve_config(NAME, {**case, "run.duration_s": 0.4}), None)
    finally:
        model_casadi.COMPILE_MISSING = False
    missing = sorted(
        {f.name() for _, f in model_casadi._native.values() if not model_casadi.is_native(f)}
    )
    if missing:
        note(
            f"the AUV's CasADi functions {', '.join(missing)} could not be compiled into "
            f"{model_casadi.NATIVE_CACHE} (not writable, or no C compiler): AUV runs evaluate "
            "them in CasADi's virtual machine (the same numbers, slower)"
        )


def _captions() -> dict[str, str]:
    """Figs 3.2-3.33, one pair per thesis case: what each shows."""
    from . import captions as static
    from . import figures
    from .cases import FIGURES

    captions = dict(static.CAPTIONS)
    for case, ids in FIGURES.items():
        controller, offset = case.split("-offset")
        weight = figures.CONTROLLERS[controller]
        what = f"{controller} ({weight}), {offset} m above the target altitude"
        captions[ids[0]] = f"{what}: true state and EKF estimate."
        captions[ids[1]] = f"{what}: rudder input and measured altitude; path in the earth frame."
    return captions


def _benchmark(overrides: dict[str, Any], spec: Any) -> str:
    """Per-step median times of C1-C7 and the EKF over ``run.steps`` steps from the offset."""
    from empc_cli.core.runner import resolve_config

    from . import run

    delta = resolve_config(NAME, {}, spec)["mpc"]["sample_time_s"]
    steps = overrides.pop("run.steps")
    config = resolve_config(NAME, {**overrides, "run.duration_s": steps * delta}, spec)
    return run.benchmark(config)


def _figure_specs() -> dict[str, FigureSpec]:
    from functools import partial

    from empc_cli.core.runner import FigureSpec
    from empc_cli.report import diagrams

    from . import figures
    from .cases import FIGURES
    from .tables import NMPC_COMPARISON

    specs = {"fig3_01": FigureSpec("fig3_01", "", (), diagrams.draw_auv_frames)}
    for case, ids in FIGURES.items():
        state_id, io_id = ids[0], ids[1]
        specs[state_id] = FigureSpec(
            state_id, NAME, (case,), partial(figures.draw_state, fig_id=state_id)
        )
        specs[io_id] = FigureSpec(
            io_id, NAME, (case,), partial(figures.draw_io_trajectory, fig_id=io_id)
        )
    for fig_id, offset in CONDITION_FIGURES.items():
        cases = (f"C3-offset{offset}", f"C4-offset{offset}")
        specs[fig_id] = FigureSpec(
            fig_id, NAME, cases, partial(figures.draw_condition, fig_id=fig_id)
        )
    specs["figS3_1"] = FigureSpec("figS3_1", NAME, (), figures.draw_sweep, table=True)
    specs["figS3_2"] = FigureSpec("figS3_2", NAME, NMPC_COMPARISON, figures.draw_nmpc)
    return specs

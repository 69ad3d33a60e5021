"""Oracle tests of the compiled AUV model (empc_cli.studies.auv.model_casadi) against numpy.

Every compiled function must agree with the numpy code it replaces at run time to 1e-12
(relative to the size of the numbers), in every plant mode, at states away from trim.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys
import sysconfig
import tomllib
from pathlib import Path

import numpy as np
import pytest

from empc_cli.control.condensed import condense
from empc_cli.studies.auv import model as auv
from empc_cli.studies.auv import model_casadi as auv_casadi
from empc_cli.studies.auv.mpc import AuvMpc, MpcSettings, _reduce, ltv_along_plan
from empc_cli.studies.auv.nmpc import AuvNmpc, SqpSettings, nonlinear_cost
from empc_cli.studies.auv.run import AuvEkf, AuvPlant, EkfSettings

SPEC_PATH = Path(__file__).resolve().parents[1] / "experiments" / "auv.toml"
DT, NP = 0.2, 30
MODES = [("held", "abs"), ("dynamic", "abs"), ("held", "literal"), ("dynamic", "literal")]


@pytest.fixture(scope="module")
def spec() -> dict:
    with SPEC_PATH.open("rb") as handle:
        return tomllib.load(handle)


def params_of(spec: dict, surge: str, crossflow: str) -> auv.AuvParams:
    base = auv.AuvParams.from_spec(spec)
    return dataclasses.replace(base, surge=surge, crossflow=crossflow)


def random_state(rng: np.random.Generator) -> np.ndarray:
    """A state well away from trim: heave, pitch rate, pitch, offset and floor state."""
    x = np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    x += rng.normal(0.0, [0.2, 0.2, 0.1, 0.3, 40.0, 0.01])
    return x


def close(actual: np.ndarray, expected: np.ndarray, rel: float = 1e-12) -> bool:
    scale = max(1.0, float(np.max(np.abs(expected))))
    return bool(np.max(np.abs(np.asarray(actual) - expected)) <= rel * scale)


@pytest.mark.parametrize(("surge", "crossflow"), MODES)
def test_euler_affine_matches_the_analytic_jacobians(spec: dict, surge: str, crossflow: str):
    p = params_of(spec, surge, crossflow)
    evaluate = auv_casadi.Evaluator(auv_casadi.euler_affine(p, DT))
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, beta = random_state(rng), rng.uniform(-0.5, 0.5)
        x_next, a, b, c = auv_casadi.split_affine(evaluate(x, beta))
        reference = _reduce(*auv.euler_jacobians(x, np.asarray(beta), DT, p), x[auv.U])
        assert close(x_next, auv.euler_step(x, beta, DT, p))
        assert close(a, reference.A) and close(b, reference.B[:, 0]) and close(c, reference.c)


@pytest.mark.parametrize(("surge", "crossflow"), MODES)
def test_plant_step_matches_numpy_rk4(spec: dict, surge: str, crossflow: str):
    p = params_of(spec, surge, crossflow)
    evaluate = auv_casadi.Evaluator(auv_casadi.plant_step(p, DT, 4))
    rng = np.random.default_rng(4)
    for _ in range(20):
        x, pose = random_state(rng), rng.normal(0.0, [50.0, 20.0, 0.2])
        beta, xi = rng.uniform(-0.5, 0.5), rng.normal(0.0, 1.0 / np.sqrt(DT))
        x_ref, pose_ref = auv.rk4_step_with_position(x, pose, beta, xi, DT, 4, p)
        out = evaluate(x, pose, beta, xi)
        assert close(out[:6], x_ref) and close(out[6:], pose_ref)


def test_c7_cost_matches_numpy_cost(spec: dict):
    p = auv.AuvParams.from_spec(spec)
    s = MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": "C7"}})
    nmpc = AuvNmpc(p, s, SqpSettings(**spec["nmpc"]))
    rng = np.random.default_rng(5)
    for _ in range(10):
        x, plan = random_state(rng), rng.uniform(-0.5, 0.5, s.horizon)
        expected = nonlinear_cost(x, plan, nmpc.Q, nmpc.S, nmpc.R, p, DT)
        assert nmpc.cost(x, plan) == pytest.approx(expected, rel=1e-12)


def same_qp(qp, ref) -> bool:
    return close(qp.H, ref.H) and close(qp.g, ref.g) and close(qp.const, ref.const)


@pytest.mark.parametrize("kernel", [True, False])
@pytest.mark.parametrize(("surge", "crossflow"), MODES)
@pytest.mark.parametrize("controller", ["C3", "C4", "C5", "C6"])
def test_compiled_qp_is_the_numpy_condensed_qp(
    spec: dict, controller: str, surge: str, crossflow: str, kernel: bool, monkeypatch
):
    """The compiled condensed QP (the affine models and the C kernel, or the all-CasADi
    fallback: rollout, models and the backward recursion in one call) is condense of the
    numpy prediction model, in every plant mode, at states far from trim and a random
    previous plan."""
    if kernel and not auv_casadi.condensed.BACKWARD_KERNEL_BUILT:
        pytest.skip("control._condense is not built")
    monkeypatch.setattr(auv_casadi.condensed, "BACKWARD_KERNEL_BUILT", kernel)
    p = params_of(spec, surge, crossflow)
    mpc = AuvMpc(p, MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": controller}}))
    assert isinstance(mpc._compiled, auv_casadi.KernelQp) == kernel
    rng = np.random.default_rng(6)
    for _ in range(5):
        mpc.plan = rng.uniform(-0.5, 0.5, NP)
        x, shifted = random_state(rng), np.append(mpc.plan[1:], 0.0)
        R = mpc.input_weight(x[auv.KAPPA])
        model = mpc.prediction_model(x, shifted)
        ref = condense(model.A, model.B, x[1:], mpc.Q, R, mpc.S, c=model.c)
        assert same_qp(mpc.condensed_qp(x, R), ref)


@pytest.mark.skipif(
    not auv_casadi.condensed.BACKWARD_KERNEL_BUILT, reason="control._condense is not built"
)
@pytest.mark.parametrize(("surge", "crossflow"), MODES)
@pytest.mark.parametrize("held", [False, True])
def test_kernel_qp_is_the_casadi_qp(spec: dict, held: bool, surge: str, crossflow: str):
    """The affine models + C kernel (what C3-C7 run where it is built) against the all-CasADi
    condensed QP (the fallback) on the AUV's models: to 1e-12, H exactly symmetric."""
    p = params_of(spec, surge, crossflow)
    s = MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": "C3"}})
    mpc = AuvMpc(p, s)
    weights = tuple(tuple(map(tuple, W)) for W in (mpc.Q, mpc.S))
    factory = auv_casadi.held_qp if held else auv_casadi.ltv_qp
    compiled = (auv_casadi.held_condensed_qp if held else auv_casadi.ltv_condensed_qp)(
        p, DT, NP, weights
    )
    kernel, casadi = factory(p, DT, NP, weights), auv_casadi.Evaluator(compiled)
    assert isinstance(kernel, auv_casadi.KernelQp)
    rng = np.random.default_rng(12)
    for _ in range(5):
        x, R = random_state(rng), rng.uniform(0.01, 2.0)
        plan = rng.uniform(-0.5, 0.5) if held else rng.uniform(-0.5, 0.5, NP)
        flat, ref = kernel(x, plan, R), casadi(x, plan, R)
        H = flat[: NP * NP].reshape(NP, NP)
        assert np.array_equal(H, H.T)
        assert close(flat, ref)


def random_weight(rng: np.random.Generator, n: int, rank: int) -> np.ndarray:
    factor = rng.normal(size=(n, rank))
    return factor @ factor.T


@pytest.mark.parametrize("held", [False, True])
def test_backward_condensing_is_condense_on_random_models(held: bool):
    """The backward recursion of _condensed_sx against condense (the Gamma of (3.42)) on
    random dense, non-symmetric A_i (a different one per step unless held), dense B_i, c_i and
    dense weights Q, S of full and of low rank: H, g and const to 1e-12, H exactly
    symmetric."""
    import casadi as ca

    n, horizon = 5, 12
    rng = np.random.default_rng(9)
    count = 1 if held else horizon
    a_sym = [ca.SX.sym(f"a{i}", n, n) for i in range(count)]
    b_sym = [ca.SX.sym(f"b{i}", n) for i in range(count)]
    c_sym = [ca.SX.sym(f"c{i}", n) for i in range(count)]
    z0, R = ca.SX.sym("z0", n), ca.SX.sym("R")
    models = list(zip(a_sym, b_sym, c_sym, strict=True)) * (horizon if held else 1)
    for Q, S in [
        (random_weight(rng, n, n), random_weight(rng, n, n)),
        (random_weight(rng, n, 2), random_weight(rng, n, 4)),
    ]:
        out = auv_casadi._condensed_sx(models, z0, (Q, S), R, held=held)
        function = ca.Function("qp", [*a_sym, *b_sym, *c_sym, z0, R], [out])
        for _ in range(3):
            A = rng.normal(0.0, 0.5, (count, n, n)) + np.eye(n)
            B, c = rng.normal(size=(count, n)), rng.normal(size=(count, n))
            x0, weight = rng.normal(size=n), rng.uniform(0.1, 2.0)
            flat = np.asarray(function(*A, *B, *c, x0, weight)).ravel()
            H = flat[: horizon**2].reshape(horizon, horizon)
            reps = horizon if held else 1
            ref = condense(
                np.repeat(A, reps, 0),
                np.repeat(B, reps, 0)[:, :, None],
                x0,
                Q,
                weight,
                S,
                c=np.repeat(c, reps, 0),
            )
            assert np.array_equal(H, H.T)
            assert close(H, ref.H) and close(flat[horizon**2 : -1], ref.g)
            assert close(flat[-1], ref.const)


def test_c7_qp_is_the_numpy_condensed_qp(spec: dict):
    p = auv.AuvParams.from_spec(spec)
    s = MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": "C7"}})
    nmpc = AuvNmpc(p, s, SqpSettings(**spec["nmpc"]))
    rng = np.random.default_rng(8)
    for _ in range(5):
        x, plan = random_state(rng), rng.uniform(-0.5, 0.5, NP)
        model = ltv_along_plan(x, plan, p, DT)[0]
        ref = condense(model.A, model.B, x[1:], nmpc.Q, nmpc.R, nmpc.S, c=model.c)
        assert same_qp(nmpc.condensed_qp(x, plan), ref)


@pytest.mark.parametrize("kernel", [True, False])
@pytest.mark.parametrize(("surge", "crossflow"), MODES)
def test_c7_iterate_cost_and_qp_are_the_numpy_ones(
    spec: dict, surge: str, crossflow: str, kernel: bool, monkeypatch
):
    """C7's one call at an SQP iterate (affine_models_cost + the C kernel, or the two
    all-CasADi functions): J(U) is nonlinear_cost and the cost-only rollout_cost, the QP is
    condense of the numpy ltv_along_plan at the same plan, to 1e-12, in every plant mode; a
    cost at another plan moves the QP's point with it."""
    if kernel and not auv_casadi.condensed.BACKWARD_KERNEL_BUILT:
        pytest.skip("control._condense is not built")
    monkeypatch.setattr(auv_casadi.condensed, "BACKWARD_KERNEL_BUILT", kernel)
    p = params_of(spec, surge, crossflow)
    s = MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": "C7"}})
    nmpc = AuvNmpc(p, s, SqpSettings(**spec["nmpc"]))
    iterate = nmpc._iterate
    assert (iterate._kernel is not None) == kernel
    rng = np.random.default_rng(13)
    for _ in range(5):
        x, plan = random_state(rng), rng.uniform(-0.5, 0.5, NP)
        J = iterate.cost(x, plan)
        assert J == pytest.approx(nonlinear_cost(x, plan, nmpc.Q, nmpc.S, nmpc.R, p, DT), rel=1e-12)
        assert J == pytest.approx(nmpc.cost(x, plan), rel=1e-12)
        model = ltv_along_plan(x, plan, p, DT)[0]
        ref = condense(model.A, model.B, x[1:], nmpc.Q, nmpc.R, nmpc.S, c=model.c)
        flat = iterate.qp()
        assert same_qp(nmpc.condensed_qp(x, plan, flat), ref)
        assert ref.cost(plan) == pytest.approx(J, rel=1e-10)  # the QP matches J at U


def c7_functions(spec: dict) -> list:
    p = auv.AuvParams.from_spec(spec)
    s = MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": "C7"}})
    nmpc = AuvNmpc(p, s, SqpSettings(**spec["nmpc"]))
    weights = tuple(tuple(map(tuple, W)) for W in (nmpc.Q, nmpc.S))
    return [
        auv_casadi.affine_models_cost(p, DT, NP, *weights, nmpc.R),
        auv_casadi.rollout_cost(p, DT, NP, *weights, nmpc.R),
    ]


@pytest.mark.skipif(
    shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) is None,
    reason="no C compiler",
)
def test_native_c7_functions_are_bitwise_the_virtual_machine(spec: dict, tmp_path, monkeypatch):
    """C7's functions compiled to C (model_casadi.native) give bitwise the values of
    CasADi's virtual machine at states far from trim, and a second process-level lookup
    loads the cached library instead of compiling again."""
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", tmp_path)
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    rng = np.random.default_rng(14)
    for function in c7_functions(spec):
        compiled = auv_casadi.native(function)
        assert auv_casadi.is_native(compiled) and not auv_casadi.is_native(function)
        vm, fast = auv_casadi.Evaluator(function), auv_casadi.Evaluator(compiled)
        for _ in range(20):
            x, plan = random_state(rng), rng.uniform(-0.5, 0.5, NP)
            assert np.array_equal(fast(x, plan), vm(x, plan))
    assert len(list(tmp_path.glob("*.so"))) == 2
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(auv_casadi, "_compile", lambda *a: pytest.fail("compiled again"))
    assert all(auv_casadi.is_native(auv_casadi.native(f)) for f in c7_functions(spec))


def run_functions(spec: dict) -> list:
    """The per-step CasADi functions of C1-C6 runs (AuvPlant, AuvEkf, ltv_qp, held_qp) at the
    spec's parameters, each with a draw of its inputs far from trim."""
    p = auv.AuvParams.from_spec(spec)
    ekf = EkfSettings.from_spec(spec)

    def covariance(rng: np.random.Generator) -> np.ndarray:
        root = rng.normal(size=(NZ, NZ))
        return (root @ root.T).ravel(order="F")

    NZ = auv.N_STATES - 1
    return [
        (
            auv_casadi.plant_step(p, DT, spec["run"]["substeps"]),
            lambda r: (random_state(r), r.normal(0, 50, 3), r.uniform(-0.5, 0.5), r.normal(0, 2)),
        ),
        (
            auv_casadi.ekf_update(tuple(auv.MEASUREMENT_MATRIX[1:]), ekf.measurement_noise_var),
            lambda r: (random_state(r)[1:], covariance(r), r.normal(20, 40)),
        ),
        (
            auv_casadi.ekf_predict(p, DT, ekf.process_noise_var),
            lambda r: (random_state(r)[1:], covariance(r), r.uniform(-0.5, 0.5)),
        ),
        (
            auv_casadi.affine_models(p, DT, NP),
            lambda r: (random_state(r), r.uniform(-0.5, 0.5, NP)),
        ),
        (auv_casadi.affine_models(p, DT, 0), lambda r: (random_state(r), r.uniform(-0.5, 0.5))),
    ]


@pytest.mark.skipif(
    shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) is None,
    reason="no C compiler",
)
def test_native_run_functions_are_bitwise_the_virtual_machine(spec: dict, tmp_path, monkeypatch):
    """The plant's RK4 step, the EKF's update and predict and C3-C6's affine models compiled
    to C give bitwise the VM's values on random inputs far from trim, and the run's objects
    (AuvPlant, AuvEkf, AuvMpc) load them from the cache."""
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", tmp_path)
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    rng = np.random.default_rng(15)
    for function, draw in run_functions(spec):
        compiled = auv_casadi.native(function)
        assert auv_casadi.is_native(compiled) and not auv_casadi.is_native(function)
        vm, fast = auv_casadi.Evaluator(function), auv_casadi.Evaluator(compiled)
        for _ in range(50):
            args = draw(rng)
            assert np.array_equal(fast(*args), vm(*args))
    assert len(list(tmp_path.glob("*.so"))) == 5
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", False)
    p = auv.AuvParams.from_spec(spec)
    plant = AuvPlant(p, DT, spec["run"]["substeps"], np.zeros(3))
    ekf = AuvEkf(p, DT, EkfSettings.from_spec(spec))
    for controller in ("C3", "C5"):
        s = MpcSettings.from_spec({"mpc": {**spec["mpc"], "controller": controller}})
        models = AuvMpc(p, s)._compiled._models  # type: ignore[union-attr]
        assert auv_casadi.is_native(models.function)
    assert auv_casadi.is_native(plant._rk4.function)
    assert all(auv_casadi.is_native(e.function) for e in (ekf._update, ekf._predict))
    drawn = dataclasses.replace(p, mass_kg=p.mass_kg * 1.01)  # a robustness draw: the VM,
    # found by the cheap probe alone (no hash of the C code)
    monkeypatch.setattr(auv_casadi, "native_library", lambda f: pytest.fail("code hashed"))
    assert not auv_casadi.is_native(
        AuvPlant(drawn, DT, spec["run"]["substeps"], np.zeros(3))._rk4.function
    )
    assert not auv_casadi.is_native(
        AuvEkf(drawn, DT, EkfSettings.from_spec(spec))._predict.function
    )


def test_native_falls_back_to_the_virtual_machine(spec: dict, tmp_path, monkeypatch):
    """Without a cached library (and no compiling asked for), or when the compiler fails,
    native gives the CasADi function itself."""
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", tmp_path)
    monkeypatch.setattr(auv_casadi, "_native", {})
    function = c7_functions(spec)[1]
    assert auv_casadi.native(function) is function
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    monkeypatch.setattr(auv_casadi, "NATIVE_FLAGS", ("--no-such-flag",))
    assert auv_casadi.native(function) is function
    assert not list(tmp_path.glob("*.so"))


def test_compiled_ekf_matches_the_numpy_filter(spec: dict):
    """AuvEkf's compiled update and predict give ExtendedKalmanFilter on the numpy f and
    analytic jac_f_x, including a skipped update (missing measurement)."""
    p = auv.AuvParams.from_spec(spec)
    settings = EkfSettings.from_spec(spec)
    fast, slow = AuvEkf(p, DT, settings), AuvEkf(p, DT, settings, compiled=False)
    rng = np.random.default_rng(7)
    for k in range(50):
        y, beta = rng.normal(20.0, 5.0, 1), rng.uniform(-0.5, 0.5, 1)
        if k == 10:
            y[0] = np.nan
        for ekf in (fast, slow):
            ekf.update(y)
        assert close(fast.x_hat, slow.x_hat) and close(fast.P, slow.P)
        assert close(fast.gain, slow.gain)
        for ekf in (fast, slow):
            ekf.predict(beta)
        assert close(fast.x_hat, slow.x_hat) and close(fast.P, slow.P)


@pytest.mark.skipif(
    shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) is None,
    reason="no C compiler",
)
def test_native_of_loads_the_indexed_library_without_building(spec: dict, tmp_path, monkeypatch):
    """native_of records the library a compiled function went to (as `empc warm` does) and a
    later lookup loads it from that index entry alone (no CasADi function built, no C code
    hashed), with the VM's values; other parameters (one ulp), other sources or a torn
    entry never load it."""
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", tmp_path)
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    p, substeps = auv.AuvParams.from_spec(spec), spec["run"]["substeps"]
    args = (p, DT, substeps)
    assert auv_casadi.is_native(auv_casadi.native_of(auv_casadi.plant_step, *args))
    entry = auv_casadi.index_entry(auv_casadi.plant_step, args)
    assert entry is not None and (tmp_path / entry.read_text()).is_file()
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", False)
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(auv_casadi, "native_library", lambda f: pytest.fail("code hashed"))
    auv_casadi.plant_step.cache_clear()
    compiled = auv_casadi.native_of(auv_casadi.plant_step, *args)
    assert auv_casadi.is_native(compiled)
    assert auv_casadi.plant_step.cache_info().currsize == 0  # nothing built
    vm, fast = auv_casadi.Evaluator(auv_casadi.plant_step(*args)), auv_casadi.Evaluator(compiled)
    rng = np.random.default_rng(16)
    for _ in range(20):
        x, pose = random_state(rng), rng.normal(0, 50, 3)
        assert np.array_equal(fast(x, pose, 0.1, 0.3), vm(x, pose, 0.1, 0.3))
    # the entry's name holds every bit of the parameters and the sources' digest
    ulp = dataclasses.replace(p, mass_kg=float(np.nextafter(p.mass_kg, np.inf)))
    assert auv_casadi.index_entry(auv_casadi.plant_step, (ulp, DT, substeps)) != entry
    assert auv_casadi.index_entry(auv_casadi.plant_step, (p, DT, substeps + 1)) != entry
    assert auv_casadi.index_entry(auv_casadi.ekf_predict, args) != entry
    sources = auv_casadi.SOURCES_SHA256
    monkeypatch.setattr(auv_casadi, "SOURCES_SHA256", "an edited source")
    assert auv_casadi.index_entry(auv_casadi.plant_step, args) != entry
    # the sources' digest reads every source: one byte of one file, or one more file
    package = tmp_path / "package"
    shutil.copytree(auv_casadi.PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(auv_casadi, "PACKAGE", package)
    digests = [auv_casadi._sources_sha256()]
    with open(package / "estimation" / "kalman.py", "a") as source:
        source.write("\n")
    digests.append(auv_casadi._sources_sha256())
    (package / "studies" / "extra.py").write_text("")
    digests.append(auv_casadi._sources_sha256())
    assert digests[0] == sources and len(set(digests)) == 3
    monkeypatch.undo()
    # a torn entry is not used: the function is built, found by its code's hash, and the
    # entry written again
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", tmp_path)
    name, hashed = entry.read_text(), []
    monkeypatch.setattr(auv_casadi, "native_library", lambda f: hashed.append(f) or tmp_path / name)
    for torn in ("", name[:-3], name[:12]):
        monkeypatch.setattr(auv_casadi, "_native", {})
        entry.write_text(torn)
        assert auv_casadi.is_native(auv_casadi.native_of(auv_casadi.plant_step, *args))
        assert len(hashed) == 1 and entry.read_text() == name
        hashed.clear()
    # an index that cannot be written (a file in its place): the library all the same
    shutil.rmtree(entry.parent)
    entry.parent.write_text("")
    monkeypatch.setattr(auv_casadi, "_native", {})
    assert auv_casadi.is_native(auv_casadi.native_of(auv_casadi.plant_step, *args))


@pytest.mark.skipif(
    shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) is None,
    reason="no C compiler",
)
def test_indexed_libraries_load_without_casadi_with_its_values(spec: dict, tmp_path, monkeypatch):
    """functions.compiled loads an indexed library by ctypes while model_casadi is not imported
    (a run's start-up without CasADi): the same sizes and bitwise the outputs of
    casadi.external on that library and of the VM; with model_casadi imported it is
    native_of's function; other parameters (no entry) find no library."""
    from empc_cli.studies.auv import functions, native

    for module in (auv_casadi, native):
        monkeypatch.setattr(module, "NATIVE_CACHE", tmp_path)
    monkeypatch.setattr(auv_casadi, "_native", {})
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    p, ekf = auv.AuvParams.from_spec(spec), EkfSettings.from_spec(spec)
    builders = [  # in the order of run_functions
        ("plant_step", (p, DT, spec["run"]["substeps"])),
        ("ekf_update", (tuple(auv.MEASUREMENT_MATRIX[1:]), ekf.measurement_noise_var)),
        ("ekf_predict", (p, DT, ekf.process_noise_var)),
        ("affine_models", (p, DT, NP)),
        ("affine_models", (p, DT, 0)),
    ]
    rng = np.random.default_rng(17)
    for (name, args), (function, draw) in zip(builders, run_functions(spec), strict=True):
        external = auv_casadi.native_of(getattr(auv_casadi, name), *args)  # compiled, indexed
        assert auv_casadi.is_native(external) and functions.compiled(name, *args) is external
        with monkeypatch.context() as without:
            without.delitem(sys.modules, native.HEAVY)
            light = functions.compiled(name, *args)
        assert isinstance(light, native.CFunction) and auv_casadi.is_native(light)
        assert light.n_in() == external.n_in()
        assert [light.nnz_in(i) for i in range(light.n_in())] == [
            external.nnz_in(i) for i in range(external.n_in())
        ]
        assert (light.nnz_out(0), light.numel_out(0)) == (
            external.nnz_out(0),
            external.numel_out(0),
        )
        ours, theirs, vm = (auv_casadi.Evaluator(f) for f in (light, external, function))
        for _ in range(30):
            inputs = draw(rng)
            assert np.array_equal(ours(*inputs), theirs(*inputs))
            assert np.array_equal(ours(*inputs), vm(*inputs))
    drawn = dataclasses.replace(p, mass_kg=p.mass_kg * 1.01)
    assert native.indexed("plant_step", (drawn, DT, spec["run"]["substeps"])) is None


@pytest.mark.skipif(
    shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) is None,
    reason="no C compiler",
)
def test_a_damaged_or_misnamed_library_is_never_loaded(spec: dict, tmp_path, monkeypatch):
    """A library whose bytes are not those compiled (one byte altered, truncated: loading a
    truncated one is a SIGBUS; another function's copied over it), or an index entry naming
    another function's library, loads by neither path (ctypes, casadi.external): the VM's
    function, the same values; `empc warm` (COMPILE_MISSING) compiles the library again."""
    from empc_cli.studies.auv import native

    for module in (auv_casadi, native):
        monkeypatch.setattr(module, "NATIVE_CACHE", tmp_path)
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    p = auv.AuvParams.from_spec(spec)
    step, update = (p, DT, spec["run"]["substeps"]), (tuple(auv.MEASUREMENT_MATRIX[1:]), 1.0)
    monkeypatch.setattr(auv_casadi, "_native", {})
    for builder, args in (("plant_step", step), ("ekf_update", update)):
        assert auv_casadi.is_native(auv_casadi.native_of(getattr(auv_casadi, builder), *args))
    entry = auv_casadi.index_entry(auv_casadi.plant_step, step)
    other = auv_casadi.index_entry(auv_casadi.ekf_update, update)
    library, pristine = tmp_path / entry.read_text(), (tmp_path / entry.read_text()).read_bytes()

    def put(path: Path, data: bytes) -> None:  # a new file, as _compile (a loaded library
        path.with_suffix(".tmp").write_bytes(data)  # written in place would crash this one)
        os.replace(path.with_suffix(".tmp"), path)

    def loads() -> bool:
        monkeypatch.setattr(native, "_loaded", {})
        monkeypatch.setattr(auv_casadi, "_native", {})
        monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", False)
        light = native.indexed("plant_step", step)
        function = auv_casadi.native_of(auv_casadi.plant_step, *step)
        assert (light is None) == (not auv_casadi.is_native(function))
        return light is not None

    assert loads()
    altered = bytearray(pristine)
    altered[-1] ^= 1  # the section headers' last byte: loadable, other bytes
    for damage in (bytes(altered), pristine[:1000], (tmp_path / other.read_text()).read_bytes()):
        put(library, damage)
        assert not loads()
    put(library, pristine)
    assert loads()
    entry.write_text(other.read_text())  # the index names ekf_update's library: not
    monkeypatch.setattr(native, "_loaded", {})  # loaded; its own found by its code's hash
    monkeypatch.setattr(auv_casadi, "_native", {})
    assert native.indexed("plant_step", step) is None
    function = auv_casadi.native_of(auv_casadi.plant_step, *step)
    assert function.name() == "auv_plant_step" and auv_casadi.is_native(function)
    assert entry.read_text() == library.name  # the entry written again
    monkeypatch.setattr(auv_casadi, "COMPILE_MISSING", True)
    put(library, pristine[:1000])
    entry.write_text(library.name)
    monkeypatch.setattr(auv_casadi, "_native", {})
    assert auv_casadi.is_native(auv_casadi.native_of(auv_casadi.plant_step, *step))
    assert library.read_bytes() == pristine and loads()  # compiled again: the same bytes


def test_the_index_key_takes_casadis_version_once_per_process(monkeypatch):
    """native.indexed keys entries by the installed CasADi's version (casadi.__version__, as
    model_casadi's keys), read from its metadata once per process, not on every lookup."""
    import importlib.metadata

    import casadi

    from empc_cli.studies.auv import native

    lookups = []
    real = importlib.metadata.version
    monkeypatch.setattr(importlib.metadata, "version", lambda d: lookups.append(d) or real(d))
    native._casadi_version.cache_clear()
    for horizon in (3, 4):
        native.indexed("affine_models", (None, 0.2, horizon))
    assert lookups == ["casadi"] and native._casadi_version() == casadi.__version__


def test_warm_says_when_the_functions_could_not_be_compiled(tmp_path, monkeypatch, capsys):
    """`empc warm`'s AUV step with a cache folder that cannot be made (a file in its place):
    the runs work in the VM and one note names the functions and the folder; none when every
    function was compiled (or loaded)."""
    from empc_cli.core.runner import EXPERIMENTS

    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", blocked / "casadi")
    monkeypatch.setattr(auv_casadi, "_native", {})
    EXPERIMENTS["auv"].warm()
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("empc: note: the AUV's CasADi functions auv_affine_models, ")
    assert f"could not be compiled into {blocked / 'casadi'} (not writable" in line
    assert all(not auv_casadi.is_native(f) for _, f in auv_casadi._native.values())
    monkeypatch.setattr(auv_casadi, "NATIVE_CACHE", tmp_path / "casadi")
    monkeypatch.setattr(auv_casadi, "_native", {})
    EXPERIMENTS["auv"].warm()
    assert capsys.readouterr().err == ""

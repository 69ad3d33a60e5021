"""Run wiring of section 5.3: photobioreactor biomass estimation, EKF vs UKF vs UKF + mu_max.

The "plant" replays a data set (runs/pbr_data.py: the seeded synthetic surrogate, or a
user's CSV): ``measure`` gives the TIC measurement of step k, ``step`` the true state. The
"controller" is the open-loop input profile u_k = [F_in, I_in, pH, PCO2].

Irregular TIC samples (``run.measurement``, section 5.3.2): ``thesis`` (default) is the
thesis's handling: the UKFs (and the particle filters beside them) see a zero-order hold of
the samples, the last sample re-used at every 0.5 h step ("a zero order hold is applied to the
measurements"), while the EKF, as the continuous-discrete EKF of Becerra-Celis et al. [2008],
updates only at the sample instants (NaN between samples). ``zoh``: every filter sees the
hold; ``samples``: every filter updates only at sample instants (beyond the thesis).

Filters work in scaled coordinates z = x / scale (X in 1e9 cell/l, TIC in mmol/l, mu_max in
0.01 1/h); :class:`ScaledFilter` converts x_hat, P and the gain back to model units for the
trace. Transition (5.53a-b): one 0.5 h RK4 step of (5.44) plus additive process noise w,
mu_max a random walk (5.53b) in ``ukf-param``; measurement (5.53c): y = TIC + v.
Positivity of X: after each measurement update the estimate of X is projected onto
X >= X_floor (the model's light-model guard), so a filter never carries a negative biomass.

``pf`` and ``pf-param`` (beyond the thesis; section 5.5 leaves Monte-Carlo filters aside for
their cost): a bootstrap particle filter with the UKFs' x0, P0, Q_w and R_v in the same
scaled coordinates, the transition (5.53a-b) evaluated on all particles at once
(:func:`empc_cli.studies.pbr.model.transition_rows_simd`, as for the UKFs' sigma points).
Its floor acts on the particles, not on the mean: every particle's X is projected onto
X >= X_floor in the prior and after each propagation (each particle is one hypothesis of the
state, and the UKF's projection of x_hat is the same operation on its one point); the
weighted mean is then >= X_floor as well. The wall time of each filter's update + predict is
recorded as ``estimator/step_time_s``.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from empc_cli.core.files import DATA_MAX, read_bytes
from empc_cli.core.loop import StepHook, simulate
from empc_cli.core.trace import Signal, Trace
from empc_cli.errors import EmpcError
from empc_cli.estimation import (
    AugmentedUKF,
    CompiledEkf,
    CompiledUkf,
    ExtendedKalmanFilter,
    ParticleFilter,
)
from empc_cli.estimation.particle import BatchTransitionFn

from . import FILTERS, MODES, case_of, model
from . import data as pbr_data
from .data import PbrData
from .metrics import pbr_metrics

MEASUREMENTS = ("thesis", "zoh", "samples")  # run.measurement, see the module docstring
PARAM_FILTERS = ("ukf-param", "pf-param")  # mu_max appended as a random walk (5.53b)
Inner = CompiledEkf | ExtendedKalmanFilter | CompiledUkf | AugmentedUKF | ParticleFilter
X_UNITS = ["1e9 cell/l", "mol/l"]
FD_STEP = 1e-6  # central-difference step of the EKF's df/dz (finite_difference_jacobian's)


class Replay:
    """The plant of a data set: TIC samples as measurements, the true state if known.

    ``hold = False``: NaN between samples (update only at sample instants); ``True``: the
    thesis's zero-order hold, the last sample re-used at every step.
    """

    def __init__(self, data: PbrData, hold: bool = False) -> None:
        self.data = data
        tic = data.tic
        if hold:
            last = np.maximum.accumulate(np.where(np.isfinite(tic), np.arange(tic.size), -1))
            tic = np.where(last >= 0, tic[np.maximum(last, 0)], np.nan)
        self.tic = tic
        self._tic_rows = tic[:, None]  # y_k as a row view (no new array per step)

    def measure(self, x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        return self._tic_rows[k]

    def step(self, x: np.ndarray, u: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        truth = self.data.x_true
        if truth is None or k + 1 >= truth.shape[0]:
            return np.full(2, np.nan)
        return truth[k + 1]


class InputProfile:
    """Open-loop input u_k of the data set (the 'controller' of the loop)."""

    def __init__(self, u: np.ndarray) -> None:
        self.u = u

    def control(self, x_hat: np.ndarray, k: int) -> tuple[np.ndarray, dict[str, object]]:
        return self.u[k], {}


class ScaledFilter:
    """A filter in coordinates z = x / scale, seen from outside in model units.

    ``step_time_s``: wall time of each update + predict pair (scaling included).
    """

    def __init__(self, inner: Inner, scale: np.ndarray, z_floor: float) -> None:
        self.inner, self.scale, self.z_floor = inner, scale, z_floor
        self._scale_outer = np.outer(scale, scale)
        self._scale_col, self._scale_tic = scale[:, None], scale[1]  # the gain's factors
        self._gain_of: np.ndarray | None = None  # the inner gain that self._gain scales
        self._gain = np.empty(0)
        self.step_time_s: list[float] = []
        self._t_update = 0.0

    @property
    def x_hat(self) -> np.ndarray:
        return self.inner.x_hat * self.scale

    @property
    def P(self) -> np.ndarray:
        return self.inner.P * self._scale_outer

    @property
    def gain(self) -> np.ndarray:
        """The inner gain in model units, computed again only when the inner filter replaced
        its gain (every filter here assigns a new array, none writes into it; between TIC
        samples it keeps its zero gain)."""
        gain = self.inner.gain
        if gain is not self._gain_of:
            self._gain_of, self._gain = gain, gain * self._scale_col / self._scale_tic
        return self._gain

    def update(self, y: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.inner.update(np.asarray(y, dtype=float) / self._scale_tic)
        z = self.inner.x_hat
        z[0] = max(z[0], self.z_floor)  # positivity of X
        self._t_update = time.perf_counter() - t0

    def predict(self, u: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.inner.predict(u)
        self.step_time_s.append(self._t_update + time.perf_counter() - t0)


def make_filter(
    config: dict[str, Any],
    data: PbrData,
    compiled_ekf: bool = True,
    compiled_ukf: bool = True,
) -> ScaledFilter:
    """EKF (5.19-5.26), augmented UKF (5.27-5.43), UKF with mu_max (5.53b, 5.55-5.58), or a
    bootstrap particle filter without / with mu_max (``pf``, ``pf-param``; seeded from
    ``run.seed`` and ``estimator.pf_stream``). The EKF's and the UKFs' update and predict are
    each one compiled call (``model.ekf_update`` / ``ekf_predict``, ``model.ukf_update`` /
    ``ukf_predict``, the latter with the numba ``transition_rows``); ``compiled_ekf=False``
    runs the generic :class:`ExtendedKalmanFilter` on the same model, ``compiled_ukf=False``
    the numpy :class:`AugmentedUKF` with ``f`` (the C kernel where built), their test
    references."""
    est, run = config["estimator"], config["run"]
    mode_cfg = config[run["mode"]]
    p = model.PbrParams.from_config(config["model"])
    dt, substeps = float(run["dt_h"]), int(run["substeps"])
    kind = est["filter"]
    if kind not in FILTERS:
        raise EmpcError(f"unknown filter {kind!r} (choose from {', '.join(FILTERS)})")
    with_mu = kind in PARAM_FILTERS
    n = 3 if with_mu else 2
    scale = np.asarray(est["scale"], dtype=float)[:n]
    mu_model = float(config["model"]["mu_max"])
    s_x, s_tic = (float(s) for s in est["scale"][:2])
    params = model.params_array(p)

    def f(Z: np.ndarray, u: np.ndarray, W: np.ndarray) -> np.ndarray:  # (5.53a-b)
        """Points z as rows (the C kernel, or numba where it was not built), each plus w."""
        return model.transition_rows_simd(Z, W, u, dt, substeps, scale, mu_model, params)

    def h(Z: np.ndarray, V: np.ndarray) -> np.ndarray:  # (5.53c), points as rows
        return Z[..., 1:2] + V

    def transition(z: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f(z, u, 0) and df/dz by central differences, the 2n + 1 points in one call."""
        return model.transition_jacobian(z, u, dt, substeps, scale, mu_model, FD_STEP, params)

    x0 = np.array([mode_cfg["X_hat0"], data.TIC_hat0, mu_model][:n]) / scale
    sd0 = np.array([mode_cfg["sd_X0"], est["sd_TIC0"] * 1e-3, est["sd_mu0"]][:n]) / scale
    qd = np.array([est["q_X"], est["q_TIC"] * 1e-3, est["q_mu"]][:n]) / scale
    P0, Q_w = np.diag(sd0**2), np.diag(qd**2)  # (5.58): P0 block-diagonal
    R_v = np.array([[(float(mode_cfg["tic_sd"]) / s_tic) ** 2]])
    z_floor = float(config["model"]["X_floor"]) / s_x
    # compile or load the kernels outside the timed steps: the EKF's, and (where the C kernel
    # was not built) the numba rows kernel for contiguous rows (particles) and for column
    # slices (the UKF's sigma-point blocks)
    transition(x0, np.zeros(4))
    for rows in (np.zeros((2, n)), np.zeros((2, 2 * n))[:, :n]):
        f(rows, np.zeros(4), rows)
    if kind in ("pf", "pf-param"):
        return ScaledFilter(_particle_filter(config, f, Q_w, R_v, x0, P0, z_floor), scale, z_floor)
    if kind == "ekf" and compiled_ekf:

        def ekf_update(z: np.ndarray, P: np.ndarray, y: np.ndarray) -> Any:  # (5.23)-(5.26)
            return model.ekf_update(z, P, y, R_v)

        def ekf_predict(z: np.ndarray, P: np.ndarray, u: np.ndarray) -> Any:  # (5.20)-(5.22)
            return model.ekf_predict(z, P, u, dt, substeps, scale, mu_model, FD_STEP, params, Q_w)

        ekf_update(x0, P0, np.ones(1))  # compile or load both outside the timed steps
        ekf_predict(x0, P0, np.zeros(4))
        inner: Inner = CompiledEkf(ekf_update, ekf_predict, x0, P0, n_y=1)
    elif kind == "ekf":
        G, C, L = np.eye(n), np.eye(1, n, 1), np.eye(1)  # df/dw, dh/dz, dh/dv: constant
        inner = ExtendedKalmanFilter(
            lambda z, u, w: transition(z, u)[0] + w,
            h,
            lambda z, u, w: transition(z, u)[1],
            lambda z, u, w: G,
            lambda z, v: C,
            lambda z, v: L,
            Q_w,
            R_v,
            x0,
            P0,
            transition=transition,  # f and df/dz from one compiled call per prediction
        )
    elif compiled_ukf:  # L = n + dim w + dim v (5.31), w = [w_xi; w_eta] (5.56)
        weights = (est["ukf_alpha"], est["ukf_beta"], est["ukf_kappa"])
        ukf = CompiledUkf(
            model.ukf_update,
            model.ukf_predict,
            Q_w,
            R_v,
            x0,
            P0,
            *weights,
            predict_args=(dt, substeps, scale, mu_model, params),
        )
        ukf.load(np.zeros(4))  # compile or load both outside the timed steps
        inner = ukf
    else:  # L = n + dim w + dim v (5.31), w = [w_xi; w_eta] (5.56)
        inner = AugmentedUKF(
            f,
            h,
            Q_w,
            R_v,
            x0,
            P0,
            est["ukf_alpha"],
            est["ukf_beta"],
            est["ukf_kappa"],
            vectorised=True,
        )
    return ScaledFilter(inner, scale, z_floor)


def _particle_filter(
    config: dict[str, Any],
    f: BatchTransitionFn,
    Q_w: np.ndarray,
    R_v: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray,
    z_floor: float,
) -> ParticleFilter:
    """Bootstrap PF in the scaled coordinates of :func:`make_filter`, particles as rows,
    with the filters' transition ``f`` (5.53a-b) on all particles at once."""
    est, run = config["estimator"], config["run"]

    def floor(Z: np.ndarray) -> np.ndarray:  # each particle: X >= X_floor (module docstring)
        return _floor_first_column(Z, z_floor)

    def h(Z: np.ndarray, V: np.ndarray) -> np.ndarray:  # (5.53c), V broadcast over rows
        return Z[:, 1:2] + V

    return ParticleFilter(
        f,
        h,
        Q_w,
        R_v,
        x0,
        P0,
        n_particles=int(est["pf_particles"]),
        resample_threshold=float(est["pf_resample_threshold"]),
        # its own stream, as in studies/unobservable/run.py: same seed, same particles
        rng=np.random.default_rng([int(run["seed"]), int(est["pf_stream"])]),
        constrain=floor,
    )


@njit(cache=True)
def _floor_first_column(Z: np.ndarray, z_floor: float) -> np.ndarray:
    """Z[:, 0] = max(Z[:, 0], z_floor) in place, as ``np.maximum`` (a NaN stays NaN), in one
    compiled call (numpy's column slice and maximum cost ~3.5 us a step)."""
    for i in range(Z.shape[0]):
        if Z[i, 0] < z_floor:
            Z[i, 0] = z_floor
    return Z


def load_data(config: dict[str, Any]) -> PbrData:
    """The run's data set: the CSV of ``run.data``, or the surrogate of ``run.seed``."""
    run = config["run"]
    if run["mode"] not in MODES:
        raise EmpcError(f"unknown mode {run['mode']!r} (choose from {', '.join(MODES)})")
    if not run["data"]:
        return pbr_data.surrogate(config, int(run["seed"]))
    if run["mode"] != "continuous":
        raise EmpcError("--data is for the continuous mode")
    return pbr_data.load_csv(Path(run["data"]), config)


def with_data_hash(config: dict[str, Any]) -> dict[str, Any]:
    """The config with ``run.data_sha256`` set from the data file (so the trace names it)."""
    path, claimed = config["run"]["data"], config["run"]["data_sha256"]
    if not path:
        if claimed:
            raise EmpcError(
                f"run.data_sha256 = {claimed[:12]}... names data, but run.data is empty (the run "
                "fills it in from the --data file; leave it empty)"
            )
        return config
    digest = hashlib.sha256(read_bytes(Path(path), "data file", DATA_MAX)).hexdigest()
    if claimed and claimed != digest:
        raise EmpcError(
            f"run.data_sha256 = {claimed[:12]}... is not the SHA-256 of {path} ({digest[:12]}...)"
        )
    return {**config, "run": {**config["run"], "data_sha256": digest}}


def holds_samples(config: dict[str, Any]) -> bool:
    """Whether the filter of ``config`` sees the zero-order hold of the TIC samples."""
    measurement = config["run"]["measurement"]
    if measurement not in MEASUREMENTS:
        raise EmpcError(
            f"unknown run.measurement {measurement!r} (choose from {', '.join(MEASUREMENTS)})"
        )
    if measurement == "thesis":
        return config["estimator"]["filter"] != "ekf"
    return measurement == "zoh"


def run(config: dict[str, Any], hooks: list[StepHook] | None = None) -> Trace:
    """One filter run over the data set; returns the trace (not yet written)."""
    data = load_data(config)
    estimator = make_filter(config, data)
    seed = int(config["run"]["seed"])
    T = data.t.size
    x0 = data.x_true[0] if data.x_true is not None else np.full(2, np.nan)
    plant = Replay(data, hold=holds_samples(config))
    res = simulate(
        plant, InputProfile(data.u), x0, T, np.random.default_rng(seed), estimator, hooks
    )
    names = ["X", "TIC", "mu_max"][: res.x_hat.shape[1]]
    groups: dict[str, dict[str, np.ndarray]] = {
        "estimator": {
            **res.rec.group("estimator"),
            "step_time_s": np.array(estimator.step_time_s),
        },
        "data": {"t_offline": data.t_offline, "X_offline": data.X_offline},
    }
    trace = Trace(
        experiment="pbr",
        case=case_of(config),
        config=config,
        seed=seed,
        t=data.t,
        t_units="h",
        x=Signal(res.x, ["X", "TIC"], X_UNITS) if data.x_true is not None else None,
        u=Signal(res.u, pbr_data.U_NAMES, pbr_data.U_UNITS),
        y=Signal(res.y, ["TIC"], ["mol/l"]),
        x_hat=Signal(res.x_hat, names, [*X_UNITS, "1/h"][: len(names)]),
        groups=groups,
    )
    trace.metrics = {**pbr_metrics(trace), "data_source": data.source}
    return trace


def sweep_label(X_hat0: float, sd_X0: float, seed: int, measurement: str = "thesis") -> str:
    return f"x{X_hat0:g}-sd{sd_X0:g}-{measurement}-seed{seed}"


def pbr_grid(seeds: int | None = None) -> list[dict[str, Any]]:
    """Sensitivity grid of the spec's [sweep] table: measurement handling x X_hat0 x sd(X) in
    P0 x filter x seed (seeds 0..N-1, N = the table's ``seeds`` unless given)."""
    from empc_cli.core.config import load_spec, spec_path

    table = load_spec(spec_path("pbr"))["sweep"]
    return [
        {
            "run.mode": "continuous",
            "run.measurement": m,
            "estimator.filter": f,
            "continuous.X_hat0": float(x),
            "continuous.sd_X0": float(sd),
            "run.seed": s,
            "run.label": sweep_label(float(x), float(sd), s, m),
        }
        for m in table["measurement"]
        for x in table["X_hat0"]
        for sd in table["sd_X0"]
        for f in table["filters"]
        for s in range(seeds or int(table["seeds"]))
    ]

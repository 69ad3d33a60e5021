"""Photobioreactor data sets: the seeded synthetic surrogate and the CSV format (section 5.3).

The laboratory data behind Figs 5.3-5.5 (Becerra-Celis et al. 2008) are not public. A
:class:`PbrData` is either the synthetic surrogate of a seed (truth integrated with the
surrogate plant's mu_max, irregular noisy TIC samples, sparse noisy biomass counts) or a
user's CSV on the same filter grid. CSV columns (header names exact, each once, one row
per event; an empty cell = no sample, inputs hold their last value; any other cell a finite
number, ``nan``/``inf`` text is an error; the last line complete; other columns, e.g. a
text comment, are ignored with a note):

    time_h            time in h, strictly increasing                       (required)
    F_in_l_per_h      medium flow F_in = F_out in l/h                      (required)
    TIC_mol_per_l     measured total inorganic carbon in mol/l             (required)
    X_1e9cell_per_l   offline biomass count in 1e9 cell/l                  (optional)
    pH, PCO2_atm, I_in_uE_m2_s   measured pH, CO2 partial pressure (atm),
                      incident light (uE m^-2 s^-1); default: the spec's   (optional)

Values outside the physical range (negative flow, TIC, count or light, pH outside 0-14,
PCO2 outside 0-1 atm) are errors; far outliers a note with their count. A time axis that
does not start at 0 is shifted to start at 0 (with a note): "after 300 h" is relative to
the start. Rows are mapped to the filter grid t0 + k dt: a TIC sample to the nearest grid step, the
inputs held from their row's time on (zero-order hold). Two TIC samples on one grid step (a
file sampled faster than ``run.dt_h``) are an error, never one of them dropped in silence;
a file whose span needs more than ``schema.STEPS_MAX`` grid steps is refused before the
grid is built.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from empc_cli.core.files import DATA_MAX, atomic_write, read_text
from empc_cli.core.schema import STEPS_MAX
from empc_cli.errors import EmpcError, note

from . import model

if TYPE_CHECKING:  # pandas (~0.3 s to import) only where a CSV is read or written
    import pandas as pd

REQUIRED = ("time_h", "F_in_l_per_h", "TIC_mol_per_l")
INPUT_COLUMNS = ("F_in_l_per_h", "I_in_uE_m2_s", "pH", "PCO2_atm")  # order of u
OPTIONAL = ("X_1e9cell_per_l", "pH", "PCO2_atm", "I_in_uE_m2_s")
U_NAMES = ["F_in", "I_in", "pH", "PCO2"]
U_UNITS = ["l/h", "uE m^-2 s^-1", "-", "atm"]
SURROGATE = "synthetic surrogate"


@dataclass
class PbrData:
    """Inputs and measurements on the filter grid; ``x_true`` only for the surrogate."""

    t: np.ndarray  # (T,) h
    u: np.ndarray  # (T, 4): F_in, I_in, pH, PCO2
    tic: np.ndarray  # (T,) mol/l, NaN where no sample
    t_offline: np.ndarray  # (N,) h, biomass count times
    X_offline: np.ndarray  # (N,) 1e9 cell/l
    TIC_hat0: float  # mol/l, the filters' initial TIC
    source: str  # SURROGATE or the CSV file name
    x_true: np.ndarray | None = None  # (T, 2): X (1e9 cell/l), TIC (mol/l)


def _event_times(rng: np.random.Generator, gaps: list[float], end: float, draw: str) -> np.ndarray:
    """Times 0, g1, g1 + g2, ... < end; gaps ~ U(gaps[0], gaps[1]) or drawn from the list."""
    times, t = [], 0.0
    while t < end:
        times.append(t)
        t += rng.uniform(gaps[0], gaps[1]) if draw == "uniform" else float(rng.choice(gaps))
    return np.array(times)


def input_profile(mode_cfg: dict[str, Any], t: np.ndarray) -> np.ndarray:
    """u = [F_in, I_in, pH, PCO2] per grid step: F in steps at F_switch_h, the rest held."""
    F = np.asarray(mode_cfg["F_levels"], dtype=float)
    switch = np.asarray(mode_cfg["F_switch_h"], dtype=float)
    if F.size != switch.size + 1:
        raise EmpcError(f"F_levels needs one value more than F_switch_h ({F.size}, {switch.size})")
    u = np.empty((t.size, 4))
    u[:, 0] = F[np.searchsorted(switch, t, side="right")]
    u[:, 1:] = (mode_cfg["I_in"], mode_cfg["pH"], mode_cfg["PCO2"])
    return u


# The true states depend on the mode's inputs and the model, not on the seed: the claims'
# seed runs and the sweep rows of one mode share them (~1.2 ms a run to compute again).
# Keyed by the exact inputs (bytes, and each parameter's type with its value).
_TRAJECTORIES: dict[tuple[Any, ...], np.ndarray] = {}
_TRAJECTORIES_MAX = 32


def _true_trajectory(
    x0: np.ndarray, mu_max: float, U: np.ndarray, dt: float, substeps: int, p: model.PbrParams
) -> np.ndarray:
    """``model.trajectory(x0, mu_max, U, dt, substeps, p)``, a fresh copy, computed once."""
    key = (x0.tobytes(), mu_max, U.shape, U.tobytes(), dt, substeps)
    key += tuple((type(v), v) for v in p)
    x = _TRAJECTORIES.get(key)
    if x is None:
        if len(_TRAJECTORIES) >= _TRAJECTORIES_MAX:
            _TRAJECTORIES.clear()
        x = _TRAJECTORIES[key] = model.trajectory(x0, mu_max, U, dt, substeps, p)
    return x.copy()


# The keys of the mode's table that the surrogate reads. Only these reach _surrogate (a key
# read there but not listed here fails at once, never a stale data set): the filters' own
# keys (X_hat0, sd_X0) are not among them, so the rows of the pbr sweep that differ only in
# those, the filter or the measurement handling share one data set per seed, as do the
# claims' seed runs of every filter (~1 ms a run to draw again).
SURROGATE_KEYS = (
    "duration_h", "X0", "TIC0", "mu_max_true", "tic_gap_h", "tic_sd", "count_gaps_h",
    "count_cv", "F_levels", "F_switch_h", "I_in", "pH", "PCO2",
)  # fmt: skip
_DATA: dict[str, PbrData] = {}
_DATA_MAX = 64


def surrogate(config: dict[str, Any], seed: int) -> PbrData:
    """The synthetic data set of ``seed`` for ``run.mode`` (same seed = same data): drawn
    once per process for its exact inputs (the mode's :data:`SURROGATE_KEYS`, the model,
    ``run.dt_h``, ``run.substeps``, the seed), each caller given its own copy."""
    mode_cfg = config[config["run"]["mode"]]
    inputs = {key: mode_cfg[key] for key in SURROGATE_KEYS}
    model_cfg, run = config["model"], config["run"]
    key = repr((int(seed), inputs, sorted(model_cfg.items()), run["dt_h"], run["substeps"]))
    data = _DATA.get(key)
    if data is None:
        if len(_DATA) >= _DATA_MAX:
            _DATA.clear()
        data = _DATA[key] = _surrogate(inputs, model_cfg, run["dt_h"], run["substeps"], seed)
    return _copy(data)


def _copy(data: PbrData) -> PbrData:
    """A data set with its own arrays (a caller may write into its copy)."""
    arrays = ("t", "u", "tic", "t_offline", "X_offline", "x_true")
    return replace(data, **{name: np.copy(getattr(data, name)) for name in arrays})


def _surrogate(
    mode_cfg: dict[str, Any], model_cfg: dict[str, Any], dt_h: Any, substeps: Any, seed: int
) -> PbrData:
    """The surrogate of :func:`surrogate`, drawn from these inputs only."""
    p = model.PbrParams.from_config(model_cfg)
    dt, substeps = float(dt_h), int(substeps)
    T = int(round(float(mode_cfg["duration_h"]) / dt))
    t = np.arange(T) * dt
    u = input_profile(mode_cfg, t)
    x0 = np.array([mode_cfg["X0"], mode_cfg["TIC0"]], dtype=float)
    mu_true = float(mode_cfg["mu_max_true"])
    U = np.ascontiguousarray(u[: T - 1], dtype=float)
    x = _true_trajectory(x0, mu_true, U, dt, substeps, p)  # compiled step along the inputs
    rng = np.random.default_rng(seed)
    gaps = [float(g) for g in mode_cfg["tic_gap_h"]]
    k_tic = np.unique(np.round(_event_times(rng, gaps, t[-1] + dt, "uniform") / dt).astype(int))
    k_tic = k_tic[k_tic < T]
    tic = np.full(T, np.nan)
    tic[k_tic] = x[k_tic, 1] + rng.normal(0.0, float(mode_cfg["tic_sd"]), k_tic.size)
    count_gaps = [float(g) for g in mode_cfg["count_gaps_h"]]
    k_cnt = np.round(_event_times(rng, count_gaps, t[-1] + dt, "choice") / dt).astype(int)
    k_cnt = k_cnt[k_cnt < T]
    counts = x[k_cnt, 0] * (1.0 + float(mode_cfg["count_cv"]) * rng.normal(size=k_cnt.size))
    return PbrData(t, u, tic, t[k_cnt], counts, float(mode_cfg["TIC0"]), SURROGATE, x)


def write_csv(data: PbrData, path: Path) -> Path:
    """The data set in the CSV format of this module (one row per grid step)."""
    import pandas as pd

    frame = pd.DataFrame({"time_h": data.t, **dict(zip(INPUT_COLUMNS, data.u.T, strict=True))})
    frame["TIC_mol_per_l"] = data.tic
    X = np.full(data.t.size, np.nan)
    X[np.searchsorted(data.t, data.t_offline)] = data.X_offline
    frame["X_1e9cell_per_l"] = X
    text = frame[[*REQUIRED, *OPTIONAL]].to_csv(index=False, float_format="%.10g")
    return atomic_write(path, text.encode())


def _check_units(name: str, values: np.ndarray, low: float, high: float, hint: str) -> None:
    finite = values[np.isfinite(values)]
    if finite.size and not low <= float(np.median(finite)) <= high:
        raise EmpcError(
            f"column {name}: median {np.median(finite):.4g} outside [{low:g}, {high:g}]; {hint}"
        )


# column -> (impossible below, impossible above, outlier above): an impossible value is an
# error, an outlier (possible, but far from any culture of section 5.3) a note with its count
LIMITS = {
    "time_h": (-math.inf, math.inf, math.inf),
    "F_in_l_per_h": (0.0, math.inf, 1.0),  # l/h; the thesis's 2.5 l reactor runs at < 0.05
    "TIC_mol_per_l": (0.0, 2.0, 0.1),  # mol/l; bicarbonate saturates near 1.2 mol/l
    "X_1e9cell_per_l": (0.0, 1e4, 1e3),  # 1e9 cell/l; the thesis's cultures are < 10
    "pH": (0.0, 14.0, 14.0),
    "PCO2_atm": (0.0, 1.0, 1.0),  # partial pressure at 1 atm
    "I_in_uE_m2_s": (0.0, 1e4, 2500.0),  # full sunlight is ~2000 uE m^-2 s^-1
}


def _read_cells(path: Path, notes: list[str]) -> pd.DataFrame:
    """The CSV as numbers: an empty cell is NaN (no sample); any other cell must be a finite
    number (``nan``/``inf`` text is an error); no duplicated column; the last line complete."""
    import pandas as pd

    text = read_text(Path(path), "data file", DATA_MAX)
    lines = text.splitlines()
    if not lines:
        raise EmpcError(f"data file {path} is empty")
    header = [h.strip() for h in lines[0].split(",")]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise EmpcError(f"data file {path}: duplicated column(s) {', '.join(dup)}")
    if not text.endswith("\n") or lines[-1].count(",") != len(header) - 1:
        raise EmpcError(
            f"data file {path}: the last line is incomplete (line {len(lines)}: truncated file?)"
        )
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as e:
        raise EmpcError(f"cannot read data file {path}: {e}") from None
    out = pd.DataFrame(index=frame.index)
    known = (*REQUIRED, *OPTIONAL)
    ignored = [str(c) for c in frame.columns if c not in known]
    if ignored:
        notes.append(f"data file {path}: column(s) {', '.join(ignored)} ignored (not empc data)")
    for col in [c for c in frame.columns if c in known]:
        cells = frame[col].str.strip()
        numbers = pd.to_numeric(cells.where(cells != ""), errors="coerce")
        bad = (cells != "") & ~np.isfinite(numbers.to_numpy(float))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise EmpcError(
                f"data file {path}: column {col} row {i + 2}: non-numeric or non-finite entry "
                f"{cells.iloc[i]!r} ({int(bad.sum())} such cells; leave a cell empty for no sample)"
            )
        out[col] = numbers
    return out


def _check_ranges(path: Path, frame: pd.DataFrame, notes: list[str]) -> None:
    for col, (low, high, outlier) in LIMITS.items():
        if col not in frame:
            continue
        values = frame[col].to_numpy(float)
        finite = values[np.isfinite(values)]
        wrong = (finite < low) | (finite > high)
        if wrong.any():
            raise EmpcError(
                f"data file {path}: column {col} has {int(wrong.sum())} impossible values "
                f"(outside [{low:g}, {high:g}], e.g. {finite[wrong][0]:g})"
            )
        far = int((finite > outlier).sum())
        if far:
            notes.append(
                f"data file {path}: column {col} has {far} values above {outlier:g} (outliers?)"
            )


def load_csv(path: Path, config: dict[str, Any]) -> PbrData:
    """A user's data set on the filter grid; a bad file is a one-line :class:`EmpcError`
    (the notes on a file are printed once it has passed every check)."""
    notes: list[str] = []
    frame = _read_cells(path, notes)
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        raise EmpcError(
            f"data file {path}: missing column(s) {', '.join(missing)} "
            f"(needs {', '.join(REQUIRED)}; optional {', '.join(OPTIONAL)})"
        )
    cols = [c for c in (*REQUIRED, *OPTIONAL) if c in frame.columns]
    frame = frame[cols].copy()
    time = frame["time_h"].to_numpy(float)
    if time.size < 2 or not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise EmpcError(f"data file {path}: time_h must be finite and strictly increasing")
    if time[0] != 0.0:
        notes.append(f"data file {path}: time axis shifted by {-time[0]:g} h to start at 0")
        time = time - time[0]
    mode_cfg = config["continuous"]
    defaults = {
        "I_in_uE_m2_s": mode_cfg["I_in"],
        "pH": mode_cfg["pH"],
        "PCO2_atm": mode_cfg["PCO2"],
    }
    for name in INPUT_COLUMNS:  # zero-order hold of each input from its row's time on
        if name not in frame:
            frame[name] = defaults[name]
        frame[name] = frame[name].ffill()
        if frame[name].isna().iloc[0]:
            raise EmpcError(f"data file {path}: column {name} has no value in the first row")
    tic_raw = frame["TIC_mol_per_l"].to_numpy(float)
    _check_units("TIC_mol_per_l", tic_raw, 1e-5, 0.1, "TIC must be in mol/l (mmol/l / 1000)")
    _check_units("F_in_l_per_h", frame["F_in_l_per_h"].to_numpy(float), 0.0, 1.0, "F in l/h")
    _check_units("pH", frame["pH"].to_numpy(float), 0.0, 14.0, "pH is dimensionless")
    _check_units("PCO2_atm", frame["PCO2_atm"].to_numpy(float), 0.0, 1.0, "PCO2 in atm")
    if "X_1e9cell_per_l" in frame:
        _check_units(
            "X_1e9cell_per_l",
            frame["X_1e9cell_per_l"].to_numpy(float),
            1e-3,
            1e3,
            "biomass in 1e9 cell/l (cell/l / 1e9)",
        )
    _check_ranges(path, frame, notes)  # after the unit checks: a unit mistake says so
    if not np.any(np.isfinite(tic_raw)):
        raise EmpcError(f"data file {path}: no TIC sample")
    dt = float(config["run"]["dt_h"])
    steps = (time[-1] - time[0]) / dt + 1
    if steps > STEPS_MAX:
        raise EmpcError(
            f"data file {path}: spans {time[-1] - time[0]:g} h, {steps:.3g} steps of run.dt_h "
            f"= {dt:g} h; the limit is {STEPS_MAX:,} steps"
        )
    T = int(math.floor((time[-1] - time[0]) / dt + 1e-9)) + 1
    t = time[0] + np.arange(T) * dt
    rows = np.searchsorted(time, t + 1e-9, side="right") - 1  # last row at or before t
    u = frame[list(INPUT_COLUMNS)].to_numpy(float)[rows]
    tic = np.full(T, np.nan)
    sampled = np.isfinite(tic_raw)
    k = np.clip(np.round((time[sampled] - time[0]) / dt).astype(int), 0, T - 1)
    shared = np.flatnonzero(np.diff(k) == 0)
    if shared.size:
        rows = np.flatnonzero(sampled)[shared[0] : shared[0] + 2] + 2
        raise EmpcError(
            f"data file {path}: {shared.size} TIC samples share a {dt:g} h filter step with "
            f"another (e.g. rows {rows[0]} and {rows[1]}): the file is sampled faster than "
            "run.dt_h; keep one sample per step or set a smaller run.dt_h"
        )
    tic[k] = tic_raw[sampled]
    if "X_1e9cell_per_l" in frame:
        X = frame["X_1e9cell_per_l"].to_numpy(float)
        counted = np.isfinite(X)
        t_off, X_off = time[counted], X[counted]
    else:
        t_off, X_off = np.empty(0), np.empty(0)
    for text in notes:
        note(text)
    return PbrData(t, u, tic, t_off, X_off, float(tic_raw[sampled][0]), Path(path).name)

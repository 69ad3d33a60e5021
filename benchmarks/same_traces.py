"""Same numbers in two source trees: python benchmarks/same_traces.py --old DIR [options]

Runs the chosen cases on seeds ``0..SEEDS-1`` (and, with ``--sweep``, some rows of a study's
sweep) once in each tree, each tree in its own process (``PYTHONPATH`` = the tree), and
compares every recorded array of every run: the signals (``u``, ``y``, ``x``, ``x_hat``, the
extra root datasets), every group dataset and every metric, bitwise (NaN equal to NaN). Wall
times (``*time_s`` datasets and metrics, a sweep row's ``wall_s``) are measurements, not
results, and are left out. Prints per case: runs bitwise equal / differing, the largest
difference relative to the array's largest magnitude and the first item that differs; exit
code 1 when any run differs.

    python benchmarks/same_traces.py --old /path/to/main --cases unobservable:pf,pbr:continuous-pf
    python benchmarks/same_traces.py --old /path/to/main --cases all --seeds 3
    python benchmarks/same_traces.py --old /path/to/main --cases none --sweep pbr:40
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def _timing(name: str) -> bool:
    return name.endswith("time_s") or name == "wall_s"


def arrays_of(trace: object) -> dict[str, np.ndarray]:
    """Every recorded array of a trace by name, wall times left out."""
    out: dict[str, np.ndarray] = {"t": np.asarray(trace.t)}  # type: ignore[attr-defined]
    signals = {"u": trace.u, "y": trace.y, "x": trace.x, "x_hat": trace.x_hat}  # type: ignore[attr-defined]
    for name, sig in {**signals, **trace.extra}.items():  # type: ignore[attr-defined]
        if sig is not None:
            out[name] = np.asarray(sig.values)
    for group, datasets in trace.groups.items():  # type: ignore[attr-defined]
        for name, data in datasets.items():
            if not _timing(name):
                out[f"{group}/{name}"] = np.asarray(data)
    for name, value in trace.metrics.items():  # type: ignore[attr-defined]
        if not _timing(name):
            out[f"metrics/{name}"] = np.asarray(value)
    return out


def worker(
    cases: list[tuple[str, str]], seeds: int, sweeps: list[tuple[str, int]], out: Path
) -> None:
    """Run the cases x seeds and the sweep rows in this process; save every array (.npz)."""
    import empc_cli.api as api
    from empc_cli.core.runner import resolve_config
    from empc_cli.core.sweep import default_points, metric_row
    from empc_cli.core.threads import one_blas_thread

    arrays: dict[str, np.ndarray] = {}
    for name, case in cases:
        for seed in range(seeds):
            for key, value in arrays_of(api.run(name, case, seed=seed)).items():
                arrays[f"{name}|{case}|{seed}|{key}"] = value
    with one_blas_thread():
        for name, rows in sweeps:
            points = default_points(name)
            for i in range(0, len(points), max(1, len(points) // rows))[:rows]:
                row = metric_row(name, points[i], resolve_config(name, points[i]))
                for key, value in row.items():
                    if not _timing(key):
                        arrays[f"{name}|sweep|{i}|{key}"] = np.asarray(value)
    np.savez(out, __src__=np.array(str(Path(api.__file__).parents[1])), **arrays)


def compare(a: dict, b: dict) -> dict[str, list]:
    """Per case: [runs equal, runs differing, max relative difference, first difference]."""
    rows: dict[str, list] = {}
    runs: dict[tuple[str, str], bool] = {}
    for key in sorted(set(a) | set(b)):
        name, case, seed, item = key.split("|", 3)
        row = rows.setdefault(f"{name} {case}", [0, 0, 0.0, ""])
        x, y = a.get(key), b.get(key)
        same = x is not None and y is not None and x.shape == y.shape and x.dtype == y.dtype
        if same and x.dtype.kind in "fc":
            same = bool(np.array_equal(x, y, equal_nan=True))
            if not same:
                d = np.abs(x - y)
                d = np.where(np.isnan(x) & np.isnan(y), 0.0, d)
                scale = max(float(np.nanmax(np.abs(x))) if x.size else 0.0, 1e-300)
                row[2] = max(row[2], float(np.nanmax(d)) / scale if d.size else np.inf)
        elif same:
            same = bool(np.array_equal(x, y))
        if not same and not row[3]:
            row[3] = f"seed/row {seed}: {item}"
        run = (f"{name} {case}", seed)
        runs[run] = runs.get(run, True) and same
    for (label, _), same in runs.items():
        rows[label][0 if same else 1] += 1
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, required=True, help="the other source tree")
    parser.add_argument("--cases", default="all", help="EXP:CASE,... or 'all' or 'none'")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--sweep", default="", help="EXP:ROWS,... rows spread over its sweep")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cases == "all":
        from empc_cli.core.runner import EXPERIMENTS

        cases = [(n, c) for n in EXPERIMENTS for c in EXPERIMENTS[n].cases]
    elif args.cases == "none":
        cases = []
    else:
        cases = [tuple(item.split(":", 1)) for item in args.cases.split(",")]  # type: ignore[misc]
    sweeps = [(s.split(":")[0], int(s.split(":")[1])) for s in args.sweep.split(",") if s]
    if args.worker is not None:
        worker(cases, args.seeds, sweeps, args.worker)
        return
    new = Path(__file__).resolve().parents[1]
    saved = {}
    with tempfile.TemporaryDirectory() as folder:
        for tag, root in (("old", args.old.resolve()), ("new", new)):
            out = Path(folder) / f"{tag}.npz"
            cmd = [sys.executable, str(Path(__file__).resolve()), "--old", str(args.old)]
            cmd += ["--cases", args.cases, "--seeds", str(args.seeds), "--sweep", args.sweep]
            env = {**os.environ, "PYTHONPATH": str(root)}
            subprocess.run([*cmd, "--worker", str(out)], cwd=folder, env=env, check=True)
            with np.load(out) as data:
                saved[tag] = {k: data[k] for k in data.files if k != "__src__"}
                if Path(str(data["__src__"])) != root:
                    raise SystemExit(f"{tag}: imported empc from elsewhere than {root}")
    rows = compare(saved["old"], saved["new"])
    print(f"{'case':42s} {'equal':>6s} {'differ':>6s} {'max rel diff':>12s}  first difference")
    for label, (equal, differ, rel, first) in rows.items():
        print(f"{label:42s} {equal:6d} {differ:6d} {rel:12.3g}  {first}")
    sys.exit(1 if any(r[1] for r in rows.values()) else 0)


if __name__ == "__main__":
    main()

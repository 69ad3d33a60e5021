"""Trace writes with and without a per-file fsync: python benchmarks/bench_trace_write.py
[TRACES] [ROUNDS]

Reads the traces under TRACES (default build/bench-build/traces, e.g. after
benchmarks/bench_build.py), then writes each again into a scratch folder, alternating
``write_trace(..., sync=True)`` (temporary file, fsync, rename, fsync of the folder: what
every trace of the engine paid before) and ``sync=False`` (what the engine's traces do now:
the checksum detects a torn one, Engine.run syncs once per batch), and times the skip check
(``stored_config_sha256``: checksum, then the HDF5 attributes) against opening the HDF5
attributes alone. Prints medians, means and the 90th percentile per trace, and the
``os.sync`` that ends a batch.
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import time
from pathlib import Path

import h5py

from empc_cli.core.trace import checksum_ok, read_trace, stored_config_sha256, write_trace


def summary(name: str, seconds: list[float]) -> str:
    ms = sorted(1e3 * s for s in seconds)
    p90 = ms[int(0.9 * (len(ms) - 1))]
    return (
        f"{name}: median {statistics.median(ms):.2f} ms, mean {statistics.fmean(ms):.2f} ms, "
        f"p90 {p90:.2f} ms ({len(ms)} writes)"
    )


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build/bench-build/traces")
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    traces = [read_trace(p) for p in sorted(folder.rglob("*.h5"))[:200]]
    if not traces:
        raise SystemExit(f"no traces under {folder}")
    scratch = Path("build/bench-trace-write")
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir(parents=True)
    times: dict[str, list[float]] = {"fsync": [], "no fsync": [], "check": [], "h5 only": []}
    for r in range(rounds):
        for i, trace in enumerate(traces):
            order = (True, False) if (i + r) % 2 == 0 else (False, True)
            for sync in order:
                path = scratch / f"{i}-{sync}.h5"
                start = time.perf_counter()
                write_trace(path, trace, sync=sync)
                times["fsync" if sync else "no fsync"].append(time.perf_counter() - start)
            start = time.perf_counter()
            assert stored_config_sha256(path) == trace.config_sha256 and checksum_ok(path)
            times["check"].append((time.perf_counter() - start) / 2)  # ~ two reads of the file
            start = time.perf_counter()
            with h5py.File(path, "r") as h5:
                h5.attrs["config_sha256"]
            times["h5 only"].append(time.perf_counter() - start)
    size = statistics.median(p.stat().st_size for p in scratch.glob("*.h5")) / 1e3
    print(f"{len(traces)} traces (median {size:.0f} kB) x {rounds} rounds, interleaved")
    print(summary("write_trace sync=True (fsync, rename, fsync folder)", times["fsync"]))
    print(summary("write_trace sync=False (rename only)", times["no fsync"]))
    print(summary("skip check with checksum (per call)", times["check"]))
    print(summary("HDF5 attributes only (the old skip check)", times["h5 only"]))
    start = time.perf_counter()
    os.sync()
    print(f"os.sync at the end of a batch: {1e3 * (time.perf_counter() - start):.1f} ms")
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()

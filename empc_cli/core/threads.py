"""One BLAS (and OpenMP) thread while empc computes, restored afterwards.

Every matrix here is small, and OpenBLAS's threads make each small call far slower on a busy
machine (scipy's L-BFGS-B of the section 5.4 NMPC: 51 ms per iteration with 2 threads, 1.1 ms
with 1; docs/performance.md). The limit is set at run time with threadpoolctl around empc's
own work (an :class:`~empc_cli.core.engine.Engine`, an API run), never through environment
variables at import: a caller's process keeps its thread settings. The ``empc`` command's
own process sets the variables before numpy loads (``empc_cli/__main__.py``), and the local
Dask cluster's processes start with them set (``core/local_cluster.py``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit the BLAS and OpenMP libraries to one thread; restore them on exit.

    A limit reaches only the libraries loaded when it is set, so numpy's and scipy's BLAS
    (two libraries: each wheel bundles its own OpenBLAS) are loaded first; every run needs
    both anyway (scipy: L-BFGS-B, Riccati equations, sparse QP data)."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield

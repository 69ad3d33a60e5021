"""empc: reproduce Marafioti (NTNU 2010), Enhanced Model Predictive Control.

The Python interface (:mod:`empc_cli.api`) is re-exported here: ``empc_cli.run``,
``empc_cli.load``, ``empc_cli.resolved_config``, ``empc_cli.check``, ``empc_cli.sweep``
and ``empc_cli.diff``. It is imported on first use, so the command line does not pay for it.
"""

import os
from importlib.metadata import PackageNotFoundError, version
from typing import Any

# One BLAS thread unless the caller chose: every matrix here is small, and OpenBLAS's two
# threads make each small call far slower on a busy machine (scipy's L-BFGS-B of the section
# 5.4 NMPC: 51 ms per iteration with 2 threads, 1.1 ms with 1; docs/performance.md). Set
# before numpy loads; Dask workers get the same from distributed.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

try:
    __version__ = version("empc")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+src"

API = ("check", "diff", "load", "resolved_config", "run", "sweep")
__all__ = ["__version__", *API]


def __getattr__(name: str) -> Any:
    if name in API:
        from empc_cli import api

        return getattr(api, name)
    raise AttributeError(f"module 'empc_cli' has no attribute {name!r}")

"""empc: reproduce Marafioti (NTNU 2010), Enhanced Model Predictive Control."""

import os
from importlib.metadata import PackageNotFoundError, version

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

"""The package list of pyproject.toml plus the specs: experiments/ ships inside the wheel as
the data-only package ``empc_cli.specs`` (read with importlib.resources when no checkout is
around); the checkout's experiments/ stays the file a user edits. The committed robustness
studies (results/robustness/*.csv, *.json, 1.4 MB) ship as ``empc_cli.shipped.robustness``:
an installed empc's FINDINGs carry their robustness label (core/robustness.py, recorded).

Two optional C extensions (docs/performance.md, docs/dependencies.md), ``optional=True``:
without a C compiler (or libmvec) the build warns and goes on, and the callers fall back
(same results to rounding):

- ``empc_cli.studies.pbr._rk4_simd``: the photobioreactor's RK4 map for the particle filters,
  vectorised with glibc's libmvec; fallback: ``studies/pbr/model.py``'s numba kernel.
- ``empc_cli.control._condense``: the condensed QP of affine models with one input by the
  backward recursion (the AUV's C3-C7); fallback: the all-CasADi condensed QP of
  ``studies/auv/model_casadi.py``. Also cond(H) of a stack of symmetric matrices (the two
  extreme eigenvalues only); fallback: numpy's batched ``eigvalsh``. And the box-QP solve of
  ``control.qp.DaqpBoxQP`` by DAQP's own C functions (found in the installed daqp extension
  at run time: nothing to link); fallback: its Python path around ``daqp.solve``.
"""

from setuptools import Extension, find_packages, setup

rk4_simd = Extension(
    "empc_cli.studies.pbr._rk4_simd",
    sources=["empc_cli/studies/pbr/_rk4_simd.c"],
    # vectorise the '#pragma omp simd' loops (libmvec's exp and log) without reassociating:
    # no -ffast-math and no fused multiply-add, so each operation rounds as in the reference
    extra_compile_args=["-O3", "-fno-math-errno", "-ffp-contract=off", "-fopenmp-simd"],
    libraries=["mvec", "m"],
    optional=True,
)

condense = Extension(
    "empc_cli.control._condense",
    sources=["empc_cli/control/_condense.c"],
    # no reassociation and no fused multiply-add: each sum rounds in the order written
    extra_compile_args=["-O3", "-fno-math-errno", "-ffp-contract=off"],
    optional=True,
)

setup(
    packages=[*find_packages(include=["empc_cli*"]), "empc_cli.specs", "empc_cli.shipped.robustness"],
    package_dir={"empc_cli.specs": "experiments", "empc_cli.shipped.robustness": "results/robustness"},
    package_data={"empc_cli.specs": ["*.toml"], "empc_cli.shipped.robustness": ["*.csv", "*.json"]},
    ext_modules=[rk4_simd, condense],
)

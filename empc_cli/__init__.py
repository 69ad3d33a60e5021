"""empc: reproduce Marafioti (NTNU 2010), Enhanced Model Predictive Control.

The Python interface (:mod:`empc_cli.api`) is re-exported here: ``empc_cli.run``,
``empc_cli.load``, ``empc_cli.resolved_config``, ``empc_cli.check``, ``empc_cli.sweep``
and ``empc_cli.diff``. It is imported on first use, so the command line does not pay for it.
"""

from typing import Any

# Importing empc_cli changes nothing of the caller's process: no environment variable, no
# matplotlib backend, no thread setting (empc limits BLAS threads only around its own work,
# core/threads.py).


def _version() -> str:
    """The installed package's version, looked up on first use (importlib.metadata takes
    ~0.1 s to import: a Ctrl-C in that window would escape the command's handler)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("empc")
    except PackageNotFoundError:  # running from a source tree without install
        return "0.0.0+src"


API = ("check", "diff", "load", "resolved_config", "run", "sweep")
__all__ = ["__version__", *API]


def __getattr__(name: str) -> Any:
    if name == "__version__":
        globals()["__version__"] = value = _version()
        return value
    if name in API:
        from empc_cli import api

        return getattr(api, name)
    raise AttributeError(f"module 'empc_cli' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names (the API functions are imported on first use, yet listed)."""
    return sorted(__all__)

"""empc: reproduce Marafioti (NTNU 2010), Enhanced Model Predictive Control."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("empc")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+src"

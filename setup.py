"""The package list of pyproject.toml plus the specs: experiments/ ships inside the wheel as
the data-only package ``empc_cli.specs`` (read with importlib.resources when no checkout is
around); the checkout's experiments/ stays the file a user edits."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["empc_cli*"]), "empc_cli.specs"],
    package_dir={"empc_cli.specs": "experiments"},
    package_data={"empc_cli.specs": ["*.toml"]},
)

"""caldoe: experiment design for robot-calibration metrology.

The installed package is this one namespace: ``caldoe.optim`` (the numerical core),
``caldoe.schemas`` (the wire contracts), ``caldoe.service`` (the REST service, job store,
batch runner and command line) and ``caldoe.client`` (the Python client).  In the
repository they are the top-level folders ``optim/``, ``schemas/``, ``service/`` and
``client/`` (``pyproject.toml`` maps them here).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("caldoe")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]

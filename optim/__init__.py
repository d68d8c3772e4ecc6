"""caldoe's numerical core: propagation, studies, design.  Knows nothing of HTTP or pydantic."""

from __future__ import annotations

from caldoe.optim.errors import CaldoeError, InvalidInput, SolverError

__all__ = ["CaldoeError", "InvalidInput", "SolverError"]

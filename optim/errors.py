"""Errors raised by the numerical core.

::

    CaldoeError
     +-- InvalidInput(CaldoeError, ValueError)   a field breaks a rule; names both
     +-- SolverError(CaldoeError)                 a numerical solver failed unexpectedly
     +-- TimeLimitReached(CaldoeError)            the request's time budget ran out

An infeasible lab or a design that does not converge is *not* an error: it is an answer
with a status (see :mod:`optim.design.status`).  Foreign exceptions (CasADi's
``RuntimeError``, qhull's ``QhullError``, numpy's ``LinAlgError``) are translated at the
boundary of the module that calls them, always ``raise ... from exc``.
"""

from __future__ import annotations

from typing import Any


class CaldoeError(Exception):
    """Root of every error the core raises on purpose."""


class InvalidInput(CaldoeError, ValueError):
    """A request field breaks a rule of the model.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"setup.r1"``.
    rule : str
        The rule it breaks, in words, e.g. ``"r1 must be smaller than R"``.
    """

    def __init__(self, field: str, rule: str) -> None:
        super().__init__(f"{field}: {rule}")
        self.field = field
        self.rule = rule


class SolverError(CaldoeError):
    """A numerical routine failed in a way that is not an answer (a bug or a broken install)."""

    def __init__(self, message: str, *, status: str = "error", stats: dict[str, Any] | None = None):
        super().__init__(message)
        self.status = status
        self.stats = stats or {}


class TimeLimitReached(CaldoeError):
    """The request's time budget (:mod:`optim.budget`) ran out in ``where``; ``field`` names
    the request field that set the work's size, where one did.

    Raised by work that has no partial answer to give; work that has one stops early and
    says so in its answer instead.
    """

    def __init__(self, where: str, field: str = "") -> None:
        super().__init__(f"the time limit was reached in {where}")
        self.where = where
        self.field = field  # the request field whose size the work followed, if one did

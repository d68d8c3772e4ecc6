"""What a request or a command can run into before any work starts (light to import).

The command line catches these without loading the engine, so ``caldoe --help`` and an
argument error stay cheap; :mod:`service.actions` and :mod:`service.jobs.executors` re-export
them under their old names.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from caldoe.optim.errors import InvalidInput


#: What to do about a request stopped at its time limit (batch items have the same limit
#: as a synchronous request on a server, so a batch job is no way round it).
LONGER = (
    "make it smaller (fewer points, starts, samples or targets), or give it a longer limit "
    "(CALDOE_REQUEST_TIME_LIMIT_S on a server, --time-limit for caldoe batch)"
)


class RequestError(ValueError):
    """A request was refused; ``errors`` lists ``{"loc": [...], "msg": ...}`` per field."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        self.errors = errors
        super().__init__("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errors))

    @classmethod
    def from_invalid(cls, exc: InvalidInput, prefix: tuple[str, ...] = ()) -> RequestError:
        return cls(
            [{"loc": [*prefix, *exc.field.split(".")], "msg": exc.rule, "type": "invalid_input"}]
        )


class ExtraMissing(RuntimeError):
    """An optional part was asked for whose extra is not installed; the message says the
    one command that installs it, into this interpreter's environment."""


def require_dask() -> None:
    """``ExtraMissing`` unless the Dask extra (the ``distributed`` package) is installed."""
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        raise ExtraMissing(
            "Dask needs the dask extra, which is not installed: "
            f"{sys.executable} -m pip install 'caldoe[dask]'"
        ) from exc

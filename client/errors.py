"""Errors raised by the client.

::

    ClientError
     +-- TransportError              the server could not be reached (after retries)
     +-- APIError(status_code, detail)
          +-- InvalidRequest (422)   .errors: [{"loc": [...], "msg": ..., "type": ...}]
          +-- Unauthorized (401)
          +-- NotFound (404)
          +-- PayloadTooLarge (413)
          +-- RateLimited (429)
          +-- ServerError (5xx)

``httpx``'s exceptions are translated in one place (:mod:`client._base`), always
``raise ... from exc``.
"""

from __future__ import annotations

from typing import Any


class ClientError(Exception):
    """Root of the client's errors."""


class TransportError(ClientError):
    """The request did not reach the server or got no answer."""


class APIError(ClientError):
    """The server answered with an error status."""

    def __init__(self, status_code: int, detail: Any) -> None:
        self.status_code = status_code
        self.detail = detail
        super().__init__(f"HTTP {status_code}: {self._describe(detail)}")

    @staticmethod
    def _describe(detail: Any) -> str:
        if isinstance(detail, list):
            return "; ".join(
                f"{'.'.join(str(x) for x in e.get('loc', []))}: {e.get('msg')}"
                if isinstance(e, dict)
                else str(e)
                for e in detail
            )
        return str(detail)


class InvalidRequest(APIError):
    """422: the request was refused; ``errors`` names each field and rule."""

    @property
    def errors(self) -> list[dict[str, Any]]:
        return self.detail if isinstance(self.detail, list) else []


class Unauthorized(APIError):
    """401: a valid API key is needed."""


class NotFound(APIError):
    """404: no such route, study or job (another key's jobs are not found either)."""


class PayloadTooLarge(APIError):
    """413: the body or the batch is over the server's limit."""


class RateLimited(APIError):
    """429: too many concurrent optimize requests."""


class ServerError(APIError):
    """5xx."""


_BY_STATUS: dict[int, type[APIError]] = {
    401: Unauthorized,
    404: NotFound,
    413: PayloadTooLarge,
    422: InvalidRequest,
    429: RateLimited,
}


def error_for(status_code: int, detail: Any) -> APIError:
    cls = _BY_STATUS.get(status_code, ServerError if status_code >= 500 else APIError)
    return cls(status_code, detail)

"""Python client of the caldoe REST API (httpx; typed with :mod:`schemas`)."""

from __future__ import annotations

from client.aio import AsyncClient, AsyncJob
from client.errors import (
    APIError,
    ClientError,
    InvalidRequest,
    NotFound,
    PayloadTooLarge,
    RateLimited,
    ServerError,
    TransportError,
    Unauthorized,
)
from client.sync import Client, Job

__all__ = [
    "APIError",
    "AsyncClient",
    "AsyncJob",
    "Client",
    "ClientError",
    "InvalidRequest",
    "Job",
    "NotFound",
    "PayloadTooLarge",
    "RateLimited",
    "ServerError",
    "TransportError",
    "Unauthorized",
]

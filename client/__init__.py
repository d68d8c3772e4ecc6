"""Python client of the caldoe REST API (httpx; typed with :mod:`schemas`)."""

from __future__ import annotations

from caldoe.client.aio import AsyncClient, AsyncJob
from caldoe.client.errors import (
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
from caldoe.client.sync import Client, Job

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

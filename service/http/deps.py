"""FastAPI dependencies: settings, the store, the caller's identity."""

from __future__ import annotations

import hashlib
import hmac
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request, status

from caldoe.service.config import Settings
from caldoe.service.jobs.store import JobStore


def get_settings(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


def get_store(request: Request) -> JobStore:
    return request.app.state.store  # type: ignore[no-any-return]


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]

LOCAL_OWNER = "local"


def owner_of(key: str) -> str:
    """A stable, non-reversible owner id for an API key."""
    return hashlib.sha256(key.encode()).hexdigest()[:24]


def authenticate(settings: Settings, x_api_key: str | None, authorization: str | None) -> str:
    """Who is calling, from the key headers: the owner of the jobs they submit."""
    if not settings.auth_enabled:
        return LOCAL_OWNER
    key = (x_api_key or "").strip()  # an empty X-API-Key does not hide a Bearer token
    if not key and authorization and authorization.lower().startswith("bearer "):
        key = authorization[7:].strip()
    # bytes, not str: compare_digest refuses non-ASCII strings (a header is any latin-1)
    given = key.encode("utf-8", "surrogateescape")
    if key and any(hmac.compare_digest(given, k.encode()) for k in settings.api_keys):
        return owner_of(key)
    raise HTTPException(
        status_code=status.HTTP_401_UNAUTHORIZED,
        detail="a valid API key is required (X-API-Key header or 'Authorization: Bearer')",
        headers={"WWW-Authenticate": "Bearer"},
    )


def get_owner(
    settings: SettingsDep,
    x_api_key: Annotated[
        str | None, Header(description="API key (when keys are configured)")
    ] = None,
    authorization: Annotated[str | None, Header(description="'Bearer <API key>'")] = None,
) -> str:
    """The caller's owner id (a FastAPI dependency)."""
    return authenticate(settings, x_api_key, authorization)


OwnerDep = Annotated[str, Depends(get_owner)]

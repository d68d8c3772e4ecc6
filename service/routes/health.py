from __future__ import annotations

from functools import cache
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request

from schemas.responses import Health

router = APIRouter(prefix="/v1", tags=["health"])


@cache
def _version() -> str:
    try:
        return version("caldoe")
    except PackageNotFoundError:  # pragma: no cover - running from a plain checkout
        return "unknown"


@router.get(
    "/health",
    summary="Liveness and configuration summary (no key needed)",
    name="health",
    response_model=Health,
)
async def health(request: Request) -> Health:
    settings = request.app.state.settings
    dispatcher = request.app.state.dispatcher
    return Health(
        status="ok",
        version=_version(),
        auth=settings.auth_enabled,
        executor="dask" if settings.dask_scheduler else "local",
        dispatching=bool(dispatcher is not None and dispatcher.active),
    )

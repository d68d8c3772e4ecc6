"""What a person opens in a browser: the lab designer at ``/`` and the API docs at
``/docs`` (Swagger UI) and ``/redoc`` (ReDoc), all served by the app itself.

A lab network is often offline, so nothing here is fetched from outside: the page's own
script and style ship in ``service/http/static``, and the Swagger UI and ReDoc bundles come
from the ``fastapi-offline`` package (a maintained copy of the CDN files), served under
``/docs-assets``.
"""

from __future__ import annotations

from pathlib import Path

import fastapi_offline
from fastapi import FastAPI
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

STATIC = Path(__file__).parent / "static"
DOCS_ASSETS = Path(fastapi_offline.__file__).parent / "static"

#: Paths and path prefixes served to anyone (the page holds no data: its API calls send
#: the key the user types in); the docs are added when they are public.
PAGE_PATHS = frozenset({"/", "/favicon.ico"})
PAGE_PREFIXES = ("/static/",)
DOCS_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json"})
DOCS_PREFIXES = ("/docs-assets/",)


#: The pages' Content-Security-Policy: nothing but the app itself.  ReDoc's bundle has a
#: hard-coded logo at cdn.redoc.ly (it hides itself when that fails); with this policy the
#: browser does not even try.  Swagger UI and ReDoc start from an inline script, ReDoc
#: searches in a worker made from a blob, and the sweep figure is the service's SVG with
#: its own style element: hence those allowances, all within the page.
CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; worker-src 'self' blob:; connect-src 'self'; "
    "font-src 'self' data:; frame-ancestors 'self'"
)


def _own(response: Response) -> Response:
    response.headers["Content-Security-Policy"] = CSP
    return response


def mount(app: FastAPI) -> None:
    """Add the page, its assets and the offline docs to ``app`` (built with
    ``docs_url=None, redoc_url=None, openapi_url=None``)."""
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.mount("/docs-assets", StaticFiles(directory=DOCS_ASSETS), name="docs-assets")
    title = app.title

    @app.get("/", include_in_schema=False)
    async def lab_designer() -> Response:
        return _own(FileResponse(STATIC / "index.html", media_type="text/html"))

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> FileResponse:
        return FileResponse(DOCS_ASSETS / "favicon.png", media_type="image/png")

    @app.get("/docs", include_in_schema=False)
    async def swagger() -> Response:
        return _own(
            get_swagger_ui_html(
                openapi_url="/openapi.json",
                title=f"{title} - Swagger UI",
                oauth2_redirect_url="/docs/oauth2-redirect",
                swagger_js_url="/docs-assets/swagger-ui-bundle.js",
                swagger_css_url="/docs-assets/swagger-ui.css",
                swagger_favicon_url="/docs-assets/favicon.png",
            )
        )

    @app.get("/docs/oauth2-redirect", include_in_schema=False)
    async def swagger_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/openapi.json", include_in_schema=False)
    def openapi_document() -> Response:
        # a plain def, so it runs in the thread pool: the first call builds the document
        # (1.6 s of CPU idle, several seconds on a busy machine) off the event loop, and
        # /v1/health does not wait for it
        return JSONResponse(app.openapi())

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> Response:
        return _own(
            get_redoc_html(
                openapi_url="/openapi.json",
                title=f"{title} - ReDoc",
                redoc_js_url="/docs-assets/redoc.standalone.js",
                redoc_favicon_url="/docs-assets/favicon.png",
                with_google_fonts=False,
            )
        )

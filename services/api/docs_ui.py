"""The api's interactive docs, Swagger UI at ``/docs`` and ReDoc at ``/redoc``, served from
files installed with railstep (the ``fastapi-offline`` package's copies), so they work on a
machine with no internet: FastAPI's defaults load both from a CDN and show a blank page
offline."""

from __future__ import annotations

from importlib import resources

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

DOCS_URL = "/docs"
REDOC_URL = "/redoc"
STATIC_URL = "/docs-static"
_STATIC_DIR = resources.files("fastapi_offline") / "static"


def install_offline_docs(app: FastAPI) -> None:
    """Serve Swagger UI and ReDoc for ``app`` (created with ``docs_url=None`` and
    ``redoc_url=None``) from local files under STATIC_URL."""
    app.mount(STATIC_URL, StaticFiles(directory=str(_STATIC_DIR)), name="docs-static")
    openapi_url = app.openapi_url or "/openapi.json"

    @app.get(DOCS_URL, include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{app.title} - Swagger UI",
            swagger_js_url=f"{STATIC_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{STATIC_URL}/swagger-ui.css",
            swagger_favicon_url=f"{STATIC_URL}/favicon.png",
        )

    @app.get(REDOC_URL, include_in_schema=False)
    def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url=openapi_url,
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{STATIC_URL}/redoc.standalone.js",
            redoc_favicon_url=f"{STATIC_URL}/favicon.png",
            with_google_fonts=False,
        )

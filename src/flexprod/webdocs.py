"""Swagger UI for a service's OpenAPI description, from assets shipped with the package.

FastAPI's default ``/docs`` page loads Swagger UI from a CDN and stays blank offline; every
flexprod service serves it from the ``swagger-ui-bundle`` package instead.
"""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from swagger_ui_bundle import swagger_ui_path

__all__ = ["create_app_with_offline_docs", "install_offline_docs"]

ASSETS = "/docs/assets"


def install_offline_docs(app: FastAPI) -> None:
    """Serve ``/docs`` (the app must be made with ``docs_url=None``) and its assets."""
    app.mount(ASSETS, StaticFiles(directory=swagger_ui_path), name="swagger-ui")

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json", title=f"{app.title} · API",
            swagger_js_url=f"{ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{ASSETS}/favicon-32x32.png")


def create_app_with_offline_docs(**kwargs: object) -> FastAPI:
    """A FastAPI app whose ``/docs`` works offline (no ReDoc: it too needs a CDN)."""
    app = FastAPI(docs_url=None, redoc_url=None, **kwargs)  # type: ignore[arg-type]
    install_offline_docs(app)
    return app

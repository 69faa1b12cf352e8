"""The operator console: server-rendered pages (Jinja2) made live with htmx and the MES's
event stream, served by the MES at ``/console/`` with every asset from this package.

Pages: plant (the floor from the twin, each module's state and workpieces, live), orders,
an order (its understanding, skill chain, calls, event log, Gantt chart, workpieces), new
order (words or a form from the order's JSON Schema; it is planned and shown before it runs,
then approved or discarded), disturbances (inject, clear) and the twin. The pages read the
MES as any client does; their buttons call the MES API (same origin, the session cookie and
the console header of :mod:`flexprod.security.guard`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jinja2
from fastapi import APIRouter, Body, FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

from flexprod.console import views
from flexprod.errors import FlexprodError
from flexprod.mes.executor import Mes
from flexprod.mes.plant_routes import plant_view
from flexprod.model.order import order_schema
from flexprod.security.guard import SESSION_COOKIE, AccessConfig, principal_of
from flexprod.security.tokens import Role

__all__ = ["install_console"]

_HERE = Path(__file__).parent
_ENV = jinja2.Environment(loader=jinja2.FileSystemLoader(_HERE / "templates"),
                          autoescape=jinja2.select_autoescape(["html"]),
                          undefined=jinja2.StrictUndefined)
_ENV.filters["tojson_pretty"] = lambda v: json.dumps(v, indent=2, ensure_ascii=False)
_ENV.globals["STATE_CLASS"] = views.STATE_CLASS
_LISTED = 100  # the newest orders on the orders page
_TOKEN_BODY = Body(embed=True, min_length=1, max_length=500, description="a bearer token")


def install_console(app: FastAPI, mes: Mes, access: AccessConfig | None) -> None:
    """Mount the console's pages at ``/console`` and its assets at ``/console/static``."""
    app.mount("/console/static", StaticFiles(directory=_HERE / "static"), name="console-static")
    app.include_router(_router(mes, access))


def _page(request: Request, template: str, **context: Any) -> HTMLResponse:
    who = principal_of(request)
    role = who.role if who is not None else Role.VIEWER
    html = _ENV.get_template(template).render(
        who=str(who) if who is not None else "", can_operate=role.includes(Role.OPERATOR),
        can_admin=role.includes(Role.ADMIN), path=request.url.path, **context)
    return HTMLResponse(html, headers={"Cache-Control": "no-store"})


def _router(mes: Mes, access: AccessConfig | None) -> APIRouter:
    router = APIRouter(prefix="/console", include_in_schema=False)

    @router.get("/")
    async def home() -> RedirectResponse:
        return RedirectResponse("/console/plant", status_code=303)

    @router.get("/login")
    async def login(request: Request) -> HTMLResponse:
        return _page(request, "login.html")

    @router.post("/session")
    async def session(token: str = _TOKEN_BODY) -> JSONResponse:
        """Exchange a token for the session cookie (the token is checked here, not stored)."""
        who = access.tokens.principal(token) if access and access.tokens else None
        if access is not None and access.tokens is not None and who is None:
            return JSONResponse({"error": {"type": "unauthorized",
                                           "message": "this token is not valid here"}},
                                status_code=401)
        out = JSONResponse({"signed_in": str(who) if who else "anonymous (admin)"})
        out.set_cookie(SESSION_COOKIE, token, httponly=True, samesite="strict", path="/")
        return out

    @router.delete("/session")
    async def sign_out() -> JSONResponse:
        out = JSONResponse({"signed_in": None})
        out.delete_cookie(SESSION_COOKIE, path="/")
        return out

    @router.get("/plant")
    async def plant(request: Request) -> HTMLResponse:
        return _page(request, "plant.html", plant_name=mes.twin.description.name)

    @router.get("/fragments/plant")
    async def plant_fragment(request: Request) -> HTMLResponse:
        try:
            floor = views.floor_plan(await plant_view(mes))
        except FlexprodError as exc:
            return _page(request, "fragments/problem.html", problem=str(exc))
        return _page(request, "fragments/plant.html", floor=floor)

    @router.get("/orders")
    async def orders(request: Request) -> HTMLResponse:
        return _page(request, "orders.html")

    @router.get("/fragments/orders")
    async def orders_fragment(request: Request) -> HTMLResponse:
        rows = []
        for row in mes.store.orders(None, jobs=False)[::-1][:_LISTED]:
            steps = mes.store.steps(row["id"]) + [
                s for job in mes.store.jobs(row["id"]) for s in mes.store.steps(job["id"])]
            done, total = views.progress({"steps": steps})
            rows.append(row | {"done": done, "total": total})
        return _page(request, "fragments/orders.html", orders=rows)

    @router.get("/orders/{order_id}")
    async def order(request: Request, order_id: int) -> HTMLResponse:
        mes.store.order(order_id)  # 404 for an unknown order
        return _page(request, "order.html", order_id=order_id)

    @router.get("/fragments/orders/{order_id}")
    async def order_fragment(request: Request, order_id: int) -> HTMLResponse:
        return _page(request, "fragments/order.html", **views.order_page(mes.detail(order_id)))

    @router.get("/new")
    async def new(request: Request) -> HTMLResponse:
        fields = views.schema_fields(order_schema(mes.twin.description))
        return _page(request, "new.html", fields=fields)

    @router.get("/faults")
    async def faults(request: Request) -> HTMLResponse:
        modules = [{"id": m.id, "functionalities": [f.name for f in m.functionalities]}
                   for m in mes.twin.description.modules]
        return _page(request, "faults.html", modules=modules,
                     has_faults=mes.twin.faults_url is not None)

    @router.get("/twin")
    async def twin(request: Request) -> HTMLResponse:
        return _page(request, "twin.html", twin=mes.twin, plant=mes.twin.description)

    return router

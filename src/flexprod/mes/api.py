"""The MES REST API (FastAPI): orders, and the operator agents as skill services.

::

    POST /orders                      {"task", "workpiece"?, "approval"?} or {"order": {...}}
                                      → 201 the order (received); 422 for an order the
                                      plant cannot honour (nothing is stored)
    GET  /orders[?state=…]            the orders
    GET  /orders/{id}[?wait_s=S]      the order with steps, calls, events, locations, summary
                                      (wait_s: once it has ended, or after S seconds)
    GET  /orders/{id}/events?since=N  its events after event id N (for live progress)
    POST /orders/{id}/cancel          cancel (at once if not started, else after its step;
                                      a held order's workpiece goes back to storage first)
    POST /orders/{id}/approve         an order that awaits approval (planned, its plan shown)
                                      runs; cancel discards it
    POST /plans                       {"task", "workpiece"?} or {"order": {...}}: the verified
                                      plan(s) the manager would make now, or the refusal and
                                      its reason; nothing is stored, claimed or run
    POST /orders/{id}/recover         a held order: finish it from the live state if the
                                      plant can, else bring its workpiece back to storage
    POST /{module}/skills/{skill_id}  params in the body: the module's operator agent plans
                                      and executes that skill (the paper's skill service)
    GET  /stats                       orders per state, calls, makespan, modules held now
    GET  /plant, /plant/events, /plant/stream, /plant/faults
                                      the plant through the twin (:mod:`.plant_routes`)
    GET  /                            what this MES serves (twin, backend, modules)
    GET  /whoami                      the caller's token name and role

Errors become HTTP here, in one place, from the flexprod error tree, always as
``{"error": {"type", "message"}}``: 400 (a Host not served), 401 (no or a wrong token), 403
(the token's role does not allow it), 404 (no such order or route), 405, 409 (the MES cannot
do it now: a finished order cannot be cancelled, an unknown skill), 413 (a body over the cap),
415 (not JSON), 422 (a malformed request), 502 (the plant's services could not be read), 500.
Who may call what: :mod:`flexprod.security.policies`.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from typing import Any, Literal

from fastapi import Body, FastAPI, Path, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse
from pydantic import BaseModel, ConfigDict, Field, model_validator
from starlette.exceptions import HTTPException as StarletteHTTPException

from flexprod.agents.types import ProcessPlan
from flexprod.console.routes import install_console
from flexprod.errors import (
    ExecutionError,
    FlexprodError,
    MesError,
    OrderError,
    OrderNotFoundError,
)
from flexprod.mes.executor import Mes
from flexprod.mes.plant_routes import plant_router
from flexprod.mes.store import ORDER_STATES
from flexprod.model.order import Order, order_schema
from flexprod.security.guard import AccessConfig, install_guard, principal_of
from flexprod.security.policies import mes_policy
from flexprod.security.strict_json import MAX_INT
from flexprod.security.tokens import Role
from flexprod.webdocs import create_app_with_offline_docs

__all__ = ["ERROR_STATUS", "MAX_TASK_CHARS", "OrderRequest", "PlanRequest", "create_mes_app",
           "plans_answer"]

#: the longest task text accepted: pages of prose are not an order, and every agent call
#: and prompt grows with it
MAX_TASK_CHARS = 16 * 1024

#: error class -> (HTTP status, error type); the first matching class wins
ERROR_STATUS: list[tuple[type[FlexprodError], int, str]] = [
    (OrderNotFoundError, 404, "not_found"),
    (OrderError, 422, "order"),
    (ExecutionError, 502, "plant"),
    (MesError, 409, "conflict"),
    (FlexprodError, 500, "internal"),
]


class PlanRequest(BaseModel):
    """The body of ``POST /plans``: an order, in words or as data, to plan only."""

    model_config = ConfigDict(extra="forbid")

    task: str | None = Field(default=None, min_length=1, max_length=MAX_TASK_CHARS,
                             description="what to produce, in plain words")
    order: Order | None = Field(default=None, description="the order as data (GET "
                                "/orders/schema gives its JSON Schema for this plant)")
    workpiece: str | None = Field(default=None, min_length=1, max_length=200,
                                  description="the workpiece to use (optional)")

    @model_validator(mode="after")
    def _one_way_in(self) -> PlanRequest:
        if (self.task is None) == (self.order is None):
            raise ValueError("give either 'task' or 'order'")
        return self


class OrderRequest(PlanRequest):
    """The body of ``POST /orders``: what ``POST /plans`` takes, and how it is approved."""

    approval: Literal["auto", "manual"] | None = Field(
        default=None, description="manual: once planned, the order waits for POST "
        "/orders/{id}/approve (an MES started with --approve manual makes every order wait)")


_PARAMS_BODY = Body(default=None, description="the skill's parameters")


def plans_answer(plans: list[ProcessPlan]) -> dict[str, Any]:
    """The answer of ``POST /plans``: the outcome and the order as understood once, then each
    workpiece's verified steps."""
    first = plans[0]
    return {"outcome": first.outcome, "reason": first.reason, "kind": first.kind,
            "violations": first.violations, "backend": first.backend,
            "order": first.order.model_dump(mode="json") if first.order else None,
            "plans": [{"workpiece": p.workpiece, "target_features": p.target_features,
                       "steps": [s.model_dump(mode="json") for s in p.steps]}
                      for p in plans if p.outcome == "planned"]}


class ErrorDetail(BaseModel):
    type: str = Field(description="what went wrong, for programs (e.g. not_found)")
    message: str = Field(description="what went wrong, for people")


class ErrorBody(BaseModel):
    """Every error answer of the MES."""

    error: ErrorDetail


_WHY = {400: "the Host header is not served here", 401: "no or an unknown bearer token",
        403: "the token's role does not allow this", 404: "no such order",
        409: "the MES cannot do this now", 413: "the body is larger than the cap",
        415: "the body is not application/json", 422: "the request is malformed",
        502: "the plant's services could not be reached", 500: "a bug of the MES"}


def _answers(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The error answers a route declares in the OpenAPI description."""
    common = (400, 401, 403, 422, 500)
    return {c: {"model": ErrorBody, "description": _WHY[c]}
            for c in sorted({*common, *codes})}


_WRITE = (409, 413, 415)
_ORDER_ID = Path(ge=1, le=MAX_INT, description="the order's id")


def _error(status: int, kind: str, message: str) -> JSONResponse:
    return JSONResponse({"error": {"type": kind, "message": message}}, status_code=status)


def _who(request: Request) -> str | None:
    principal = principal_of(request)
    return str(principal) if principal is not None else None


def _brief(order: dict[str, Any]) -> dict[str, Any]:
    """An order row without the bulky plan (the list view)."""
    out = {k: v for k, v in order.items() if k not in ("plan", "product")}
    plan = order.get("plan") or {}
    out["steps"] = len(plan.get("steps", []))
    return out


def create_mes_app(mes: Mes, *, access: AccessConfig | None = None) -> FastAPI:
    """The MES API over ``mes``; the MES is started (and resumes) with the app.

    ``access``: who may call (see :mod:`flexprod.security`; None only for tests in one
    process)."""

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await mes.start()
        try:
            yield
        finally:
            await mes.close()

    app = create_app_with_offline_docs(title="flexprod MES", version="1", description=__doc__,
                                       lifespan=lifespan)
    install_guard(app, access, mes_policy, sign_in="/console/login")

    @app.exception_handler(FlexprodError)
    async def _flexprod_error(_: Request, exc: FlexprodError) -> JSONResponse:
        status, kind = next((s, k) for cls, s, k in ERROR_STATUS if isinstance(exc, cls))
        return _error(status, kind, str(exc))

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(x) for x in first.get("loc", ()) if x != "body") or "body"
        return _error(422, "request", f"{where}: {first.get('msg', 'invalid request')}")

    @app.exception_handler(StarletteHTTPException)
    async def _framework_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        kind = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http")
        if exc.status_code == 400:  # a body FastAPI could not read at all
            return _error(422, "request", "the request body is not valid JSON")
        return JSONResponse({"error": {"type": kind, "message": str(exc.detail)}},
                            status_code=exc.status_code, headers=exc.headers)

    _system_routes(app, mes)
    _order_routes(app, mes)
    app.include_router(plant_router(mes, _answers))
    install_console(app, mes, access)
    return app


def _system_routes(app: FastAPI, mes: Mes) -> None:
    """What the MES serves, its statistics, and the operator agents as skill services."""

    @app.get("/", responses=_answers())
    async def index(request: Request) -> Any:
        """What this MES serves; a browser is sent to the web console."""
        if "text/html" in request.headers.get("accept", ""):
            return RedirectResponse("/console/", status_code=303)
        return {"service": "flexprod MES", "plant": mes.twin.description.id,
                "aas_url": mes.twin.aas_url, "backend": mes.agents.backend,
                "console": "/console/",
                "modules": {m.id: [s.id for s in m.skills]
                            for m in mes.twin.description.modules}}

    @app.get("/whoami", responses=_answers())
    async def whoami(request: Request) -> dict[str, Any]:
        """Who the caller's token says it is (a client shows its user the role it acts in)."""
        who = principal_of(request)
        if who is None:  # an open service (tests in one process): anyone is admin
            return {"name": None, "role": "admin"}
        return {"name": who.name, "role": who.role.value}

    @app.get("/stats", responses=_answers())
    async def stats() -> dict[str, Any]:
        """Orders per state, calls sent, the plant time they span, who holds which module."""
        return mes.store.stats() | {"modules_held": dict(mes.locks.owners)}

    @app.post("/{module}/skills/{skill_id}", responses=_answers(*_WRITE, 502))
    async def skill_service(module: str, skill_id: str, request: Request,
                            params: dict[str, Any] | None = _PARAMS_BODY) -> dict[str, Any]:
        detail = await mes.run_skill(module, skill_id, params or {},
                                     requested_by=_who(request))
        return detail["summary"] | {"state": detail["state"], "steps": detail["steps"],
                                        "call_records": detail["calls"]}


def _order_routes(app: FastAPI, mes: Mes) -> None:
    """Orders: submit, list, follow, approve, cancel, recover."""

    @app.post("/orders", status_code=201, responses=_answers(*_WRITE))
    async def submit(body: OrderRequest, request: Request) -> dict[str, Any]:
        """Accept an order. A requester's (an agent's) always waits for a person's approval."""
        who = principal_of(request)
        approval = "manual" if who is not None and who.role is Role.REQUESTER else body.approval
        return _brief(await mes.submit(body.task, body.workpiece, body.order,
                                       requested_by=_who(request), approval=approval))

    @app.post("/plans", responses=_answers(*_WRITE, 502))
    async def preview(body: PlanRequest) -> dict[str, Any]:
        """Plan without ordering: the manager's verified plan, or its refusal and reason."""
        return plans_answer(await mes.preview(body.task, body.workpiece, body.order))

    @app.get("/orders/schema", responses=_answers())
    async def schema() -> dict[str, Any]:
        """The JSON Schema of an order for this plant (names, ranges, units from the twin)."""
        return order_schema(mes.twin.description)

    @app.get("/orders", responses=_answers(409))
    async def orders(state: str | None = Query(None, description="only orders in this state")
                     ) -> list[dict[str, Any]]:
        if state is not None and state not in ORDER_STATES:
            raise MesError(f"unknown state {state[:40]!r} (states: {', '.join(ORDER_STATES)})")
        return [_brief(o) for o in mes.store.orders((state,) if state else None, jobs=False)]

    @app.get("/orders/{order_id}", responses=_answers(404))
    async def order(order_id: int = _ORDER_ID, wait_s: float | None = Query(
            None, gt=0, le=3600, allow_inf_nan=False,
            description="long poll: answer once the order has ended, or after this many "
                        "seconds with its state then")) -> dict[str, Any]:
        if wait_s is not None:
            mes.store.order(order_id)  # 404 before waiting
            with contextlib.suppress(TimeoutError):
                return await mes.wait(order_id, timeout_s=wait_s)
        return mes.detail(order_id)

    @app.get("/orders/{order_id}/events", responses=_answers(404))
    async def order_events(order_id: int = _ORDER_ID,
                           since: int = Query(0, ge=0, le=MAX_INT)) -> dict[str, Any]:
        row = mes.store.order(order_id)
        return {"order": order_id, "state": row["state"], "reason": row["reason"],
                "steps": mes.store.steps(order_id),
                "events": mes.store.events(order_id, since)}

    @app.post("/orders/{order_id}/cancel", responses=_answers(404, *_WRITE))
    async def cancel(request: Request, order_id: int = _ORDER_ID) -> dict[str, Any]:
        return _brief(await mes.cancel(order_id, by=_who(request)))

    @app.post("/orders/{order_id}/approve", responses=_answers(404, *_WRITE))
    async def approve(request: Request, order_id: int = _ORDER_ID) -> dict[str, Any]:
        """Let an order that awaits approval run (409 if it needs none or has ended)."""
        return _brief(await mes.approve(order_id, by=_who(request)))

    @app.post("/orders/{order_id}/recover", responses=_answers(404, *_WRITE))
    async def recover(request: Request, order_id: int = _ORDER_ID) -> dict[str, Any]:
        return _brief(await mes.recover(order_id, by=_who(request)))

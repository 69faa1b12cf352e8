"""The plant's REST control services (FastAPI): the retrofitted interfaces of the modules.

Per module (the paper's URL scheme)::

    POST /{module}/functionalities/{name}   JSON body = parameters, optional Idempotency-Key
    GET  /{module}/status                   live operational data
    GET  /{module}/functionalities          names, descriptions, parameters, pre/effects

Plant-wide: ``GET /events?since=`` (``&format=text`` for the paper's text form),
``GET /events/stream`` (NDJSON), ``GET /workpieces/{id}/history``, ``GET /state``,
``POST/GET/DELETE /faults``, ``POST /admin/reset``.

Errors become HTTP in one place, :func:`error_response`, from the flexprod error tree:
``{"error": {"type", "message", "parameter"?, "allowed"?, "state"?, "retryable"?}}``. The
framework's own errors (no such route, wrong method, an unreadable body) get the same shape.
The OpenAPI description declares every answer's shape (:mod:`flexprod.plant.schemas`).
"""

from __future__ import annotations

import json
import math
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import Body, FastAPI, Header, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, PlainTextResponse, Response, StreamingResponse
from pydantic import BaseModel, ConfigDict
from starlette.exceptions import HTTPException as StarletteHTTPException

from flexprod.errors import (
    PLANT_ERROR_STATUS,
    FaultError,
    FlexprodError,
    ParameterError,
    PlantError,
    UnknownModuleError,
)
from flexprod.model.description import WorkpieceSpec
from flexprod.model.semantics import resolve
from flexprod.plant.distributed import HandoverRequest
from flexprod.plant.events import events_text
from flexprod.plant.faults import FaultSpec
from flexprod.plant.schemas import (
    BODY_ERRORS,
    CallBody,
    EventBody,
    FaultBody,
    FunctionalityDoc,
    IndexBody,
    ModuleFunctionalities,
    ModuleStatusBody,
    RemovedBody,
    StateBody,
    WorkpieceHistoryBody,
    error_responses,
    functionality_paths,
)
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security.guard import AccessConfig, install_guard, principal_of
from flexprod.security.policies import plant_policy
from flexprod.security.strict_json import MAX_INT
from flexprod.webdocs import create_app_with_offline_docs

__all__ = ["ERROR_STATUS", "create_control_app", "error_body", "error_response"]

#: error class -> (HTTP status, error type): the plant's one table (flexprod.errors)
ERROR_STATUS = PLANT_ERROR_STATUS


def error_body(exc: FlexprodError) -> tuple[int, dict[str, Any]]:
    """The HTTP status and JSON body for one of our errors."""
    status, kind = next((s, k) for cls, s, k in ERROR_STATUS if isinstance(exc, cls))
    err: dict[str, Any] = {"type": kind, "message": str(exc)}
    if isinstance(exc, ParameterError):
        err["parameter"] = exc.parameter
        err["allowed"] = exc.allowed
    if isinstance(exc, PlantError) and exc.state is not None:
        err["state"] = exc.state
    if isinstance(exc, FaultError):
        err["retryable"] = exc.retryable
        err["cause"] = exc.cause
        if exc.retry_after_s is not None:
            err["retry_after_s"] = exc.retry_after_s
        if exc.details:
            err["details"] = exc.details
    return status, {"error": err}


def error_response(exc: FlexprodError) -> JSONResponse:
    """The JSON response for one of our errors (a retryable fault says when to retry)."""
    status, body = error_body(exc)
    headers = None
    if isinstance(exc, FaultError) and exc.retryable:  # whole seconds, as RFC 9110 says
        headers = {"Retry-After": str(max(1, math.ceil(exc.retry_after_s or 1)))}
    return JSONResponse(body, status_code=status, headers=headers)


def _guard_error(status: int, kind: str, message: str, where: str | None
                 ) -> tuple[int, dict[str, Any]]:
    """The guard's refusals in the plant's shape: a malformed body is a ``parameter`` error
    naming the parameter, as the plant's own validation does."""
    if kind != "request":
        return status, {"error": {"type": kind, "message": message}}
    top = where.split(".")[0] if where else None
    return status, {"error": {"type": "parameter", "message": message, "parameter": top,
                              "allowed": None}}


class ResetBody(BaseModel):
    """Body of ``POST /admin/reset``: another stock for the fresh plant (optional)."""

    model_config = ConfigDict(extra="forbid")

    stock: list[WorkpieceSpec] | None = None


def _documented(model: Any, *errors: int, status: int = 200,
                description: str = "Successful Response",
                **more: Any) -> dict[str, Any]:
    """Route options declaring the answer (``model``) and the errors: documentation only.

    ``response_model=None``: FastAPI neither filters the simulator's bodies through the model
    nor merges the handler's ``dict`` annotation into the declared schema.
    """
    ok = {"model": model, "description": description, **more}
    return {"response_model": None, "responses": {status: ok, **error_responses(*errors)}}


def _functionality_doc(plant: SimulatedPlant, module_id: str) -> dict[str, Any]:
    mod = plant.module(module_id)
    out = []
    for comp in mod.components:
        for func in comp.functionalities:
            out.append({
                "name": func.name, "component": comp.id, "description": func.description,
                "path": f"/{mod.id}/functionalities/{func.name}",
                "parameters": [p.model_dump(exclude_none=True) for p in func.parameters],
                "preconditions": [c.model_dump() for c in func.preconditions],
                "effects": [c.model_dump() for c in func.effects],
                "duration_s": func.duration_s, "retryable": func.retryable,
                **({"travel_to": func.travel_to} if func.travel_to else {}),
                **({"duration_param": func.duration_param} if func.duration_param else {}),
            })
    return {"module": mod.id, "name": mod.name, "functionalities": out}


def create_control_app(plant: SimulatedPlant, modules: list[str] | None = None, *,
                       access: AccessConfig | None = None,
                       distributed: bool = False) -> FastAPI:
    """The control services of ``plant``; with ``modules``, only those modules are served.

    Plant-wide endpoints (events, state, faults, reset) are always served; the peers' route
    (``/_peer/handover``) only for a ``distributed`` plant. ``access``: who may call (see
    :mod:`flexprod.security`; None only for tests in one process).
    """
    for m in modules or []:
        plant.module(m)  # unknown ids fail here, at start-up
    served = list(modules) if modules else plant.module_ids
    app = create_app_with_offline_docs(
        title=f"flexprod control services: {plant.description.name}", version="1",
        description=__doc__)
    install_guard(app, access, plant_policy, error_body=_guard_error)

    def served_module(module_id: str) -> str:
        if module_id not in served:
            plant.module(module_id)  # unknown module: the usual 404
            raise UnknownModuleError(
                f"module {module_id!r} is not served here (served: {', '.join(served)})")
        return module_id

    @app.exception_handler(FlexprodError)
    async def _flexprod_error(_: Request, exc: FlexprodError) -> JSONResponse:
        return error_response(exc)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        first = errors[0] if errors else {}
        loc = [str(x) for x in first.get("loc", ()) if x != "body"]
        if first.get("type") == "json_invalid":
            # its loc is ("body", <character offset>): no parameter is at fault
            return error_response(ParameterError("the request body is not valid JSON"))
        where = ".".join(loc) or "body"
        msg = f"{where}: {first.get('msg', 'invalid request')}"
        return error_response(ParameterError(msg, parameter=loc[-1] if loc else None))

    @app.exception_handler(StarletteHTTPException)
    async def _framework_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        # FastAPI answers 400 when it cannot read a body at all (not UTF-8): for a client that
        # is the same mistake as a body that is not JSON, so it gets the same answer
        if exc.status_code == 400:
            return error_response(ParameterError("the request body is not valid JSON"))
        kind = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http")
        return JSONResponse({"error": {"type": kind, "message": str(exc.detail)}},
                            status_code=exc.status_code, headers=exc.headers)

    # --- plant-wide --------------------------------------------------------------------

    @app.get("/", **_documented(IndexBody))
    async def index() -> dict[str, Any]:
        return {"plant": plant.description.id, "name": plant.description.name,
                "modules": served, "time_scale": str(plant.clock.scale)}

    @app.get("/events", **_documented(
        list[EventBody], 422, description="the events after ``since`` (JSON, or the paper's "
        "text lines)", content={"text/plain": {"schema": {"type": "string"}}}))
    async def events(
        since: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
        format: Annotated[str, Query(pattern="^(json|text)$")] = "json",
        module: Annotated[str | None, Query(description="only this module's events")] = None,
        last: Annotated[int | None, Query(ge=1, le=1000,
                                          description="only the last N of them")] = None,
    ) -> Any:
        found = plant.events.query(since, module, last)
        if format == "text":
            return PlainTextResponse(events_text(found))
        return [e.to_dict() for e in found]

    @app.get("/events/stream", response_class=StreamingResponse, responses={
        200: {"description": "one event record (JSON) per line",
              "content": {"application/x-ndjson": {"schema": {"type": "string"}}}},
        **error_responses(422)})
    async def events_stream(
        since: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
        limit: Annotated[int | None, Query(ge=1, le=MAX_INT,
                                           description="stop after this many events")] = None,
        idle_timeout_s: Annotated[float | None, Query(
            gt=0, allow_inf_nan=False,
            description="stop when no event came for this long (wall seconds)")] = None,
    ) -> StreamingResponse:
        async def lines() -> AsyncIterator[bytes]:
            cursor, sent = since, 0
            while limit is None or sent < limit:
                news = await plant.events.wait(cursor, idle_timeout_s)
                if not news:
                    return
                for event in news:
                    yield (json.dumps(event.to_dict()) + "\n").encode()
                    cursor, sent = event.seq, sent + 1
                    if limit is not None and sent >= limit:
                        return

        return StreamingResponse(lines(), media_type="application/x-ndjson")

    @app.get("/workpieces/{workpiece}/history", **_documented(WorkpieceHistoryBody, 422))
    async def workpiece_history(workpiece: str) -> dict[str, Any]:
        return {"workpiece": workpiece,
                "events": [e.to_dict() for e in plant.history(workpiece)]}

    @app.get("/state", **_documented(StateBody))
    async def state() -> dict[str, Any]:
        return plant.state_dump()

    @app.get("/faults", **_documented(list[FaultBody]))
    async def list_faults() -> list[dict[str, Any]]:
        return [f.to_dict() for f in plant.faults.list()]

    @app.post("/faults", status_code=201, **_documented(
        FaultBody, 404, 422, *BODY_ERRORS, status=201, description="the fault is armed"))
    async def add_fault(spec: FaultSpec) -> dict[str, Any]:
        return plant.inject_fault(spec).to_dict()

    @app.delete("/faults", **_documented(RemovedBody))
    async def clear_faults() -> dict[str, Any]:
        return {"removed": plant.remove_fault()}

    @app.delete("/faults/{fault_id}", **_documented(RemovedBody, 422))
    async def remove_fault(fault_id: str) -> dict[str, Any]:
        return {"removed": plant.remove_fault(fault_id)}

    @app.post("/admin/reset", **_documented(StateBody, 422, *BODY_ERRORS))
    async def reset(body: ResetBody | None = None) -> dict[str, Any]:
        plant.reset(body.stock if body is not None else None)
        return plant.state_dump()

    if distributed:
        @app.post("/_peer/handover", include_in_schema=False)
        async def peer_handover(request: HandoverRequest) -> dict[str, Any]:
            """Internal: another process's call changes the places of a module owned here."""
            return await plant.receive_handover(request)

    # --- per module --------------------------------------------------------------------

    @app.get("/{module}/status", **_documented(ModuleStatusBody, 404, 422))
    async def status(module: str) -> dict[str, Any]:
        return plant.status(served_module(module))

    @app.get("/{module}/functionalities", **_documented(ModuleFunctionalities, 404, 422))
    async def functionalities(module: str) -> dict[str, Any]:
        return _functionality_doc(plant, served_module(module))

    @app.post("/{module}/functionalities/{name}",
              **_documented(CallBody, 404, 409, 422, 503, *BODY_ERRORS))
    async def call(
        module: str, name: str, request: Request,
        params: Annotated[dict[str, Any] | None, Body()] = None,
        idempotency_key: Annotated[str | None, Header(
            alias="Idempotency-Key", max_length=200)] = None,
    ) -> dict[str, Any]:
        resolve(plant.description, served_module(module), name)
        who = principal_of(request)  # the audit trail: which token asked
        return await plant.call(module, name, params, idempotency_key=idempotency_key,
                                by=str(who) if who is not None else None)

    @app.get("/{module}/functionalities/{name}", **_documented(FunctionalityDoc, 404, 422))
    async def functionality(module: str, name: str) -> Response:
        _, func = resolve(plant.description, served_module(module), name)
        doc = _functionality_doc(plant, module)
        entry = next(f for f in doc["functionalities"] if f["name"] == func.name)
        return JSONResponse(entry)

    _publish_functionalities(app, plant, served)
    return app


def _publish_functionalities(app: FastAPI, plant: SimulatedPlant, served: list[str]) -> None:
    """Add the concrete functionality paths to the app's OpenAPI description (built once)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        spec = app.openapi_schema
        if spec is None:
            spec = build()  # FastAPI's own, which it caches in app.openapi_schema
            generic = spec["paths"]["/{module}/functionalities/{name}"]
            spec["paths"].update(functionality_paths(plant.description, served, generic))
        return spec

    app.openapi = openapi  # type: ignore[method-assign]

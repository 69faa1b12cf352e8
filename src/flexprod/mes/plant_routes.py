"""The plant as the MES sees it through the twin, for people and the web console:

::

    GET    /plant                 the layout (from the twin) and every module's live status
    GET    /plant/events?since=N  the plant's events after N (its event log, via the twin)
    GET    /plant/stream          server-sent events: ``plant`` (each new plant event) and
                                  ``order`` (each MES event), for live pages
    GET    /plant/faults          the armed faults
    POST   /plant/faults          inject one (a FaultSpec), DELETE: clear all: an admin's right,
                                  passed on to the plant with the caller's own token

Every URL is one the twin holds (:class:`~flexprod.mes.plant_client.PlantClient` refuses
others): the console sees the plant only as the MES does.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator
from typing import Any

from fastapi import APIRouter, Body, Query, Request
from fastapi.responses import JSONResponse, StreamingResponse

from flexprod.errors import ExecutionError
from flexprod.mes.executor import Mes
from flexprod.security.guard import token_of
from flexprod.security.strict_json import MAX_INT

__all__ = ["plant_router", "plant_view"]

_POLL_S = 0.5  # how often the stream looks for new plant events
_KEEPALIVE_S = 15.0
_FAULT_BODY = Body(description="a fault as the plant takes it (POST /faults of the plant)")


async def plant_view(mes: Mes) -> dict[str, Any]:
    """The layout and live status of every module, and the last event number. The statuses
    come from the MES's mirror of the plant: one read of the event log and a status read of
    only the modules something happened to since."""
    d = mes.twin.description
    statuses = await mes.mirror.bodies()
    events = await _events(mes, 0, last=1)
    return {
        "plant": d.id, "name": d.name,
        "last_event": events[-1]["seq"] if events else 0,
        "modules": [{"id": m.id, "name": m.name, "kind": m.kind,
                     "position": {"x": m.position.x, "y": m.position.y},
                     "places": [p.name for p in m.places],
                     "skills": [s.id for s in m.skills],
                     "status": statuses[m.id]} for m in d.modules],
    }


async def _events(mes: Mes, since: int, last: int | None = None) -> list[dict[str, Any]]:
    if mes.twin.events_url is None:
        return []
    return await mes.plant.events_since(since, last)


def plant_router(mes: Mes, answers: Any) -> APIRouter:
    """The routes; ``answers`` declares the error answers of a route (the MES's shape)."""
    router = APIRouter(prefix="/plant", tags=["plant"])

    @router.get("", responses=answers(502))
    async def plant() -> dict[str, Any]:
        return await plant_view(mes)

    @router.get("/events", responses=answers(502))
    async def events(since: int = Query(0, ge=0, le=MAX_INT),
                     last: int | None = Query(None, ge=1, le=1000)) -> list[dict[str, Any]]:
        return await _events(mes, since, last)

    @router.get("/stream", response_class=StreamingResponse, responses=answers(502))
    async def stream(request: Request, since: int | None = Query(None, ge=0, le=MAX_INT)
                     ) -> StreamingResponse:
        """Server-sent events until the client goes: ``plant`` and ``order`` events."""
        if since is None:
            last = await _events(mes, 0, last=1)
            since = int(last[-1]["seq"]) if last else 0
        start = since
        return StreamingResponse(_stream(mes, request, start), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store"})

    @router.get("/faults", responses=answers(502))
    async def faults(request: Request) -> JSONResponse:
        return _answer(await mes.plant.faults("GET", token=token_of(request)))

    @router.post("/faults", responses=answers(409, 413, 415, 502))
    async def inject(request: Request, spec: dict[str, Any] = _FAULT_BODY) -> JSONResponse:
        return _answer(await mes.plant.faults("POST", spec, token=token_of(request)))

    @router.delete("/faults", responses=answers(502))
    async def clear(request: Request) -> JSONResponse:
        return _answer(await mes.plant.faults("DELETE", token=token_of(request)))

    return router


def _answer(result: tuple[int, Any]) -> JSONResponse:
    """The plant's answer as it is (its refusals too: 403, 404, 422), in the MES's error
    shape when it is one."""
    status, body = result
    if status >= 400 and not (isinstance(body, dict) and "error" in body):
        body = {"error": {"type": "plant", "message": str(body)[:300]}}
    return JSONResponse(body, status_code=status)


async def _stream(mes: Mes, request: Request, since: int) -> AsyncIterator[str]:
    queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=1000)

    def listen(event: dict[str, Any]) -> None:
        with contextlib.suppress(asyncio.QueueFull):
            queue.put_nowait(event)

    mes.listeners.append(listen)
    seq, idle = since, 0.0
    try:
        yield "retry: 2000\n\n"
        while not await request.is_disconnected():
            sent = False
            try:
                for event in await _events(mes, seq):
                    seq = max(seq, int(event.get("seq", seq)))
                    yield _sse("plant", event, event_id=seq)
                    sent = True
            except ExecutionError as exc:
                yield _sse("error", {"message": str(exc)})
            while not queue.empty():
                yield _sse("order", queue.get_nowait())
                sent = True
            idle = 0.0 if sent else idle + _POLL_S
            if idle >= _KEEPALIVE_S:
                idle = 0.0
                yield ": keep-alive\n\n"
            await asyncio.sleep(_POLL_S)
    finally:
        mes.listeners.remove(listen)


def _sse(kind: str, data: Any, event_id: int | None = None) -> str:
    head = f"id: {event_id}\n" if event_id is not None else ""
    return f"{head}event: {kind}\ndata: {json.dumps(data, default=str)}\n\n"

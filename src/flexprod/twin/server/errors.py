"""The one place where errors become HTTP responses of the AAS API (the spec's Result body)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from flexprod.errors import TwinError, TwinNotFoundError, TwinRequestError

__all__ = [
    "RESULT_RESPONSES",
    "ResultBody",
    "ResultMessage",
    "install_error_handlers",
    "result_body",
    "status_for",
    "timestamp",
]


class ResultMessage(BaseModel):
    """One message of the spec's Result (IDTA 01002, Message)."""

    code: str
    messageType: str  # noqa: N815 - the spec's name
    text: str
    timestamp: str


class ResultBody(BaseModel):
    """The spec's Result: what every error answer of the AAS API carries."""

    messages: list[ResultMessage]


#: OpenAPI ``responses`` for every route: any 4xx is a Result body
RESULT_RESPONSES: dict[int | str, dict[str, Any]] = {
    "4XX": {"model": ResultBody,
            "description": "the request was refused: 400 malformed (bad base64url id, cursor, "
                           "idShort path, query value), 404 no such object, 405 read-only"},
}


def timestamp() -> str:
    """An xs:dateTime in UTC, as the spec's Message.timestamp wants it."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def result_body(status: int, text: str) -> dict[str, object]:
    """The spec's Result: a list of messages."""
    return {"messages": [{"code": str(status), "messageType": "Error", "text": text,
                          "timestamp": timestamp()}]}


def status_for(exc: TwinError) -> int:
    """HTTP status of one of our errors (from the flexprod.errors tree)."""
    if isinstance(exc, TwinNotFoundError):
        return 404
    if isinstance(exc, TwinRequestError):
        return 400
    return 500


def install_error_handlers(app: FastAPI) -> None:
    """Map our errors, framework errors (unknown route, method) and validation errors."""

    async def on_twin_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, TwinError)
        status = status_for(exc)
        return JSONResponse(result_body(status, str(exc)), status_code=status)

    async def on_http(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        text = {404: "no such resource", 405: "method not allowed: the AAS server is read-only"
                " (except for invoking operations)"}.get(exc.status_code, str(exc.detail))
        return JSONResponse(result_body(exc.status_code, text), status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))

    async def on_validation(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        return JSONResponse(result_body(400, f"bad request: {exc.errors()}"), status_code=400)

    app.add_exception_handler(TwinError, on_twin_error)
    app.add_exception_handler(StarletteHTTPException, on_http)
    app.add_exception_handler(RequestValidationError, on_validation)

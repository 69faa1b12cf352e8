"""A refused call as OPC UA says it: a Bad status code, and the reason for ``last_error``.

The reason is the REST error body (:func:`flexprod.plant.service.error_body`, the one
mapping of our errors) plus the call's request id; only the status code is OPC UA's own.
"""

from __future__ import annotations

import json
from typing import Any

from asyncua import ua

from flexprod.errors import FaultError, FlexprodError, ParameterError
from flexprod.plant.service import error_body

__all__ = ["STATUS_OF_TYPE", "call_result", "refusal", "status_code_of"]

#: REST error type -> OPC UA status code (a fault depends on whether it may be retried)
STATUS_OF_TYPE: dict[str, int] = {
    "precondition": ua.StatusCodes.BadInvalidState,
    "parameter": ua.StatusCodes.BadInvalidArgument,
    "unknown_module": ua.StatusCodes.BadNotFound,
    "unknown_functionality": ua.StatusCodes.BadNotFound,
    "plant": ua.StatusCodes.BadInvalidState,
    "description": ua.StatusCodes.BadInvalidArgument,
    "invariant": ua.StatusCodes.BadInternalError,
    "internal": ua.StatusCodes.BadInternalError,
}


#: a parameter's problem -> the status of the argument at fault (the call's own status stays
#: BadInvalidArgument, except for the count of arguments)
_ARGUMENT_STATUS: dict[str, int] = {
    "type": ua.StatusCodes.BadTypeMismatch, "range": ua.StatusCodes.BadOutOfRange,
    "value": ua.StatusCodes.BadInvalidArgument, "missing": ua.StatusCodes.BadInvalidArgument,
}
_CALL_STATUS: dict[str, int] = {"count": ua.StatusCodes.BadTooManyArguments,
                                "missing": ua.StatusCodes.BadArgumentsMissing}


def _code(value: int) -> ua.StatusCode:
    return ua.StatusCode(ua.UInt32(value))


def call_result(exc: FlexprodError, arguments: list[str], given: int) -> ua.CallMethodResult:
    """A refused call's result: its Bad status and, for a parameter error, the argument at
    fault marked in ``InputArgumentResults`` (``arguments``: the method's argument names in
    order; ``given``: how many the call sent), so that a generic client shows which field."""
    result = ua.CallMethodResult()
    result.StatusCode = status_code_of(exc)
    if not isinstance(exc, ParameterError) or exc.problem is None:
        return result
    if exc.problem in _CALL_STATUS:
        result.StatusCode = _code(_CALL_STATUS[exc.problem])
    if exc.problem in _ARGUMENT_STATUS and exc.parameter in arguments:
        at = arguments.index(exc.parameter)
        if at < given:
            marks = [ua.StatusCode() for _ in range(given)]
            marks[at] = _code(_ARGUMENT_STATUS[exc.problem])
            result.InputArgumentResults = marks
    return result


def status_code_of(exc: FlexprodError) -> ua.StatusCode:
    """The Bad status code a refused or failed call ends with."""
    if isinstance(exc, FaultError):
        return ua.StatusCode(ua.UInt32(ua.StatusCodes.BadResourceUnavailable if exc.retryable
                                       else ua.StatusCodes.BadDeviceFailure))
    kind = error_body(exc)[1]["error"]["type"]
    return ua.StatusCode(ua.UInt32(STATUS_OF_TYPE.get(kind, ua.StatusCodes.BadInternalError)))


def refusal(exc: FlexprodError, request_id: str | None) -> tuple[ua.StatusCode, str]:
    """The status code and the ``last_error`` JSON (``{"request_id", "error": {...}}``)."""
    body: dict[str, Any] = {"request_id": request_id, **error_body(exc)[1]}
    return status_code_of(exc), json.dumps(body)

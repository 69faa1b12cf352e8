"""Invoking an Operation: the input arguments go as a JSON body to the control service URL.

The URL is the Operation's ``invocationDelegation`` qualifier (the same convention Eclipse
BaSyx uses), so an agent may call a functionality through the AAS server or directly: both
reach the same service. The answer is the spec's OperationResult.
"""

from __future__ import annotations

import json
from typing import Any

import httpx
from basyx.aas import model

from flexprod.errors import TwinRequestError
from flexprod.security.client import BearerAuth
from flexprod.twin.builder import DELEGATION_QUALIFIER
from flexprod.twin.server.errors import timestamp
from flexprod.twin.values import aas_object, decode_value, name_of

__all__ = ["delegation_url", "invoke_operation", "parse_arguments", "parse_value_arguments"]


def delegation_url(op: model.Operation) -> str:
    for q in op.qualifier:
        if q.type == DELEGATION_QUALIFIER and q.value:
            return str(q.value)
    raise TwinRequestError(f"operation {op.id_short!r} has no control service to delegate to")


def _declared(op: model.Operation) -> dict[str, model.SubmodelElement]:
    return {str(v.id_short): v for v in op.input_variable}


def parse_arguments(op: model.Operation, body: Any) -> dict[str, Any]:
    """Parameters (real names → values) from an OperationRequest's ``inputArguments``."""
    if not isinstance(body, dict):
        raise TwinRequestError("the body must be an OperationRequest object")
    declared = _declared(op)
    params: dict[str, Any] = {}
    for key in ("inputArguments", "inoutputArguments"):
        args = body.get(key) or []
        if not isinstance(args, list):
            raise TwinRequestError(f"{key} must be a list of OperationVariables")
        for arg in args:
            if not isinstance(arg, dict) or not isinstance(arg.get("value"), dict):
                raise TwinRequestError(f"each of {key} must be {{'value': <SubmodelElement>}}")
            element = aas_object(arg["value"], TwinRequestError, "an input argument")
            if not isinstance(element, model.SubmodelElement):
                raise TwinRequestError("an input argument must be a submodel element")
            params.update(_bind(declared, str(element.id_short), decode_value(element)))
    return params


def parse_value_arguments(op: model.Operation, body: Any) -> dict[str, Any]:
    """Parameters from a value-only OperationRequest (``{"inputArguments": {name: value}}``)."""
    if not isinstance(body, dict):
        raise TwinRequestError("the body must be an OperationRequestValueOnly object")
    declared = _declared(op)
    params: dict[str, Any] = {}
    for key in ("inputArguments", "inoutputArguments"):
        args = body.get(key) or {}
        if not isinstance(args, dict):
            raise TwinRequestError(f"{key} must be an object of idShort: value")
        for id_short, value in args.items():
            params.update(_bind(declared, str(id_short), value))
    return params


def _bind(declared: dict[str, model.SubmodelElement], id_short: str, value: Any
          ) -> dict[str, Any]:
    var = declared.get(id_short)
    if var is None:
        raise TwinRequestError(
            f"unknown input argument {id_short!r} (declared: {', '.join(declared) or 'none'})")
    return {name_of(var): value}


async def invoke_operation(op: model.Operation, params: dict[str, Any], *,
                           transport: httpx.AsyncBaseTransport | None = None,
                           timeout: float = 30.0, auth: httpx.Auth | None = None,
                           caller_token: str | None = None
                           ) -> tuple[bool, str, list[dict[str, Any]]]:
    """POST ``params`` to the control service; (success, response text, messages).

    The call carries the caller's own token (``caller_token``), so that the plant's audit
    trail names who asked; if the plant does not know that token (401: nothing was done),
    it is sent again with ``auth``, the AAS server's own token for the control services."""
    url = delegation_url(op)
    if not url.lower().startswith(("http://", "https://")):  # an opc.tcp:// method
        return False, "", [_message(
            "Error", f"the functionality is served over OPC UA at {url}: call it there "
            "(this AAS server delegates invocations over HTTP only)", "501")]
    own = auth or BearerAuth()
    try:
        async with httpx.AsyncClient(transport=transport, timeout=timeout) as client:
            response = await client.post(url, json=params,
                                         auth=BearerAuth(caller_token) if caller_token else own)
            if caller_token and response.status_code == 401:
                response = await client.post(url, json=params, auth=own)
    except httpx.HTTPError as exc:
        return False, "", [_message("Error", f"control service {url} unreachable: {exc}", "502")]
    text = response.text
    if response.is_success:
        return True, text, []
    return False, text, [_message("Error", _error_text(response), str(response.status_code))]


def _error_text(response: httpx.Response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text[:500] or f"HTTP {response.status_code}"
    if isinstance(body, dict) and isinstance(body.get("error"), dict):
        return str(body["error"].get("message", body["error"]))
    return json.dumps(body)[:500]


def _message(kind: str, text: str, code: str) -> dict[str, Any]:
    return {"messageType": kind, "text": text, "code": code, "timestamp": timestamp()}

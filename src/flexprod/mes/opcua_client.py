"""The MES's OPC UA adapter: functionality calls, status and events at ``opc.tcp://`` URLs.

:class:`~flexprod.mes.plant_client.PlantClient` hands every ``opc.tcp://`` URL the twin holds
to :class:`OpcUaPlantClient` (after its allowlist check), so a plant whose modules speak only
OPC UA is driven exactly like a REST one (docs/opcua.md is the address space):

- a functionality is a method: ``request_id`` (the idempotency key) then its parameters,
  typed as the method's ``InputArguments`` declare; its ``result`` is the JSON the REST call
  answers. A Bad status code is an answered refusal: type, message and retryable are read
  from the module's ``last_error`` for this request id, and the HTTP status the REST side
  would have given is kept, so the executor decides the same way. A lost connection (or no
  answer in time) is ``connection``/``timeout``, retryable: the repeat with the same request
  id is replayed by the plant, never run twice.
- ``status`` is a String variable holding the JSON of ``GET /{module}/status``; events come
  from the plant object's ``events_since`` method.

The server handles one request at a time per connection, so calls go over a small pool of
sessions per endpoint (a long drilling call must not hold up the status reads). A session
authenticates with a UserName identity whose password is the token the REST client would
send (``auth``'s own token, else :func:`~flexprod.security.client.client_token`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from asyncua import Client, ua

from flexprod.errors import PLANT_ERROR_STATUS, ExecutionError
from flexprod.mes.plant_client import CallOutcome
from flexprod.twin.interfaces import opcua_node_of

__all__ = ["HTTP_STATUS_OF_TYPE", "OpcUaPlantClient"]

log = logging.getLogger("flexprod.mes.opcua")
# asyncua warns on every connect that a password goes without encryption (security policy
# None is the plant's documented set-up, docs/opcua.md) and that the server shortened the
# session timeout: said once in the docs, not on each session of a demo
for _name in ("asyncua.client.client", "asyncua.client.ua_client"):
    if logging.getLogger(_name).level == logging.NOTSET:
        logging.getLogger(_name).setLevel(logging.ERROR)

#: the plant's error type -> the HTTP status its REST service answers with
HTTP_STATUS_OF_TYPE: dict[str, int] = {kind: status for _, status, kind in PLANT_ERROR_STATUS}
HTTP_STATUS_OF_TYPE |= {"unauthorized": 401, "forbidden": 403}  # the session's refusals
_S = ua.StatusCodes
#: a Bad status code without a readable reason -> (error type, retryable)
_TYPE_OF_STATUS: dict[int, tuple[str, bool]] = {
    _S.BadInvalidState: ("precondition", False), _S.BadInvalidArgument: ("parameter", False),
    _S.BadTypeMismatch: ("parameter", False), _S.BadArgumentsMissing: ("parameter", False),
    _S.BadTooManyArguments: ("parameter", False), _S.BadResourceUnavailable: ("fault", True),
    _S.BadDeviceFailure: ("fault", False), _S.BadNotFound: ("unknown_functionality", False),
    _S.BadNodeIdUnknown: ("unknown_functionality", False),
    _S.BadMethodInvalid: ("unknown_functionality", False),
    _S.BadUserAccessDenied: ("forbidden", False), _S.BadInternalError: ("internal", False),
}
_DENIED = {_S.BadUserAccessDenied, _S.BadIdentityTokenRejected, _S.BadIdentityTokenInvalid}
_POOL = 16  # sessions per endpoint at most (calls in flight at once)
_NUMBER = {ua.VariantType.Double, ua.VariantType.Float}
_INTEGER = {ua.VariantType.Int64, ua.VariantType.Int32, ua.VariantType.UInt32,
            ua.VariantType.UInt64, ua.VariantType.Int16, ua.VariantType.UInt16}


class _Lost(Exception):
    """The connection failed or was lost (the outcome of a request sent is unknown)."""


@dataclass(eq=False)
class _Session:
    """One connected asyncua client and what it learnt about the address space."""

    client: Client
    namespaces: dict[str, int] = field(default_factory=dict)


@dataclass
class _Method:
    """What a call needs besides the arguments: the object, the typed inputs, where the
    reason of a refusal is."""

    parent: ua.NodeId
    method: ua.NodeId
    inputs: list[tuple[str, ua.VariantType]]
    last_error: ua.NodeId | None


class OpcUaPlantClient:
    """Sessions to the plant's OPC UA servers, per endpoint; opened on first use, dropped
    when lost (the next request connects again)."""

    def __init__(self, token_for: Callable[[str], str | None], timeout_s: float = 60.0
                 ) -> None:
        self.token_for = token_for
        self.timeout_s = timeout_s
        self._idle: dict[str, list[_Session]] = {}
        self._slots: dict[str, asyncio.Semaphore] = {}
        self._methods: dict[str, _Method] = {}  # by URL: the address space does not change
        self._open: set[_Session] = set()

    async def aclose(self) -> None:
        """Close every session."""
        sessions, self._open = list(self._open), set()
        self._idle.clear()
        await asyncio.gather(*(self._drop(s) for s in sessions))

    # --- sessions --------------------------------------------------------------------

    async def _connect(self, endpoint: str, timeout_s: float) -> _Session:
        client = Client(endpoint, timeout=timeout_s, watchdog_intervall=max(1.0, timeout_s))
        token = self.token_for(endpoint)
        if token:
            client.set_user("flexprod")
            client.set_password(token)
        try:
            await asyncio.wait_for(client.connect(), timeout=min(timeout_s, 15.0))
        except ua.UaStatusCodeError as exc:
            with contextlib.suppress(Exception):
                await client.disconnect()
            if exc.code in _DENIED:
                raise PermissionError(f"the OPC UA server {endpoint} refused the session: "
                                      f"{exc}") from exc
            raise _Lost(f"cannot connect to {endpoint}: {exc!r}") from exc
        except (TimeoutError, OSError, ua.UaError, ConnectionError) as exc:
            with contextlib.suppress(Exception):
                await client.disconnect()
            raise _Lost(f"cannot connect to {endpoint}: {exc!r}") from exc
        session = _Session(client)
        self._open.add(session)
        return session

    async def _drop(self, session: _Session) -> None:
        self._open.discard(session)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(session.client.disconnect(), timeout=2.0)

    @contextlib.asynccontextmanager
    async def _session(self, endpoint: str, timeout_s: float) -> Any:
        """A session of the pool for one request; dropped if the request lost it."""
        slots = self._slots.setdefault(endpoint, asyncio.Semaphore(_POOL))
        async with slots:
            idle = self._idle.setdefault(endpoint, [])
            session = idle.pop() if idle else await self._connect(endpoint, timeout_s)
            try:
                yield session
            except (TimeoutError, _Lost, asyncio.CancelledError, ua.UaError):
                await self._drop(session)  # its state is unknown: never reuse it
                raise
            except BaseException:
                idle.append(session)
                raise
            idle.append(session)

    async def _node(self, session: _Session, text: str) -> ua.NodeId:
        """A node id from its text; ``nsu=<uri>;…`` resolved in the server's NamespaceArray."""
        if text.startswith("nsu="):
            uri, _, rest = text[4:].partition(";")
            if uri not in session.namespaces:
                try:
                    session.namespaces[uri] = await session.client.get_namespace_index(uri)
                except ValueError as exc:
                    raise ExecutionError(f"the OPC UA server has no namespace {uri!r}"
                                         ) from exc
            text = f"ns={session.namespaces[uri]};{rest}"
        try:
            return ua.NodeId.from_string(text)
        except (ValueError, ua.UaError) as exc:
            raise ExecutionError(f"{text!r} is not an OPC UA node id") from exc

    async def _request(self, url: str, timeout_s: float, work: Callable[[_Session, str], Any]
                       ) -> Any:
        """Run ``work(session, node text)`` for ``url``; asyncua's failures become _Lost."""
        endpoint, node = opcua_node_of(url)
        async with self._session(endpoint, timeout_s) as session:
            try:
                return await asyncio.wait_for(work(session, node), timeout=timeout_s)
            except (TimeoutError, ExecutionError, PermissionError):
                raise
            except ua.UaStatusCodeError as exc:
                if exc.code in (_S.BadSessionClosed, _S.BadSessionIdInvalid,
                                _S.BadConnectionClosed, _S.BadSecureChannelClosed,
                                _S.BadServerNotConnected, _S.BadCommunicationError):
                    raise _Lost(f"{exc!r}") from exc
                raise
            except (OSError, ConnectionError, ua.UaError) as exc:
                raise _Lost(f"{exc!r}") from exc

    # --- reads -----------------------------------------------------------------------

    async def read_text(self, url: str) -> str:
        """The value of a String variable (a status as JSON text)."""
        async def work(session: _Session, node: str) -> str:
            value = await session.client.get_node(await self._node(session, node)).read_value()
            return "" if value is None else str(value)

        return str(await self._guarded(url, work, "read"))

    async def call_text(self, url: str, args: list[ua.Variant]) -> str:
        """Call a method whose one output is a String (``events_since``) and return it."""
        async def work(session: _Session, node: str) -> str:
            m = await self._method(session, url, node)
            result = await self._call(session, m, args)
            result.StatusCode.check()
            return _output(result)

        return str(await self._guarded(url, work, "call"))

    async def _guarded(self, url: str, work: Callable[[_Session, str], Any], what: str
                       ) -> Any:
        try:
            return await self._request(url, self.timeout_s, work)
        except (TimeoutError, _Lost, PermissionError, ua.UaError) as exc:
            raise ExecutionError(f"cannot {what} {url} over OPC UA: {exc!r}") from exc

    # --- calls -----------------------------------------------------------------------

    async def _method(self, session: _Session, url: str, node: str) -> _Method:
        """The method's object, typed inputs and ``last_error`` node (read once per URL)."""
        found = self._methods.get(url)
        if found is not None:
            return found
        method = session.client.get_node(await self._node(session, node))
        parent = await method.get_parent()
        if parent is None:
            raise ExecutionError(f"the method at {url} belongs to no object")
        inputs: list[tuple[str, ua.VariantType]] = []
        with contextlib.suppress(ua.UaStatusCodeError):
            declared = await (await method.get_child("0:InputArguments")).read_value()
            for arg in declared or []:
                kind = ua.datatype_to_varianttype(arg.DataType)
                inputs.append((str(arg.Name), kind if isinstance(kind, ua.VariantType)
                               else ua.VariantType.String))
        last_error: ua.NodeId | None = None
        with contextlib.suppress(ua.UaStatusCodeError):
            name = ua.QualifiedName("last_error", method.nodeid.NamespaceIndex)
            last_error = (await parent.get_child(name)).nodeid
        found = _Method(parent.nodeid, method.nodeid, inputs, last_error)
        self._methods[url] = found
        return found

    async def _call(self, session: _Session, m: _Method, args: list[ua.Variant]
                    ) -> ua.CallMethodResult:
        request = ua.CallMethodRequest()
        request.ObjectId, request.MethodId, request.InputArguments = m.parent, m.method, args
        results = await session.client.uaclient.call([request])
        return results[0]

    async def call(self, url: str, params: dict[str, Any], request_id: str,
                   timeout_s: float | None = None) -> CallOutcome:
        """Call the functionality at ``url``; never raises for a refusal or a lost link."""
        timeout = timeout_s or self.timeout_s

        async def work(session: _Session, node: str) -> CallOutcome:
            m = await self._method(session, url, node)
            args, unknown = _arguments(m, params, request_id)
            if unknown:
                message = f"unknown parameter(s) {', '.join(unknown)} for the method at {url}"
                return _refused("parameter", False, message, None)
            result = await self._call(session, m, args)
            if result.StatusCode.is_good():
                return _answered(result)
            return await self._refusal(session, m, result.StatusCode, request_id)

        try:
            outcome: CallOutcome = await self._request(url, timeout, work)
        except TimeoutError as exc:
            return CallOutcome(False, None, None, "timeout", True,
                               f"no answer within {timeout:g} s ({exc!r})")
        except _Lost as exc:
            return CallOutcome(False, None, None, "connection", True, str(exc))
        except PermissionError as exc:
            return _refused("unauthorized", False, str(exc), None)
        except ua.UaError as exc:
            return CallOutcome(False, None, None, "connection", True, f"{exc!r}")
        return outcome

    async def _refusal(self, session: _Session, m: _Method, status: ua.StatusCode,
                       request_id: str) -> CallOutcome:
        """A Bad answer, with the reason the module's ``last_error`` gives for this call."""
        reason: dict[str, Any] | None = None
        if m.last_error is not None:
            with contextlib.suppress(ua.UaError, ValueError, TypeError):
                text = await session.client.get_node(m.last_error).read_value()
                data = json.loads(text) if text else None
                if isinstance(data, dict) and data.get("request_id") == request_id \
                        and isinstance(data.get("error"), dict):
                    reason = data["error"]
        name = status.name if hasattr(status, "name") else str(status)
        if reason is None:
            kind, retryable = _TYPE_OF_STATUS.get(status.value, ("plant", False))
            reason = {"type": kind, "retryable": retryable,
                      "message": f"the module refused the call: {name}"}
        return _refused(str(reason.get("type") or "plant"), bool(reason.get("retryable")),
                        str(reason.get("message") or name), reason)


def _refused(kind: str, retryable: bool, message: str, error: dict[str, Any] | None
             ) -> CallOutcome:
    body = {"error": error or {"type": kind, "message": message, "retryable": retryable}}
    return CallOutcome(False, HTTP_STATUS_OF_TYPE.get(kind, 400), body, kind, retryable,
                       message)


def _output(result: ua.CallMethodResult) -> str:
    """The method's one String output (``result``)."""
    out = result.OutputArguments[0] if result.OutputArguments else None
    value = out.Value if isinstance(out, ua.Variant) else out
    return "" if value is None else str(value)


def _answered(result: ua.CallMethodResult) -> CallOutcome:
    text = _output(result)
    try:
        body = json.loads(text) if text else {}
    except (TypeError, ValueError):
        body = {"text": str(text)[:500]}
    return CallOutcome(True, 200, body)


def _arguments(m: _Method, params: dict[str, Any], request_id: str
               ) -> tuple[list[ua.Variant], list[str]]:
    """``request_id`` then each declared parameter, typed; a missing one is Null."""
    names = [name for name, _ in m.inputs]
    unknown = sorted(k for k in params if k not in names or k == "request_id")
    args = []
    for name, kind in m.inputs:
        value = request_id if name == "request_id" else params.get(name)
        args.append(_variant(value, kind))
    return args, unknown


def _variant(value: Any, kind: ua.VariantType) -> ua.Variant:
    """``value`` as the declared type where it converts exactly; as it is otherwise (the
    plant then says what is wrong with it, as the REST service would)."""
    if value is None:
        return ua.Variant(None, ua.VariantType.Null)
    if isinstance(value, bool):
        return ua.Variant(value, ua.VariantType.Boolean)
    if isinstance(value, int | float) and kind in _NUMBER:
        return ua.Variant(float(value), kind)
    if isinstance(value, int) and kind in _INTEGER:
        return ua.Variant(value, kind)
    if isinstance(value, float) and kind in _INTEGER and value.is_integer():
        return ua.Variant(int(value), kind)
    if isinstance(value, str):
        return ua.Variant(value, ua.VariantType.String)
    if isinstance(value, int):
        return ua.Variant(value, ua.VariantType.Int64)
    if isinstance(value, float):
        return ua.Variant(value, ua.VariantType.Double)
    return ua.Variant(json.dumps(value), ua.VariantType.String)

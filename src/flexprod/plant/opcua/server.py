"""The plant's modules as OPC UA objects, served beside the REST control services.

:func:`serve_opcua` attaches an :class:`OpcUaPlantServer` to a control app: it starts and
stops with the app's lifespan, so it runs in the app's event loop, the one the simulator's
locks belong to. Every method goes through ``SimulatedPlant.call`` as the REST route does
(same checks, same errors, same idempotency store), and the address space is the contract
in docs/opcua.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
from collections.abc import AsyncIterator, Callable, Coroutine
from datetime import UTC
from typing import Any

from asyncua import Server, ua
from fastapi import FastAPI

from flexprod.errors import FlexprodError, ParameterError, PlantError
from flexprod.model.addresses import PLANT_OBJECT
from flexprod.model.description import FunctionalitySpec
from flexprod.plant.events import Event
from flexprod.plant.opcua.access import (
    PlantRuleset,
    TokenUserManager,
    caller,
    identity_tokens,
    method_role,
)
from flexprod.plant.opcua.arguments import (
    REQUEST_ID,
    check_size,
    params_of,
    plain,
    request_id_of,
    variant,
)
from flexprod.plant.opcua.concurrency import answer_calls_concurrently
from flexprod.plant.opcua.events import PlantEvents, events_body
from flexprod.plant.opcua.nodes import ModuleNodes, PlantNodes, add_module, add_plant
from flexprod.plant.opcua.refusals import call_result, refusal
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security.guard import DEFAULT_MAX_BODY, AccessConfig

__all__ = ["BUSY_AFTER_S", "ENDPOINT_PATH", "REFRESH_S", "OpcUaPlantServer", "namespace_uri",
           "serve_opcua"]

log = logging.getLogger("flexprod.plant.opcua")
audit = logging.getLogger("flexprod.audit")

#: the path of the endpoint URL: ``opc.tcp://{host}:{port}/flexprod/``
ENDPOINT_PATH = "/flexprod/"
#: how often (wall seconds) the variables are refreshed when no event comes (busy, clock)
REFRESH_S = 0.5
#: a call still running after this long (wall seconds) is shown busy right away
BUSY_AFTER_S = 0.05
#: connections at once, and how long one may stay without an activated session (seconds)
MAX_CONNECTIONS = 256
ACTIVATION_S = 10.0
#: how long a stop waits for the calls in flight (wall seconds)
STOP_WAIT_S = 5.0
_DENIED = ua.StatusCode(ua.UInt32(ua.StatusCodes.BadUserAccessDenied))
_NOT_HERE = ua.StatusCode(ua.UInt32(ua.StatusCodes.BadMethodInvalid))


def namespace_uri(plant_id: str) -> str:
    """The plant's namespace: ``urn:flexprod:plant:{plant id}``."""
    return f"urn:flexprod:plant:{plant_id}"


class OpcUaPlantServer:
    """An OPC UA server for the modules of ``plant`` (``modules``: only those)."""

    def __init__(self, plant: SimulatedPlant, *, host: str = "127.0.0.1", port: int = 4840,
                 modules: list[str] | None = None, access: AccessConfig | None = None) -> None:
        for m in modules or []:
            plant.module(m)  # unknown ids fail here, at start-up
        self.plant, self.host, self.port, self.access = plant, host, port, access
        self.modules = list(modules) if modules else plant.module_ids
        if PLANT_OBJECT in self.modules:
            raise PlantError(f"a module named {PLANT_OBJECT!r} would have the node id of the "
                             "plant object: OPC UA cannot serve it (rename the module)")
        self.namespace_uri = namespace_uri(plant.description.id)
        self.namespace_index: int | None = None
        self.server: Server | None = None
        self._modules: dict[str, ModuleNodes] = {}
        self._plant: PlantNodes | None = None
        self._events: PlantEvents | None = None
        self._written: dict[ua.NodeId, Any] = {}
        self._pump: asyncio.Task[None] | None = None
        self._calls: set[asyncio.Task[bool]] = set()

    @property
    def endpoint(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"opc.tcp://{host}:{self.port}{ENDPOINT_PATH}"

    async def start(self) -> None:
        """Build the address space and listen (a PlantError if the port is taken)."""
        self._modules, self._written = {}, {}  # a restart builds everything anew
        # security policy None is intended (docs/opcua.md); asyncua says so at every start
        logging.getLogger("asyncua.server.server").setLevel(logging.ERROR)
        server = Server(user_manager=self._user_manager())
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name(f"flexprod plant {self.plant.description.name}")
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity],
                                   permission_ruleset=PlantRuleset(self._open()))
        kinds = identity_tokens(self.access)
        if kinds is not None:
            server.set_identity_tokens(kinds)
        await server.set_application_uri(f"{self.namespace_uri}:server")
        ns = self.namespace_index = await server.register_namespace(self.namespace_uri)
        await self._build(server, ns)
        # bounds for clients that connect and never open a session, and for how many connect
        server.iserver.max_connections = MAX_CONNECTIONS
        server.iserver.max_pending_activation_seconds = ACTIVATION_S
        try:
            await server.start()
        except OSError as exc:
            with contextlib.suppress(Exception):
                await server.stop()
            raise PlantError(f"cannot listen on {self.host}:{self.port} for OPC UA: {exc}"
                             ) from exc
        self._calls = answer_calls_concurrently(server)
        self.server = server
        await self.refresh()
        self._pump = asyncio.create_task(self._follow_events(), name="flexprod-opcua-events")
        log.info("OPC UA server on %s", self.endpoint)

    async def stop(self) -> None:
        """Stop following events and listening."""
        if self._pump is not None:
            self._pump.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._pump
            self._pump = None
        if self._calls:  # calls in flight end (the plant finishes what it started)
            await asyncio.wait(set(self._calls), timeout=STOP_WAIT_S)
        if self.server is not None:
            await self.server.stop()
            self.server = None

    def _open(self) -> bool:
        return self.access is None or self.access.tokens is None

    def _user_manager(self) -> TokenUserManager | None:
        if self.access is None or self.access.tokens is None:
            return None
        return TokenUserManager(self.access.tokens, self.access.anonymous_read)

    async def _build(self, server: Server, ns: int) -> None:
        objects = server.nodes.objects
        for module_id in self.modules:
            mod = self.plant.module(module_id)
            self._modules[module_id] = await add_module(
                objects, ns, mod, functools.partial(self._method, module_id))
        self._plant = await add_plant(objects, ns, self._events_since)
        self._events = PlantEvents(server, ns)
        sources = {m: nodes.obj for m, nodes in self._modules.items()}
        await self._events.setup({**sources, "plant": self._plant.obj})

    # --- methods -----------------------------------------------------------------------

    def _method(self, module: str, func: FunctionalitySpec) -> Callable[..., Any]:
        async def run(parent: ua.NodeId, *args: ua.Variant) -> Any:
            # a method is called on its module's object, never through another object
            if parent != self._modules[module].obj.nodeid:
                return _NOT_HERE
            return await self._call(module, func, args)
        return run

    async def _call(self, module: str, func: FunctionalitySpec, args: tuple[Any, ...]
                    ) -> list[ua.Variant] | ua.StatusCode | ua.CallMethodResult:
        """One functionality call: the caller's role, then the plant, as REST does it."""
        who = caller()
        if who is None or not who.role.includes(method_role(module, func.name)):
            audit.warning("refused OPC UA call %s.%s by %s: role too low", module, func.name,
                          who)
            return _DENIED
        rid: str | None = None
        try:
            rid = request_id_of(args)  # first: a refusal names the call it refuses
            check_size(args, self.access.max_body if self.access else DEFAULT_MAX_BODY)
            body = await self._run(module, self.plant.call(
                module, func.name, params_of(func, args), idempotency_key=rid, by=str(who)))
        except FlexprodError as exc:
            _, reason = refusal(exc, rid)
            await self._write(self._modules[module].last_error, reason, ua.VariantType.String)
            await self.refresh(module)
            names = [REQUEST_ID, *(p.name for p in func.parameters)]
            return call_result(exc, names, len(args))
        # the module and every module the call changed (a transport changes the robot's
        # places and the module it serves): a status read right after the answer sees both
        for changed in dict.fromkeys([module, *(body.get("touched") or {})]):
            if changed in self._modules:
                await self.refresh(changed)
        return [ua.Variant(json.dumps(body), ua.VariantType.String)]

    async def _run(self, module: str, call: Coroutine[Any, Any, dict[str, Any]]
                   ) -> dict[str, Any]:
        """Run a call; one that lasts shows ``busy`` at once, not at the next refresh."""
        task = asyncio.ensure_future(call)
        done, _ = await asyncio.wait({task}, timeout=BUSY_AFTER_S)
        if not done:
            await self.refresh(module)
        return await task

    async def _events_since(self, parent: ua.NodeId, *args: ua.Variant
                            ) -> list[ua.Variant] | ua.StatusCode:
        """``GET /events`` as a method: since, last (0: all), module (empty: all), format."""
        who = caller()
        if who is None or not who.role.includes(method_role(None, "events_since")):
            return _DENIED
        try:
            since, last, module, fmt = _event_query(args)
        except ParameterError as exc:
            return refusal(exc, None)[0]
        found = self.plant.events.query(since, module or None, last or None)
        return [ua.Variant(events_body(found, fmt), ua.VariantType.String)]

    # --- keeping variables and events up to date ---------------------------------------

    async def _follow_events(self) -> None:
        """Emit every new plant event and refresh the variables (also when none comes)."""
        cursor = self.plant.events.last_seq
        while True:
            try:
                news = await self.plant.events.wait(cursor, REFRESH_S)
                for event in news:
                    await self._emit(event)
                    cursor = event.seq
                if not news and self.plant.events.last_seq < cursor:  # cannot shrink, but
                    cursor = self.plant.events.last_seq
                await self.refresh()
            except asyncio.CancelledError:
                raise
            except Exception:  # a bad event must not end the stream for the others
                log.exception("OPC UA event stream")
                await asyncio.sleep(REFRESH_S)

    async def _emit(self, event: Event) -> None:
        assert self._events is not None and self._plant is not None
        nodes = self._modules.get(event.module or "")
        await self._events.emit(event, nodes.obj if nodes else self._plant.obj)

    async def refresh(self, module: str | None = None) -> None:
        """Write the live values of one module (or all) and ``last_seq`` where they changed."""
        if self.server is None:
            return
        for m in [module] if module else self.modules:
            nodes = self._modules[m]
            status = self.plant.status(m)
            await self._write(nodes.busy, bool(status["busy"]), ua.VariantType.Boolean)
            await self._write(nodes.status, json.dumps(status), ua.VariantType.String)
            for name, (nid, kind) in nodes.vars.items():
                await self._write(nid, status["vars"].get(name), kind)
            for place, nid in nodes.places.items():
                await self._write(nid, status["places"].get(place) or "", ua.VariantType.String)
        if self._plant is not None:
            await self._write(self._plant.last_seq, self.plant.events.last_seq,
                              ua.VariantType.Int64)

    async def _write(self, nid: ua.NodeId, value: Any, kind: ua.VariantType) -> None:
        if self.server is None or self._written.get(nid, _UNSET) == value:
            return
        self._written[nid] = value
        now = ua.DateTime.now(UTC)  # historians and SCADA order values by it
        await self.server.write_attribute_value(nid, ua.DataValue(
            variant(value, kind), SourceTimestamp=now, ServerTimestamp=now))


_UNSET = object()


def _event_query(args: tuple[Any, ...]) -> tuple[int, int, str, str]:
    """The arguments of ``events_since``, checked as the REST query is."""
    values = [plain(a) for a in args] + [None] * (4 - len(args))
    if len(values) > 4:
        raise ParameterError("events_since takes 4 arguments: since, last, module, format")
    since, last, module, fmt = values[:4]
    since = 0 if since is None else since
    last = 0 if last is None else last
    for name, value, top in (("since", since, 2**63 - 1), ("last", last, 1000)):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= top:
            raise ParameterError(f"{name}: expected an integer 0..{top}", parameter=name)
    fmt = fmt or "json"
    if fmt not in ("json", "text"):
        raise ParameterError("format: expected json or text", parameter="format",
                             allowed=["json", "text"])
    return since, last, str(module or ""), fmt


def serve_opcua(app: FastAPI, plant: SimulatedPlant, *, host: str = "127.0.0.1",
                port: int = 4840, modules: list[str] | None = None,
                access: AccessConfig | None = None) -> OpcUaPlantServer:
    """Serve ``plant`` over OPC UA for as long as ``app`` (its control app) runs.

    The server starts after the app's own start-up and stops before its shutdown, in the
    app's event loop. ``modules``: only those modules get objects (as the app serves them);
    ``access``: the app's, so that the same tokens and roles hold (None: open, for tests).
    """
    opcua = OpcUaPlantServer(plant, host=host, port=port, modules=modules, access=access)
    previous = app.router.lifespan_context

    @contextlib.asynccontextmanager
    async def lifespan(application: Any) -> AsyncIterator[Any]:
        async with previous(application) as state:
            await opcua.start()
            try:
                yield state
            finally:
                await opcua.stop()

    app.router.lifespan_context = lifespan
    return opcua

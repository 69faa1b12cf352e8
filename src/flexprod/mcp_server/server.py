"""``flexprod mcp``: the plant for any MCP host, on the official ``mcp`` SDK (MCPServer).

Tools (none takes a URL; every one is a request to the MES with the caller's token, so the
MES's verifier, roles and audit trail apply as for any client):

    overview      modules, skills with parameters, materials, rules, the stock now
    understand    a task in words → the order as the plant reads it (or why not)
    plan          a task or an order → the verified plan, or the refusal and its reason
    submit        an order; unless this server was started with --approve auto it waits,
                  planned, for a person's approval (console, ``flexprod approve N``)
    order_status  an order's state, plan and result (``wait_s``: until it ends)
    plant_state   every module and workpiece now
    events        an order's events, or the plant's event log, from a point on

Resources: the AAS shells and submodels the agents read (``flexprod://aas/...``). Prompts:
the manager and operator agents' prompts for this plant and its live state. There is no tool
to approve an order: approving is a person's act, and a host's model must not do it.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator
from typing import Annotated, Any, Literal

from mcp.server.mcpserver import Context, MCPServer
from mcp.server.mcpserver.exceptions import ToolError
from mcp.types import ToolAnnotations
from pydantic import Field

from flexprod.mcp_server.audit import Audit
from flexprod.mcp_server.mes_link import MesLink, MesRefused
from flexprod.mcp_server.resources import list_aas_resources, register_resources
from flexprod.mcp_server.session import caller_of
from flexprod.mcp_server.summaries import order_brief, overview, plant_brief
from flexprod.mcp_server.twin_cache import TwinCache

__all__ = ["Approval", "PlantTools", "create_mcp_server"]

Approval = Literal["auto", "manual"]
_PLAN_TIMEOUT_S = 600.0
_READ = ToolAnnotations(read_only_hint=True, open_world_hint=False)
_SETTLED = ("awaiting_approval", "running", "waiting", "done", "failed", "refused", "held",
            "cancelled")

Task = Annotated[str | None, Field(description="what to produce, in plain words "
                                   "(e.g. 'produce a steel sheet with a hole')",
                                   max_length=16384)]
OrderData = Annotated[dict[str, Any] | None, Field(
    description="the order as data instead of words (its JSON Schema: the resource "
    "flexprod://orders/schema)")]
Workpiece = Annotated[str | None, Field(description="the workpiece to use (optional; "
                                        "overview lists the stock)", max_length=200)]
OrderId = Annotated[int, Field(ge=1, description="the order's number, as submit answered")]


def _body(task: str | None, order: dict[str, Any] | None, workpiece: str | None
          ) -> dict[str, Any]:
    if (task is None) == (order is None):
        raise ToolError("give either 'task' (words) or 'order' (data), not both or neither")
    body: dict[str, Any] = {"task": task} if task is not None else {"order": order}
    return body | ({"workpiece": workpiece} if workpiece else {})


class PlantTools:
    """The tools' behaviour, over one :class:`MesLink` (what the decorators in
    :func:`create_mcp_server` call)."""

    def __init__(self, link: MesLink, approval: Approval, audit: Audit) -> None:
        self.link, self.approval, self.audit = link, approval, audit
        self.twins = TwinCache(link)

    async def call(self, ctx: Context, tool: str, args: dict[str, Any], method: str,
                   path: str, *, audited: bool = True, **kwargs: Any) -> Any:
        """One MES request for a tool, audited with who asked and how it ended (a refusal
        always; ``audited=False``: the tool records its own outcome)."""
        caller = await caller_of(ctx, self.link)
        try:
            answer = await self.link.mes(method, path, token=caller.token, **kwargs)
        except MesRefused as exc:
            self.audit.record(tool, caller, args, "refused", str(exc))
            raise ToolError(str(exc)) from exc
        if audited:
            self.audit.record(tool, caller, args, "ok")
        return answer

    async def overview(self, ctx: Context) -> dict[str, Any]:
        caller = await caller_of(ctx, self.link)
        plant = await self.call(ctx, "overview", {}, "GET", "/plant")
        twin = await self.twins.twin(caller)
        return overview(twin.description, plant)

    async def plan(self, ctx: Context, tool: str, body: dict[str, Any]) -> dict[str, Any]:
        # a model behind the MES may take minutes to plan
        answer = await self.call(ctx, tool, body, "POST", "/plans", json=body,
                                 timeout=_PLAN_TIMEOUT_S)
        return answer if isinstance(answer, dict) else {"answer": answer}

    async def submit(self, ctx: Context, body: dict[str, Any]) -> dict[str, Any]:
        body = body | {"approval": self.approval}
        made = await self.call(ctx, "submit", body, "POST", "/orders", json=body, audited=False)
        caller = await caller_of(ctx, self.link)
        try:
            detail = await self._settled(int(made["id"]), caller.token)
        except MesRefused as exc:  # the order exists: the trail and the host must know it
            self.audit.record("submit", caller, body, "submitted", f"order {made['id']}: {exc}")
            raise ToolError(f"order {made['id']} was submitted, but its state could not be "
                            f"read: {exc}; follow it with order_status") from exc
        # the trail says what became of it: awaiting_approval, refused (and why), running …
        self.audit.record("submit", caller, body, str(detail.get("state")),
                          f"order {made['id']}" + (f": {detail['reason']}"
                                                   if detail.get("reason") else ""))
        out = order_brief(detail)
        if detail.get("state") == "awaiting_approval":
            out["next"] = (f"order {made['id']} is planned and waits for a person's approval "
                           f"(the MES's console, or `flexprod approve {made['id']}`); follow "
                           "it with order_status")
        elif detail.get("state") in ("received", "planned"):
            out["next"] = (f"order {made['id']} is still being planned; follow it with "
                           "order_status")
        return out

    async def _settled(self, order_id: int, token: str | None, timeout_s: float = 30.0
                       ) -> dict[str, Any]:
        """The order once it is planned (awaiting approval, running, waiting or ended)."""
        deadline, pause = time.monotonic() + timeout_s, 0.05
        while True:
            detail = await self.link.mes("GET", f"/orders/{order_id}", token=token)
            if detail.get("state") in _SETTLED or time.monotonic() > deadline:
                return dict(detail)
            await asyncio.sleep(pause)
            pause = min(1.0, pause * 2)  # a model may plan for minutes: ask less and less

    async def order_status(self, ctx: Context, order_id: int, wait_s: float | None
                           ) -> dict[str, Any]:
        params = {"wait_s": wait_s} if wait_s else None
        detail = await self.call(ctx, "order_status", {"order_id": order_id, "wait_s": wait_s},
                                 "GET", f"/orders/{order_id}", params=params,
                                 timeout=(wait_s or 0) + 30.0)
        return order_brief(detail)

    async def events(self, ctx: Context, order_id: int | None, since: int,
                     last: int | None) -> dict[str, Any]:
        args = {"order_id": order_id, "since": since, "last": last}
        if order_id is not None:
            got = await self.call(ctx, "events", args, "GET", f"/orders/{order_id}/events",
                                  params={"since": since})
            events = got.get("events", [])
            return {"order": order_id, "state": got.get("state"), "reason": got.get("reason"),
                    "events": events[-last:] if last else events}
        params = {"since": since} | ({"last": last} if last else {})
        plant_events = await self.call(ctx, "events", args, "GET", "/plant/events",
                                       params=params)
        return {"plant_events": plant_events}


def create_mcp_server(link: MesLink, *, approval: Approval = "manual",
                      audit: Audit | None = None) -> MCPServer:
    """The MCP server of the MES at ``link``; ``approval="auto"`` lets submitted orders run
    once planned (the default makes each wait for a person)."""
    tools = PlantTools(link, approval, audit or Audit())
    listed: list[int] = []  # whether the AAS resources were listed

    @contextlib.asynccontextmanager
    async def lifespan(server: MCPServer) -> AsyncIterator[dict[str, Any]]:
        if not listed:  # once per process (over HTTP every session enters it)
            listed.append(1)
            await list_aas_resources(server, tools)
        yield {}

    server: MCPServer = MCPServer(
        name="flexprod", title="flexprod plant", lifespan=lifespan, log_level="WARNING",
        instructions="A modular production plant run by flexprod's MES. Start with overview; "
        "plan a task before you submit it; submitted orders run only after a person approves "
        "them (unless the server says otherwise); follow them with order_status.")
    _register_tools(server, tools)
    register_resources(server, tools)
    return server


def _register_tools(server: MCPServer, tools: PlantTools) -> None:
    """The seven tools; what each answers is :class:`PlantTools`'s."""

    @server.tool(annotations=_READ)
    async def overview(ctx: Context) -> dict[str, Any]:
        """The plant: modules and their skills (with parameters, units, ranges), materials,
        shapes, features, checks, the process rules, and the stock now."""
        return await tools.overview(ctx)

    @server.tool(annotations=_READ)
    async def understand(ctx: Context, task: Task) -> dict[str, Any]:
        """How the plant reads a task: the order (products, material, features, quantity), or
        why it cannot be made here."""
        if task is None:
            raise ToolError("give the task in words")
        answer = await tools.plan(ctx, "understand", {"task": task})
        return {k: answer.get(k) for k in ("outcome", "order", "reason", "kind")}

    @server.tool(annotations=_READ)
    async def plan(ctx: Context, task: Task = None, order: OrderData = None,
                   workpiece: Workpiece = None) -> dict[str, Any]:
        """The verified plan (skill steps per workpiece) the manager would make now, or the
        refusal and its reason. Nothing is ordered, claimed or run."""
        return await tools.plan(ctx, "plan", _body(task, order, workpiece))

    @server.tool(annotations=ToolAnnotations(read_only_hint=False, destructive_hint=False,
                                             idempotent_hint=False, open_world_hint=False))
    async def submit(ctx: Context, task: Task = None, order: OrderData = None,
                     workpiece: Workpiece = None) -> dict[str, Any]:
        """Order it. The MES plans and verifies it; then it waits for a person's approval
        (unless this server runs with --approve auto) and runs. Answers the order's number,
        state and plan."""
        return await tools.submit(ctx, _body(task, order, workpiece))

    @server.tool(annotations=_READ)
    async def order_status(ctx: Context, order_id: OrderId, wait_s: Annotated[
            float | None, Field(gt=0, le=600, description="wait until the order has ended, "
                                "at most this many seconds")] = None) -> dict[str, Any]:
        """An order's state, reason, steps and result (the products and where they are)."""
        return await tools.order_status(ctx, order_id, wait_s)

    @server.tool(annotations=_READ)
    async def plant_state(ctx: Context) -> dict[str, Any]:
        """Every module now (busy, state variables, what is at each place) and every
        workpiece with where it is."""
        return plant_brief(await tools.call(ctx, "plant_state", {}, "GET", "/plant"))

    @server.tool(annotations=_READ)
    async def events(ctx: Context, order_id: Annotated[int | None, Field(
            ge=1, description="this order's events; without it, the plant's event log")] = None,
            since: Annotated[int, Field(ge=0, description="only events after this number")]
            = 0, last: Annotated[int | None, Field(ge=1, le=1000, description="only the "
                                                   "last N")] = None) -> dict[str, Any]:
        """What happened: an order's events (planning, approval, steps, calls), or the
        plant's events in the paper's log form."""
        return await tools.events(ctx, order_id, since, last)



"""The MCP resources and prompts: the AAS shells and submodels the agents read, the order
schema, and the manager and operator agents' prompts.

Each shell and submodel is ``flexprod://aas/shells/{id}`` / ``flexprod://aas/submodels/{id}``
(the id base64url-encoded, as the AAS API puts it in a path), read from the AAS server the
MES names; ``flexprod://aas/index`` lists them all. Listed resources are read with the
server's own token (a caller's was checked before); templates and prompts with the caller's.
"""

from __future__ import annotations

import json
import logging
import re
from typing import TYPE_CHECKING, Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp.server.mcpserver.exceptions import ResourceError
from mcp.server.mcpserver.resources import FunctionResource
from mcp.shared.exceptions import MCPError
from mcp.types import INTERNAL_ERROR, INVALID_PARAMS
from pydantic import Field

from flexprod.mcp_server.mes_link import MesLink, MesRefused
from flexprod.mcp_server.redact import control_origins, without_plant_urls
from flexprod.mcp_server.session import Caller, caller_of
from flexprod.mcp_server.summaries import live_state
from flexprod.twin.ids import b64url_encode

if TYPE_CHECKING:
    from flexprod.mcp_server.server import PlantTools

__all__ = ["aas_index", "list_aas_resources", "register_resources"]

log = logging.getLogger(__name__)
_JSON = "application/json"
_B64URL = re.compile(r"[A-Za-z0-9_-]{1,2000}")
_OWN = Caller(None, None)  # the server's own token (listed resources)


async def aas_index(link: MesLink, token: str | None = None) -> list[dict[str, Any]]:
    """Every shell and submodel of the AAS server: kind, id, idShort, semanticId, its URI."""
    out = []
    for kind, path in (("shell", "/shells"), ("submodel", "/submodels")):
        for item in await link.aas_list(path, token=token):
            ident = str(item.get("id", ""))
            semantic = ((item.get("semanticId") or {}).get("keys") or [{}])[0].get("value")
            out.append({"kind": kind, "id": ident, "idShort": item.get("idShort"),
                        "semanticId": semantic,
                        "uri": f"flexprod://aas/{path[1:]}/{b64url_encode(ident)}"})
    return out


def _text(data: Any) -> str:
    return json.dumps(data, indent=1, ensure_ascii=False)


async def _read(tools: PlantTools, path: str, caller: Caller) -> str:
    """An AAS object as JSON, without the control services' addresses (:mod:`.redact`)."""
    try:
        text = _text(await tools.link.aas(path, token=caller.token))
        twin = await tools.twins.twin(caller)
    except MesRefused as exc:
        raise ResourceError(str(exc)) from exc
    return without_plant_urls(text, control_origins(twin))


def _path_id(value: str) -> str:
    """A template's id (base64url, as the AAS API takes it): nothing else reaches a path."""
    if not _B64URL.fullmatch(value):
        raise ResourceError(f"{value[:80]!r} is not an AAS id in base64url (A-Z a-z 0-9 - _)")
    return value


async def list_aas_resources(server: MCPServer, tools: PlantTools) -> int:
    """Add every shell and submodel as a listed resource (read with the server's own token);
    how many. The templates still reach any of them if this fails."""
    try:
        index = await aas_index(tools.link)
    except MesRefused as exc:
        log.warning("the AAS shells and submodels are not listed: %s", exc)
        return 0
    for item in index:
        path = item["uri"].removeprefix("flexprod://aas")

        async def read(path: str = path) -> str:
            return await _read(tools, path, _OWN)

        name = f"{item['kind']} {item['idShort'] or item['id']}"
        server.add_resource(FunctionResource(
            uri=item["uri"], name=name, description=f"AAS {item['kind']} {item['id']}",
            mime_type=_JSON, fn=read))
    return len(index)


def register_resources(server: MCPServer, tools: PlantTools) -> None:
    """The resource templates, the index and the order schema, and the two prompts."""
    link = tools.link

    @server.resource("flexprod://aas/index", mime_type=_JSON, name="AAS index")
    async def index() -> str:
        """Every AAS shell and submodel of the plant with its resource URI."""
        try:
            return _text(await aas_index(link))
        except MesRefused as exc:
            raise ResourceError(str(exc)) from exc

    @server.resource("flexprod://aas/shells/{shell}", mime_type=_JSON, name="AAS shell")
    async def shell(shell: str, ctx: Context) -> str:
        """An Asset Administration Shell (its id base64url-encoded)."""
        return await _read(tools, f"/shells/{_path_id(shell)}", await caller_of(ctx, link))

    @server.resource("flexprod://aas/submodels/{submodel}", mime_type=_JSON,
                     name="AAS submodel")
    async def submodel(submodel: str, ctx: Context) -> str:
        """A submodel (its id base64url-encoded): skills, functionalities, technical data."""
        return await _read(tools, f"/submodels/{_path_id(submodel)}",
                           await caller_of(ctx, link))

    @server.resource("flexprod://orders/schema", mime_type=_JSON, name="order schema")
    async def order_schema() -> str:
        """The JSON Schema of an order for this plant (what submit and plan take as data)."""
        try:
            return _text(await link.mes("GET", "/orders/schema"))
        except MesRefused as exc:
            raise ResourceError(str(exc)) from exc

    _register_prompts(server, tools)


def _bad_argument(message: str) -> MCPError:
    """A prompt's refusal that reaches the client with its reason (the SDK hides others)."""
    return MCPError(code=INVALID_PARAMS, message=message)


def _register_prompts(server: MCPServer, tools: PlantTools) -> None:
    from flexprod.agents.prompts import manager_prompt, operator_prompt
    from flexprod.agents.types import SkillStep

    async def twin_and_state(ctx: Context) -> tuple[Any, Any, list[str]]:
        caller = await caller_of(ctx, tools.link)
        try:
            plant = await tools.link.mes("GET", "/plant", token=caller.token)
            twin = await tools.twins.twin(caller)
        except MesRefused as exc:
            raise MCPError(code=INTERNAL_ERROR, message=str(exc)) from exc
        return twin, live_state(plant), control_origins(twin)

    @server.prompt(name="manager", title="Manager agent")
    async def manager(ctx: Context, task: Annotated[str, Field(
            description="what to produce, in plain words", max_length=16384)]) -> str:
        """The manager agent's prompt for a task on this plant now (the paper's Table 2)."""
        twin, state, origins = await twin_and_state(ctx)
        return without_plant_urls(manager_prompt(twin, task, state), origins)

    @server.prompt(name="operator", title="Operator agent")
    async def operator(ctx: Context, module: Annotated[str, Field(
            description="the module, e.g. cnc_1", max_length=200)], skill: Annotated[str, Field(
            description="its skill, e.g. M1", max_length=200)], params: Annotated[str, Field(
            description="the skill's parameters as a JSON object", max_length=16384)] = "{}"
            ) -> str:
        """An operator agent's prompt for one skill step (the paper's Table 3); the control
        services' addresses are shown as ``<plant>``."""
        twin, state, origins = await twin_and_state(ctx)
        mod = twin.description.module(module)
        if mod is None or mod.skill(skill) is None:
            skills = ", ".join(f"{m.id}/{s.id}" for m in twin.description.modules
                               for s in m.skills)
            raise _bad_argument(f"no skill {skill[:40]!r} on module {module[:40]!r} "
                                f"(skills: {skills})")
        try:
            values = json.loads(params, parse_constant=_no_constant)
        except ValueError as exc:
            raise _bad_argument(f"params is not a JSON object: {exc}") from exc
        if not isinstance(values, dict):
            raise _bad_argument("params is not a JSON object")
        step = SkillStep(skill=skill, module=module, params=values)
        return without_plant_urls(operator_prompt(twin, step, state), origins)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")

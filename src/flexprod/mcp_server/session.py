"""Who calls a tool: over HTTP the token the guard checked for this request, over stdio the
process's own token (``FLEXPROD_TOKEN`` or the one the MES published), named by the MES."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mcp.server.mcpserver import Context

from flexprod.mcp_server.mes_link import MesLink

__all__ = ["Caller", "caller_of"]


@dataclass(frozen=True)
class Caller:
    """The caller's token to pass on (None: the process's own) and who it names."""

    token: str | None
    who: str | None  # "name (role)", as the audit trail writes it


def _request_state(ctx: Context) -> dict[str, Any] | None:
    """The HTTP request's scope state (set by the guard), or None over stdio."""
    try:
        request = ctx.request_context.request
    except ValueError:  # no request at all (a direct call in a test)
        return None
    scope = getattr(request, "scope", None)
    return scope.get("state") if isinstance(scope, dict) else None


async def caller_of(ctx: Context, link: MesLink) -> Caller:
    """The caller of this tool call."""
    state = _request_state(ctx)
    if state is not None and state.get("token"):
        principal = state.get("principal")
        return Caller(str(state["token"]), str(principal) if principal is not None else None)
    return Caller(None, await link.whoami())

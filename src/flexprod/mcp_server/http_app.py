"""The MCP server over streamable HTTP, behind flexprod's guard.

The guard checks the Host (DNS rebinding), the bearer token and the body as in front of
every flexprod service; a request without a valid token never reaches the MCP session. The
token it checked is passed on with each tool's request to the MES, so the MES applies that
token's role and records it.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

from mcp.server.mcpserver import MCPServer
from mcp.server.transport_security import TransportSecuritySettings
from starlette.applications import Starlette
from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from flexprod.security.guard import AccessConfig, install_guard
from flexprod.security.policies import mcp_policy

__all__ = ["MCP_PATH", "SessionOwners", "mcp_http_app"]

MCP_PATH = "/mcp"
_SESSION_HEADER = "mcp-session-id"


class SessionOwners:
    """An MCP session belongs to the token that opened it: another token naming its id (to
    use it or end it) is answered as if the session did not exist.

    It runs inside the guard, which has checked the token and put it in the scope.
    """

    def __init__(self, app: ASGIApp, keep: int = 10_000) -> None:
        self.app, self.keep = app, keep
        self.owners: OrderedDict[str, str] = OrderedDict()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        token = str((scope.get("state") or {}).get("token") or "")
        owner = hashlib.sha256(token.encode()).hexdigest()
        session = Headers(scope=scope).get(_SESSION_HEADER)
        if session is not None and self.owners.get(session, owner) != owner:
            refusal = JSONResponse({"error": {"type": "not_found", "message":
                                              "no such MCP session for this token"}}, 404)
            await refusal(scope, receive, send)
            return

        async def remembering(message: Message) -> None:
            if message["type"] == "http.response.start":
                for name, value in message.get("headers", []):
                    if name.lower() == _SESSION_HEADER.encode():
                        self._own(value.decode("latin-1"), owner)
            await send(message)

        await self.app(scope, receive, remembering)

    def _own(self, session: str, owner: str) -> None:
        self.owners.setdefault(session, owner)
        while len(self.owners) > self.keep:  # sessions end; their ids are not kept forever
            self.owners.popitem(last=False)


def mcp_http_app(server: MCPServer, access: AccessConfig, host: str = "127.0.0.1"
                 ) -> Starlette:
    """The streamable HTTP app of ``server`` at :data:`MCP_PATH`, guarded by ``access``."""
    # the guard checks the Host against the service's own allowlist (--allow-host), so the
    # SDK's fixed list of loopback names is not asked a second time
    app = server.streamable_http_app(
        streamable_http_path=MCP_PATH, host=host,
        transport_security=TransportSecuritySettings(enable_dns_rebinding_protection=False))
    app.add_middleware(SessionOwners)  # inside the guard (added later, so outside it)
    install_guard(app, access, mcp_policy)
    return app

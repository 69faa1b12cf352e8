"""The MCP server over streamable HTTP, behind flexprod's guard.

The guard checks the Host (DNS rebinding), the bearer token and the body as in front of
every flexprod service; a request without a valid token never reaches the MCP session. The
token it checked is passed on with each tool's request to the MES, so the MES applies that
token's role and records it.
"""

from __future__ import annotations

from mcp.server.mcpserver import MCPServer
from mcp.server.transport_security import TransportSecuritySettings
from starlette.applications import Starlette

from flexprod.security.guard import AccessConfig, install_guard
from flexprod.security.policies import mcp_policy

__all__ = ["MCP_PATH", "mcp_http_app"]

MCP_PATH = "/mcp"


def mcp_http_app(server: MCPServer, access: AccessConfig, host: str = "127.0.0.1"
                 ) -> Starlette:
    """The streamable HTTP app of ``server`` at :data:`MCP_PATH`, guarded by ``access``."""
    # the guard checks the Host against the service's own allowlist (--allow-host), so the
    # SDK's fixed list of loopback names is not asked a second time
    app = server.streamable_http_app(
        streamable_http_path=MCP_PATH, host=host,
        transport_security=TransportSecuritySettings(enable_dns_rebinding_protection=False))
    install_guard(app, access, mcp_policy)
    return app

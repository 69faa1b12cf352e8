"""A running system for the MCP tests, and the SDK's own client over stdio and HTTP."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import httpx
import httpx2
import yaml
from mcp.client.session import ClientSession
from mcp.client.stdio import StdioServerParameters, stdio_client
from mcp.client.streamable_http import streamable_http_client

from flexprod.mcp_server.audit import Audit
from flexprod.mcp_server.http_app import MCP_PATH, mcp_http_app
from flexprod.mcp_server.mes_link import MesLink
from flexprod.mcp_server.server import create_mcp_server
from flexprod.security.startup import ServiceAccess, service_access
from flexprod.stack import ServerThread, Stack

TASK = "produce a steel sheet with a hole"
ADMIN = "admin-token-of-the-mcp-tests"
OPERATOR = "operator-token-of-the-mcp-tests"
VIEWER = "viewer-token-of-the-mcp-tests"
REQUESTER = "requester-token-of-the-mcp-tests"


@contextlib.contextmanager
def running_stack(folder: Path) -> Iterator[Stack]:
    """The whole system on loopback, with named tokens (an admin, an operator, a viewer, a
    requester: the role for agents)."""
    tokens = folder / "tokens.yaml"
    tokens.write_text(yaml.safe_dump({"tokens": [
        {"name": "ann", "role": "admin", "token": ADMIN},
        {"name": "olga", "role": "operator", "token": OPERATOR},
        {"name": "vic", "role": "viewer", "token": VIEWER},
        {"name": "claude", "role": "requester", "token": REQUESTER}]}))
    tokens.chmod(0o600)
    access = service_access(tokens_file=tokens, internal=True)
    with Stack(time_scale="instant", access=access) as stack:
        yield stack


@contextlib.contextmanager
def mcp_over_http(stack: Stack, approval: str = "manual", audit: Audit | None = None
                  ) -> Iterator[str]:
    """The MCP server of ``stack``'s MES over streamable HTTP (a thread); its /mcp URL."""
    assert stack.urls is not None
    access: ServiceAccess = stack.access
    # the server's own token (FLEXPROD_TOKEN in a deployment) lists the AAS resources;
    # each tool call goes on with its caller's
    link = MesLink(stack.urls.mes_url, token=ADMIN)
    server = create_mcp_server(link, approval=approval, audit=audit)  # type: ignore[arg-type]
    thread = ServerThread(mcp_http_app(server, access.access), name="MCP server").start()
    try:
        yield thread.url + MCP_PATH
    finally:
        thread.stop()


@contextlib.asynccontextmanager
async def http_session(url: str, token: str | None) -> AsyncIterator[ClientSession]:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    async with httpx2.AsyncClient(headers=headers, timeout=60.0) as client, \
            streamable_http_client(url, http_client=client) as (read, write), \
            ClientSession(read, write) as session:
        await session.initialize()
        yield session


@contextlib.asynccontextmanager
async def stdio_session(args: list[str], env: dict[str, str], errlog: Path
                        ) -> AsyncIterator[ClientSession]:
    """``flexprod mcp ARGS`` started by the SDK's stdio client, as an MCP host starts it."""
    params = StdioServerParameters(
        command=sys.executable, args=["-m", "flexprod", "mcp", *args],
        env={"FLEXPROD_RUNTIME_DIR": os.environ["FLEXPROD_RUNTIME_DIR"], **env})
    with errlog.open("w") as err:
        async with stdio_client(params, errlog=err) as (read, write), \
                ClientSession(read, write) as session:
            await session.initialize()
            yield session


def result_of(result: Any) -> dict[str, Any]:
    """A tool's structured answer (the SDK's CallToolResult), or fail with its error text."""
    text = " ".join(getattr(c, "text", "") for c in result.content)
    assert not result.is_error, text
    if result.structured_content is not None:
        return dict(result.structured_content)
    return dict(json.loads(text))


def error_of(result: Any) -> str:
    assert result.is_error, result
    return " ".join(getattr(c, "text", "") for c in result.content)


def approve(stack: Stack, order_id: int) -> dict[str, Any]:
    """A person approves the order on the MES (not through MCP: there is no such tool)."""
    assert stack.urls is not None
    resp = httpx.post(f"{stack.urls.mes_url}/orders/{order_id}/approve",
                      headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30)
    assert resp.status_code == 200, resp.text
    return dict(resp.json())

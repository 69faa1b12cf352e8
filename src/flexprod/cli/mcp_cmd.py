"""``flexprod mcp``: the plant for MCP hosts (Claude Desktop, IDEs, agent frameworks).

Over stdio (the default, what a host starts) or streamable HTTP (``--http``). With ``--mes``
it serves a running MES; without, it starts the whole system on loopback first (as
``flexprod serve`` does), so a host's configuration needs nothing else. stdout is the MCP
channel over stdio: everything for people goes to stderr.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from flexprod.cli.access_cmd import AllowHostOpt, TokensOpt, start_access
from flexprod.cli.common import (
    check_time_scale,
    err_console,
    fail,
    listen,
    serve_app,
    usage_error,
)
from flexprod.errors import FlexprodError

if TYPE_CHECKING:
    from flexprod.mcp_server.mes_link import MesLink
    from flexprod.security.startup import ServiceAccess

__all__ = ["register"]


def _say(text: str) -> None:
    err_console.print(text, highlight=False, markup=False)


def _own_stack(plant: Path | None, time_scale: str, agent: str | None, db: Path | None,
               access: ServiceAccess) -> tuple[str, object]:
    """Start plant, AAS server and MES on loopback: (the MES's URL, the stack to stop)."""
    from flexprod.stack import Stack

    stack = Stack(plant=plant, time_scale=time_scale, agent=agent, db=db, access=access)
    urls = stack.start()
    _say(f"flexprod MCP: started plant {urls.control_url}, AAS {urls.aas_url}, "
         f"MES {urls.mes_url}")
    _say(f"approve orders on {urls.mes_url}/console/ (flexprod console --mes {urls.mes_url} "
         f"signs you in) or with: flexprod approve N --mes {urls.mes_url}")
    return urls.mes_url, stack


def _check_known(mes: str) -> None:
    """Over HTTP with ``--mes``, the tokens this server accepts must be the MES's: its own
    token (``FLEXPROD_TOKEN``) is asked for at start, else every tool call would be a 401."""
    import httpx

    from flexprod.security.client import BearerAuth

    try:
        resp = httpx.get(f"{mes.rstrip('/')}/whoami", auth=BearerAuth(), timeout=10.0)
    except httpx.HTTPError as exc:
        fail(f"cannot reach the MES at {mes}: {exc}")
    if resp.status_code in (401, 403):
        import os

        if not os.environ.get("FLEXPROD_TOKEN"):
            fail(f"the MCP server needs a token of its own that the MES at {mes} knows (it "
                 "lists the AAS resources with it): set FLEXPROD_TOKEN, for example to a "
                 "viewer's token of the MES's tokens file; --tokens is who may call it")
        fail(f"the MES at {mes} does not accept this server's token (FLEXPROD_TOKEN): give "
             "the MCP server a token of that MES, and --tokens the MES's tokens file")
    if resp.status_code != 200:
        fail(f"{mes} answered GET /whoami with {resp.status_code}: is it a flexprod MES?")


def _audit_to_stderr() -> None:
    """One plain line per tool call on stderr (an MCP host keeps it in the server's log)."""
    import logging
    import sys

    log = logging.getLogger("flexprod.audit")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False


def _host_gone() -> None:
    """The host closed its end of stdio (it quit or was killed): the session is over, which
    is no error. stdout goes to /dev/null so the interpreter's last flush is quiet too."""
    import os
    import sys

    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    _say("flexprod MCP: the host closed the connection")


def _serve(link: MesLink, approval: Literal["auto", "manual"], audit: Path | None,
           http: bool, host: str, port: int, access: ServiceAccess | None) -> None:
    import anyio

    from flexprod.mcp_server.audit import Audit
    from flexprod.mcp_server.http_app import MCP_PATH, mcp_http_app
    from flexprod.mcp_server.server import create_mcp_server

    server = create_mcp_server(link, approval=approval, audit=Audit(audit))
    _audit_to_stderr()
    if not http:
        try:
            anyio.run(server.run_stdio_async)
        except* (BrokenPipeError, ConnectionResetError):
            _host_gone()
        return
    assert access is not None
    sock = listen(host, port, "MCP server")
    where = sock.getsockname()
    _say(f"flexprod MCP: streamable HTTP on http://{host}:{where[1]}{MCP_PATH} "
         f"(Authorization: Bearer TOKEN; tokens from {access.source})")
    serve_app(mcp_http_app(server, access.access, host), sock)


def register(app: typer.Typer) -> None:
    """Add ``flexprod mcp``."""

    @app.command()
    def mcp(
        mes: Annotated[str | None, typer.Option(
            "--mes", envvar="FLEXPROD_MES", help="a running MES (default: start the whole "
            "system on loopback first)")] = None,
        http: Annotated[bool, typer.Option(
            "--http", help="serve streamable HTTP at /mcp instead of stdio")] = False,
        host: Annotated[str, typer.Option(help="with --http: interface to listen on")] =
        "127.0.0.1",
        port: Annotated[int, typer.Option(help="with --http: TCP port")] = 8765,
        approve: Annotated[str, typer.Option(
            "--approve", help="manual: a submitted order waits, planned, for a person's "
            "approval; auto: it runs once planned")] = "manual",
        audit: Annotated[Path | None, typer.Option(
            "--audit", help="also append each tool call (who, what, outcome) to this "
            "JSON-lines file")] = None,
        plant: Annotated[Path | None, typer.Option(
            help="without --mes: the plant description file")] = None,
        time_scale: Annotated[str, typer.Option(
            "--time-scale", callback=check_time_scale,
            help="without --mes: instant, realtime or a speed factor")] = "100",
        agent: Annotated[str | None, typer.Option(
            "--agent", help="without --mes: agent backend (planner, openai:MODEL, "
            "llamacpp:PATH.gguf)")] = None,
        db: Annotated[Path | None, typer.Option(
            "--db", help="without --mes: the MES's SQLite file (default: a temporary one)")]
        = None,
        tokens: TokensOpt = None,
        allow_host: AllowHostOpt = None,
    ) -> None:
        """Serve the plant to an MCP host: tools to plan, order and follow orders, the AAS as
        resources, the agents' prompts."""
        from flexprod.mcp_server.mes_link import MesLink

        if approve not in ("auto", "manual"):
            usage_error(f"--approve must be manual or auto, not {approve!r}")
        approval: Literal["auto", "manual"] = "auto" if approve == "auto" else "manual"
        stack = None
        try:
            access = start_access(tokens, host, allow_host, None, internal=mes is None)
            if mes is None:
                mes, stack = _own_stack(plant, time_scale, agent, db, access)
            elif http and access.generated is not None:
                fail("with --mes and --http, give the MES's tokens (--tokens FILE or "
                     "FLEXPROD_TOKEN): the MCP server accepts the tokens the MES knows")
            elif http:
                _check_known(mes)
            # the server's own token (resources it lists); over HTTP each tool call goes on
            # with its caller's. A running MES: FLEXPROD_TOKEN or the one it published
            token = (access.generated or access.internal) if stack is not None else None
            _serve(MesLink(mes, token=token), approval, audit, http, host, port,
                   access if http else None)
        except FlexprodError as exc:
            fail(exc)
        except KeyboardInterrupt:
            pass
        finally:
            if stack is not None:
                stack.stop()  # type: ignore[attr-defined]

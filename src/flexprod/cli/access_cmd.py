"""Security options the serving commands share, the start-up message, ``flexprod token``."""

from __future__ import annotations

import socket
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from flexprod.cli.common import EXIT_ERROR, SafeConsole, console, fail, serve_app
from flexprod.errors import FlexprodError

if TYPE_CHECKING:  # the security layer is imported when a command serves (--help stays fast)
    from flexprod.security.startup import ServiceAccess

__all__ = ["AllowHostOpt", "AnonymousReadOpt", "ControlHostOpt", "CorsOpt", "TokensOpt",
           "local_url", "register", "serve_published", "show_access", "show_console",
           "start_access"]

TokensOpt = Annotated[Path | None, typer.Option(
    "--tokens", help="named tokens with roles (YAML, mode 600; also FLEXPROD_TOKENS_FILE); "
    "default: FLEXPROD_TOKEN, else a token generated for this start")]
AllowHostOpt = Annotated[list[str] | None, typer.Option(
    "--allow-host", help="a Host name the services answer besides loopback and the bound "
    "address (repeatable; '*' behind a proxy that checks it)")]
CorsOpt = Annotated[list[str] | None, typer.Option(
    "--cors-origin", help="a web origin allowed to call from a browser (repeatable; "
    "default: none)")]
AnonymousReadOpt = Annotated[bool, typer.Option(
    "--aas-anonymous-read", help="AAS clients may read the twin without a token (invoking "
    "still needs an operator)")]
ControlHostOpt = Annotated[list[str] | None, typer.Option(
    "--control-host", help="HOST or HOST:PORT the twin's functionality URLs may point at "
    "(repeatable; default: FLEXPROD_CONTROL_HOSTS, else the AAS server's host)")]


def start_access(tokens: Path | None, host: str, allow_host: list[str] | None,
                 cors_origin: list[str] | None, *, internal: bool = False) -> ServiceAccess:
    """The access of one start, or exit 1 with the reason (a tokens file others can read)."""
    from flexprod.security.startup import service_access

    try:
        return service_access(tokens_file=tokens, bind_host=host, allow_hosts=allow_host or (),
                              cors_origins=cors_origin or (), internal=internal)
    except FlexprodError as exc:
        fail(exc)


def local_url(host: str, port: int) -> str:
    """The URL this user's clients reach a service bound to ``host`` at."""
    if host in ("", "0.0.0.0", "::"):
        host = "127.0.0.1"
    return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"


def serve_published(app: Any, sock: socket.socket, access: ServiceAccess, service: str,
                    host: str, port: int, also: list[str] | None = None) -> None:
    """Serve ``app`` with its token published for this user's clients until Ctrl-C or
    SIGTERM; the token file goes with the service. ``also``: more addresses of the same
    service with the same token (its OPC UA endpoint)."""
    access.publish(service, [local_url(host, port), *(also or [])])
    show_access(access)
    try:
        serve_app(app, sock)
    finally:
        access.close()


def show_access(access: ServiceAccess, out: SafeConsole = console) -> None:
    """Say where the token is and how to use it (not the token itself; the console's login
    link, :func:`show_console`, is the one line that carries it)."""
    if access.published is not None:
        out.print(f"token      generated for this start, in {access.published.path} (only "
                  "you can read it);\n           your flexprod commands find it there; "
                  "for curl: -H \"Authorization: Bearer $(flexprod token URL)\"",
                  highlight=False, markup=False)
    else:
        out.print(f"token      from {access.source}", highlight=False, markup=False)


def show_console(mes_url: str, access: ServiceAccess, out: SafeConsole = console) -> None:
    """The web console's address. The token is never printed (output ends up in logs):
    ``flexprod console`` opens the console signed in, on the user's own request, as
    ``flexprod token`` prints the token."""
    hint = "  (flexprod console --mes URL opens it signed in)" if access.generated else ""
    out.print(f"console    {mes_url}/console/{hint}", highlight=False, markup=False)


def register(app: typer.Typer) -> None:
    """Add ``flexprod token``."""

    @app.command()
    def token(url: Annotated[str, typer.Argument(help="a service's URL")] =
              "http://127.0.0.1:5030") -> None:
        """Print the token a running service of yours generated (for curl and scripts)."""
        from flexprod.security.runtime import runtime_dir, token_for

        found = token_for(url)
        if found is None:
            fail(f"no running flexprod service of yours published a token for {url} (in "
                 f"{runtime_dir()}); a service started with FLEXPROD_TOKEN or --tokens uses "
                 "those", EXIT_ERROR)
        typer.echo(found)

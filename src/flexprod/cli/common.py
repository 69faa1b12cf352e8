"""Shared CLI helpers: the console, exit codes, error reporting."""

from __future__ import annotations

import errno
import json
import socket
import sys
from typing import Any, NoReturn

import typer
from rich.console import Console

from flexprod.errors import FlexprodError

__all__ = ["EXIT_ERROR", "EXIT_FAILED", "EXIT_OK", "EXIT_REFUSED", "console", "fail", "listen",
           "print_json", "require_task", "serve_app", "short"]

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_REFUSED = 2
EXIT_FAILED = 3

console = Console()
err_console = Console(stderr=True)


def fail(error: str | FlexprodError, code: int = EXIT_ERROR) -> NoReturn:
    """Print an error in red on stderr and exit with ``code``."""
    err_console.print(f"[bold red]error:[/] {error}", highlight=False)
    raise typer.Exit(code)


def print_json(data: Any) -> None:
    """Print machine-readable output on stdout, nothing else."""
    sys.stdout.write(json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")
    sys.stdout.flush()


def require_task(task: str) -> str:
    """The task text, or exit 1 when it is empty: an empty task is bad input, not a refusal."""
    if not task.strip():
        fail('the task is empty: say what to produce, e.g. "produce a steel sheet with a hole"')
    return task


def short(text: str, limit: int = 100) -> str:
    """``text`` cut to ``limit`` characters for a title line (a task may be pages long)."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def listen(host: str, port: int, what: str) -> socket.socket:
    """A bound socket for a server, or exit 1 naming the port when it cannot be had.

    Binding here, before uvicorn starts, turns "address already in use" into one clear line
    (uvicorn would log it and exit with 3, the code for a failed order).
    """
    if not 0 <= port <= 65535:
        fail(f"cannot listen on port {port} for the {what}: a port is 0..65535")
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)[0]
        sock = socket.socket(family, kind, proto)
    except (OSError, OverflowError) as exc:
        fail(f"cannot listen on {host}:{port} for the {what}: {exc}")
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        hint = (" (the port is in use: stop the other server or pick another port)"
                if exc.errno == errno.EADDRINUSE else "")
        fail(f"cannot listen on {host}:{port} for the {what}: {exc.strerror or exc}{hint}")
    return sock


def serve_app(app: Any, sock: socket.socket) -> None:
    """Run ``app`` with uvicorn on a socket from :func:`listen` until Ctrl-C or SIGTERM."""
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=3))
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()

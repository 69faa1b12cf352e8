"""Shared CLI helpers: the console, exit codes, error reporting.

Everything the CLI prints for people goes through :data:`console` and :data:`err_console`,
two :class:`SafeConsole` objects, so that a task, a model's answer or a name from a remote
twin cannot act on the terminal whatever a call site prints (see :class:`SafeConsole`).
Machine-readable output goes through :func:`print_json`, which stays exact JSON.
"""

from __future__ import annotations

import errno
import json
import signal
import socket
import sys
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, NoReturn

import typer
from rich.console import Console, ConsoleOptions, RenderableType
from rich.errors import MissingStyle, StyleSyntaxError
from rich.markup import MarkupError, escape
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from typer.core import TyperGroup

if TYPE_CHECKING:
    from rich.table import Table

try:  # recent typer carries its own copy of click (typer._click)
    from typer._click import Command, Context
    from typer._click.exceptions import UsageError
    from typer._click.globals import get_current_context
except ImportError:  # pragma: no cover - older typer runs on click itself
    from click import Command, Context, get_current_context  # type: ignore[assignment,no-redef]
    from click.exceptions import UsageError  # type: ignore[assignment]

from flexprod.errors import FlexprodError
from flexprod.text_safety import has_unsafe, strip_control

__all__ = ["EXIT_ERROR", "EXIT_FAILED", "EXIT_OK", "EXIT_REFUSED", "EXIT_USAGE", "TASK_ECHO",
           "NumberedGroup", "SafeConsole", "UsageGroup", "check_hint", "check_mode",
           "check_time_scale", "clip", "console", "err_console", "fail", "listen", "missing_task",
           "plan_table", "print_json", "require_task", "serve_app", "short", "task_title",
           "usage_error"]

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_REFUSED = 2
EXIT_FAILED = 3
#: the command line itself is wrong (EX_USAGE of sysexits.h): an unknown option, a missing
#: argument, a value an option does not take; apart from 2, a refused task
EXIT_USAGE = 64

#: how much of a task a title or an echo shows (a task may be pages long)
TASK_ECHO = 200


class SafeConsole(Console):
    """A rich console that never lets printed text act on the terminal.

    - Control characters (:data:`flexprod.text_safety.UNSAFE_CHARS`: ESC, CSI, C1, CR, BS,
      bidi overrides, ...) are removed from every segment of text it renders, tables and
      titles included, whatever the call site passes; rich's own styling and cursor control
      are written after this and stay. Rich alone strips only BEL, BS, VT, FF and CR.
    - Markup the code writes (``"[bold red]error:[/]"``) works. A string whose markup is not
      what this project writes (it does not parse, names an unknown style such as
      ``[steel]``, or makes a hyperlink or a click handler: ``[link=...]``, ``[@click]``) is
      printed literally instead, so such text from a user or a model can neither crash the
      print, nor hide, nor make a link. Call sites still escape user and model text
      (:func:`rich.markup.escape`) or print it with ``markup=False``: valid style tags in an
      unescaped value would still style it.
    - Emoji codes are off (``:warning:`` prints as written); the CLI writes emoji as such.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("emoji", False)
        super().__init__(*args, **kwargs)

    def render(self, renderable: RenderableType, options: ConsoleOptions | None = None
               ) -> Iterable[Segment]:
        """The segments of ``renderable`` with unsafe characters removed from their text
        (the terminal gives those no width, so the layout does not change)."""
        for segment in super().render(renderable, options):
            if segment.control is None and has_unsafe(segment.text):
                yield Segment(strip_control(segment.text), segment.style)
            else:
                yield segment

    def render_str(self, text: str, **kwargs: Any) -> Text:
        """``text`` as rich ``Text``, literally when its markup is not the project's own."""
        try:
            rendered = super().render_str(text, **kwargs)
        except MarkupError:
            return super().render_str(text, **{**kwargs, "markup": False})
        if not all(self._own_style(span.style) for span in rendered.spans):
            return super().render_str(text, **{**kwargs, "markup": False})
        return rendered

    def _own_style(self, style: str | Style) -> bool:
        """Whether ``style`` is one the project's markup could mean: known, no link, no meta."""
        try:
            parsed = self.get_style(style) if isinstance(style, str) else style
        except (MissingStyle, StyleSyntaxError):
            return False
        return not parsed.link and not parsed.meta


console = SafeConsole()
err_console = SafeConsole(stderr=True)


def fail(error: str | FlexprodError, code: int = EXIT_ERROR) -> NoReturn:
    """Print an error in red on stderr and exit with ``code``; the message is printed as
    written (it may quote a task, a file or a model's answer: never read as markup). Under
    ``--json`` stdout gets it too, as ``{"outcome": "error", "reason": …}``: a script that
    reads the result finds one, not an empty stdout."""
    err_console.print(f"[bold red]error:[/] {escape(str(error))}", highlight=False)
    if _json_asked():
        print_json({"outcome": "error", "reason": str(error), "exit_code": code})
    raise typer.Exit(code)


def _json_asked() -> bool:
    ctx = get_current_context(silent=True)
    while ctx is not None:
        if ctx.params.get("as_json") or ctx.params.get("json_out"):
            return True
        ctx = ctx.parent
    return False


def usage_error(message: str) -> NoReturn:
    """Exit 64 (EX_USAGE) with ``message``: the command line is wrong, not the input it
    names (an option's value it does not take, two options that exclude each other)."""
    fail(message, EXIT_USAGE)


class UsageGroup(TyperGroup):
    """The root command: a usage error anywhere below it (an unknown option or command, a
    missing argument, a bad choice) exits 64, not click's 2, which is a refused task here."""

    def make_context(self, info_name: str | None, args: list[str],
                     parent: Context | None = None, **extra: Any) -> Context:
        """The root's own options (``flexprod --bogus``)."""
        try:
            return super().make_context(info_name, args, parent, **extra)
        except UsageError as exc:
            exc.exit_code = EXIT_USAGE
            raise

    def invoke(self, ctx: Context) -> Any:
        """Every sub-command's (and sub-group's) parsing happens in here."""
        try:
            return super().invoke(ctx)
        except UsageError as exc:
            exc.exit_code = EXIT_USAGE
            raise


class NumberedGroup(TyperGroup):
    """A group whose first word, when it is a number, goes to its ``show`` command:
    ``flexprod order 5 --follow`` is ``flexprod order show 5 --follow``, beside
    ``flexprod order schema``."""

    def resolve_command(self, ctx: Context, args: list[str]
                        ) -> tuple[str | None, Command | None, list[str]]:
        """``show`` with the number as its argument, else the named command."""
        if args and args[0].isdigit():
            show = self.get_command(ctx, "show")
            if show is not None:
                return "show", show, args
        return super().resolve_command(ctx, args)


def check_time_scale(ctx: typer.Context, value: str | None) -> str | None:
    """``--time-scale``: instant, realtime or a speed factor; else a usage error (64)."""
    if value is not None and not ctx.resilient_parsing:
        from flexprod.plant.clock import TimeScale

        try:
            TimeScale.parse(value)
        except ValueError as exc:
            usage_error(str(exc))
    return value


def check_mode(ctx: typer.Context, value: Any) -> Any:
    """``--mode`` (one, or a list when repeatable): understand or plan; else a usage error."""
    if value and not ctx.resilient_parsing:
        from flexprod.agents.manager import MODES

        for mode in [value] if isinstance(value, str) else value:
            if mode not in MODES:
                usage_error(f"unknown mode {mode!r} (modes: {', '.join(MODES)})")
    return value


def check_hint(ctx: typer.Context, value: str | None) -> str | None:
    """``--hint``: planner; else a usage error."""
    if value is not None and not ctx.resilient_parsing:
        from flexprod.agents.manager import HINTS

        if value not in HINTS:
            usage_error(f"unknown hint {value!r} (hints: {', '.join(HINTS)})")
    return value


def plan_table(title: str | Text,
               steps: Iterable[tuple[Any, Any, dict[str, Any] | None, Any]]) -> Table:
    """A process plan as ``plan`` and ``demo`` both show it: number, skill, module, the
    parameters beside each skill, explanation (title and cells printed as they are: a task
    or a model's explanation is never read as markup)."""
    from rich.table import Table

    table = Table(title=Text(title) if isinstance(title, str) else title,
                  title_justify="left")
    table.add_column("#", justify="right")
    for col in ("skill", "module", "params", "explanation"):
        table.add_column(col)
    for i, (skill, module, params, explanation) in enumerate(steps, start=1):
        values = ", ".join(f"{k}={v}" for k, v in (params or {}).items())
        table.add_row(*(Text(str(cell)) for cell in (i, skill, module, values, explanation)))
    return table


def print_json(data: Any) -> None:
    """Print machine-readable output on stdout, nothing else.

    Exact JSON, and inert on a terminal as it is: ``json.dumps`` (ASCII only) writes every
    control character, DEL, C1 and bidi control as a ``\\uXXXX`` escape.
    """
    sys.stdout.write(json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")
    sys.stdout.flush()


def missing_task() -> NoReturn:
    """Exit 64: neither a task nor ``--order`` was given (a missing argument)."""
    usage_error('give a task in words (e.g. "produce a steel sheet with a hole") or '
                "--order FILE")


def require_task(task: str) -> str:
    """The task text, or exit 1 when it is empty: an empty task is bad input, not a refusal."""
    if not task.strip():
        fail('the task is empty: say what to produce, e.g. "produce a steel sheet with a hole"')
    return task


def short(text: str, limit: int = 100) -> str:
    """``text`` cut to ``limit`` characters for a title line (a task may be pages long)."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def task_title(task: str) -> str:
    """A task as a title or an echo shows it: on one line, cut to :data:`TASK_ECHO`."""
    return short(task, TASK_ECHO)


def clip(text: str, task: str | None = None, limit: int = 500) -> str:
    """A message fit to echo: a long ``task`` quoted in it cut as :func:`task_title` cuts it
    (the MES quotes the task it received), and the whole cut to ``limit`` characters."""
    if task and len(" ".join(task.split())) > TASK_ECHO:
        text = text.replace(repr(task), repr(task_title(task))).replace(task, task_title(task))
    return short(text, limit) if len(text) > limit else text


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

    from flexprod.security.startup import server_config

    server = uvicorn.Server(server_config(app))
    # uvicorn re-raises SIGTERM once it has shut down; with the default handler that kills
    # the process before the caller's clean-up (its published token file) can run
    previous = signal.signal(signal.SIGTERM, _stopped)
    try:
        server.run(sockets=[sock])
    except _Stopped:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        sock.close()


class _Stopped(Exception):  # noqa: N818 - a signal, not an error
    """SIGTERM, after uvicorn's graceful shutdown."""


def _stopped(signum: int, frame: object) -> None:
    raise _Stopped

"""CLI commands of the mes layer: ``flexprod demo``, ``flexprod run``, ``flexprod serve``.

``demo`` is the main job: on a fresh machine (no model, no network) it starts the simulated
plant, the AAS server and the MES on free loopback ports, sends one task to the MES over HTTP
and follows it: the plan, live progress per step and per functionality (the paper's event
log), and the finished workpiece. Exit codes: 0 done, 2 refused, 3 failed or held, 1 error.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import typer

from flexprod.cli.access_cmd import (
    AllowHostOpt,
    AnonymousReadOpt,
    ControlHostOpt,
    CorsOpt,
    TokensOpt,
    local_url,
    serve_published,
    show_access,
    show_console,
    start_access,
)
from flexprod.cli.agent_cmd import HintOpt, ModeOpt
from flexprod.cli.common import (
    EXIT_ERROR,
    EXIT_FAILED,
    EXIT_OK,
    EXIT_REFUSED,
    check_time_scale,
    clip,
    console,
    err_console,
    fail,
    listen,
    missing_task,
    plan_table,
    print_json,
    require_task,
    task_title,
    usage_error,
)
from flexprod.errors import FlexprodError, MesError

if TYPE_CHECKING:  # imported where used: every command of the CLI imports this module
    import httpx
    from rich.table import Table

    from flexprod.security.startup import ServiceAccess

DEFAULT_TASK = "produce a steel sheet with a hole"
TERMINAL = ("done", "failed", "refused", "held", "cancelled")
EXIT_FOR = {"done": EXIT_OK, "refused": EXIT_REFUSED, "failed": EXIT_FAILED,
            "held": EXIT_FAILED, "cancelled": EXIT_FAILED}

AgentOpt = Annotated[str | None, typer.Option(
    "--agent", help="agent backend: planner (default), openai:MODEL, llamacpp:PATH.gguf")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print only the machine-readable result")]
#: where ``flexprod serve`` puts the MES (its --mes-port), what the client commands ask
MES_URL = "http://127.0.0.1:5030"
MesOpt = Annotated[str, typer.Option("--mes", envvar="FLEXPROD_MES",
                                     help="base URL of a running MES")]


def _result_json(summary: dict[str, Any]) -> dict[str, Any]:
    keys = ("outcome", "reason", "kind", "plan", "workpiece", "products", "makespan_s",
            "calls")
    return {k: summary.get(k) for k in keys} | {"order": summary.get("understood")}


def read_order_file(path: Path) -> Any:
    """An order from a JSON file (``-``: standard input), checked for its shape."""
    import json
    import sys

    from pydantic import ValidationError

    from flexprod.model.order import Order

    try:
        text = sys.stdin.read() if str(path) == "-" else path.read_text(encoding="utf-8")
        return Order.model_validate(json.loads(text))
    except OSError as exc:
        fail(f"{path}: cannot read the order ({exc.strerror})")
    except json.JSONDecodeError as exc:
        fail(f"{path}: not valid JSON: line {exc.lineno}, column {exc.colno}: {exc.msg}")
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "(top)"
        fail(f"{path}: {where}: {err['msg']}")


def _plan_table(detail: dict[str, Any]) -> Table:
    return plan_table(f"Process plan for order {detail['id']}",
                      ((s["skill"], s["module"], s.get("params"), s["explanation"])
                       for s in detail["steps"]))


def _workpiece_table(summary: dict[str, Any], title: str = "Final workpiece") -> Table:
    from rich.table import Table

    wp = summary.get("workpiece") or {}
    loc = wp.get("location") or {}
    where = (f"{loc.get('module')}/{loc.get('place')}" if loc.get("module")
             else str(loc.get("place") or "unknown"))
    table = Table(title=title, title_justify="left", show_header=False)
    table.add_column("field", style="bold")
    table.add_column("value")
    for key, value in (("id", wp.get("id")), ("material", wp.get("material")),
                       ("shape", wp.get("shape")),
                       ("features", _features_text(wp)),
                       ("checks", ", ".join(wp.get("checks") or []) or "none"),
                       ("location", where)):
        table.add_row(key, "unknown" if value is None else str(value))
    return table


def _features_text(wp: dict[str, Any]) -> str:
    """``drilled (diameter_mm 8), coated (color red)``: the features with their parameters."""
    params = wp.get("feature_params") or {}
    out = []
    for feature in wp.get("features") or []:
        values = ", ".join(f"{k} {v}" for k, v in (params.get(feature) or {}).items())
        out.append(feature + (f" ({values})" if values else ""))
    return ", ".join(out) or "none"


def _answer_text(resp: Any) -> str:
    """The reason in an error answer: the MES's ``error.message``, else status and body."""
    try:
        message = resp.json()["error"]["message"]
    except (ValueError, KeyError, TypeError):
        body = " ".join(resp.text.split())[:200]
        return (f"HTTP {resp.status_code} {body} (is this the URL of a flexprod MES, "
                f"as `flexprod serve` prints it?)")
    return str(message)


class MesAnswerError(MesError):
    """The MES answered a request with an error (``status``: its HTTP status)."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def mes_client(mes_url: str, token: str | None = None) -> httpx.Client:
    """An HTTP client for an MES that sends this user's token (``token``, else
    FLEXPROD_TOKEN, else the one the MES published)."""
    import httpx

    from flexprod.security.client import BearerAuth

    return httpx.Client(base_url=mes_url, timeout=30.0, auth=BearerAuth(token))


def mes_call(client: httpx.Client, method: str, path: str, *, ok: tuple[int, ...] = (200,),
             **kwargs: Any) -> Any:
    """The JSON answer of one MES request. An error answer raises :class:`MesAnswerError`
    with the MES's own message; a network failure raises ``MesError`` naming the URL."""
    import httpx

    url = str(client.base_url).rstrip("/")
    try:
        resp = client.request(method, path, **kwargs)
    except httpx.HTTPError as exc:
        raise MesError(f"cannot reach the MES at {url}: {exc}") from exc
    if resp.status_code not in ok:
        raise MesAnswerError(_answer_text(resp), resp.status_code)
    try:
        return resp.json()
    except ValueError as exc:
        raise MesError(f"{url} answered {path} with no JSON (is this the URL of a flexprod "
                       "MES, as `flexprod serve` prints it?)") from exc


def watch_order(client: httpx.Client, order_id: int, *, quiet: bool, task: str | None = None,
                poll_s: float = 0.05, timeout_s: float | None = 3600.0) -> dict[str, Any]:
    """Print an order's events as they come (from its first), until it ends; return its
    detail. The plan is shown as a table once the manager has planned it. The order's own
    last event is left out: :func:`print_outcome` says the same, with the reason, once."""

    def show(text: str, style: str | None = None) -> None:
        if not quiet:
            console.print(clip(text, task), style=style, highlight=False, markup=False)

    since, shown_plan = 0, False
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        body = mes_call(client, "GET", f"/orders/{order_id}/events", params={"since": since})
        for ev in body["events"]:
            since = max(since, ev["id"])
            kind = ev["kind"]
            if kind == "plan" and ev["source"] == "manager" and not shown_plan:
                shown_plan = True
                detail = mes_call(client, "GET", f"/orders/{order_id}")
                if detail.get("understood"):
                    show(f"Understood: {detail['understood']}", "bold cyan")
                show(ev["message"])
                if not quiet and detail["steps"]:
                    console.print(_plan_table(detail))
                continue
            if kind in TERMINAL and ev["source"] == "mes" \
                    and ev["message"].startswith(f"Order {order_id} "):
                continue  # the outcome line below says it, with the reason
            if kind == "plant":
                show("    " + ev["message"])
            elif kind == "step":
                show(f"  ✓ {ev['message']}", "green")
            elif kind == "step_start":
                show(f"▶ {ev['message']}", "bold")
            elif kind in ("call_failed", "replan", "retry", "resend", "effect_missing"):
                show(f"  ! {ev['message']}", "yellow")
            elif kind in ("recovery", "recover"):
                show(f"↻ {ev['message']}", "bold magenta")
            elif kind == "alert":
                show(f"⚠ {ev['message']}", "bold red")
            elif kind == "plan":
                show(f"  {ev['message']}", "cyan")
            else:
                show(ev["message"])
        if body["state"] in TERMINAL:
            break
        if deadline is not None and time.monotonic() > deadline:
            raise MesError(f"order {order_id} did not finish within {timeout_s:g} s")
        time.sleep(poll_s)
    detail = mes_call(client, "GET", f"/orders/{order_id}")
    if not shown_plan and detail.get("understood"):
        show(f"Understood: {detail['understood']}", "bold cyan")
    return dict(detail)


def print_outcome(summary: dict[str, Any], task: str | None = None) -> None:
    """The final workpiece(s) and the outcome line (state, reason, calls, makespan); a long
    ``task`` quoted in the reason is cut as in the title."""
    products = summary.get("products") or []
    for product in products:
        console.print(_workpiece_table({"workpiece": product},
                                       "Final workpiece" if len(products) == 1
                                       else f"Workpiece {product['id']}"))
    style = "bold green" if summary["outcome"] == "done" else "bold red"
    console.print(f"Outcome: {summary['outcome']}"
                  + (f" — {clip(summary['reason'], task)}" if summary.get("reason") else "")
                  + (f"  ({summary['calls']} functionality calls, simulated makespan "
                     f"{summary['makespan_s']:g} s)" if summary.get("calls") else ""),
                  style=style, highlight=False, markup=False)


def follow_order(mes_url: str, task: str | None, workpiece: str | None, *, quiet: bool,
                 poll_s: float = 0.05, timeout_s: float = 3600.0,
                 order: Any = None, token: str | None = None) -> dict[str, Any]:
    """Send a task (or an order as data) to an MES, print its progress as it happens,
    return its summary. ``token``: else FLEXPROD_TOKEN or the one the MES published."""
    with mes_client(mes_url, token) as client:
        body: dict[str, Any] = {"workpiece": workpiece}
        if order is not None:
            body["order"] = order.model_dump(mode="json", exclude_none=True)
        else:
            body["task"] = task
        try:
            created = mes_call(client, "POST", "/orders", ok=(201,), json=body)
        except MesAnswerError as exc:
            raise MesError(f"the MES at {mes_url} did not take the order: {exc}") from exc
        order_id = created["id"]
        if not quiet:
            console.print(f"Order {order_id}: {task_title(created['task'])}",
                          style="bold", highlight=False, markup=False)
        detail = watch_order(client, order_id, quiet=quiet, task=created["task"],
                             poll_s=poll_s, timeout_s=timeout_s)
    summary: dict[str, Any] = detail["summary"]
    if not quiet:
        print_outcome(summary, created["task"])
    return summary


def _serve_mes_only(aas: str, db: Path, agents: tuple[str | None, str | None, str | None],
                    host: str, port: int,
                    call_timeout: float, control_host: list[str] | None,
                    access: ServiceAccess, *, registry: bool = False,
                    approval: Literal["auto", "manual"] = "auto") -> None:
    """``serve --aas`` (``--registry``): only the MES, on the plant that AAS server (registry)
    describes."""
    from flexprod.mes.api import create_mes_app
    from flexprod.mes.executor import MesConfig
    from flexprod.security.hosts import ControlHosts
    from flexprod.stack import build_mes, read_twin

    hosts = ControlHosts.parse(control_host) if control_host else None
    agent, mode, hint = agents
    mes = build_mes(read_twin(aas, control_hosts=hosts, registry=registry), db, agent=agent,
                    mode=mode, hint=hint,
                    config=MesConfig(call_timeout_s=call_timeout, approval=approval))
    sock = listen(host, port, "MES")
    source = f"registry {aas}" if registry else aas
    console.print(f"MES on http://{host}:{port} (twin {source}, database {db})",
                  highlight=False, markup=False)
    console.print(f"backend    {mes.agents.backend}", highlight=False, markup=False)
    show_console(local_url(host, port), access)
    serve_published(create_mes_app(mes, access=access.access), sock, access, "mes", host, port)


def _backend(stack: Any) -> str:
    """The agent backend of a started stack's MES (``planner``, ``openai:MODEL``, ...)."""
    return str(stack.mes.agents.backend) if stack.mes is not None else "none"


def _scale_text(time_scale: str) -> str:
    """``realtime (the default; …)``, ``instant``, ``realtime x100``: what serve runs at."""
    from flexprod.plant.clock import TimeScale

    scale = str(TimeScale.parse(time_scale))
    if scale == "realtime":
        return ("realtime (the default: every functionality takes as long as on a real "
                "plant; --time-scale instant or a speed factor such as 100 is faster)")
    return scale


def _stop_on_sigterm() -> None:
    """Let ``kill PID`` stop the services as cleanly as Ctrl-C does."""
    import signal

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _wait_until_stopped(announce: Callable[[], None] = lambda: None) -> None:
    """Say how to stop (``announce``), then block until Ctrl-C (or SIGTERM): the services run
    in background threads. SIGTERM is caught before the announcement, so a script that waits
    for it and then sends ``kill PID`` always stops the services cleanly."""
    _stop_on_sigterm()
    try:
        announce()
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        pass


def _check_protocol(value: str) -> str:
    """``--protocol``: rest or opcua (a typo fails before anything starts)."""
    if value not in ("rest", "opcua"):
        raise typer.BadParameter(f"{value!r}: expected rest or opcua")
    return value


def register(app: typer.Typer) -> None:
    """Add this layer's commands to the main app."""

    @app.command()
    def demo(
        task: Annotated[str, typer.Argument(help="what to produce")] = DEFAULT_TASK,
        order_file: Annotated[Path | None, typer.Option(
            "--order", help="an order as JSON (a file, or - for stdin) instead of words")]
        = None,
        agent: AgentOpt = None,
        mode: ModeOpt = None,
        hint: HintOpt = None,
        time_scale: Annotated[str, typer.Option(
            "--time-scale", callback=check_time_scale,
            help="instant, realtime or a speed factor")] = "100",
        keep_running: Annotated[bool, typer.Option(
            "--keep-running", help="leave the services up afterwards (Ctrl-C stops)")] = False,
        workpiece: Annotated[str | None, typer.Option(help="the workpiece to use")] = None,
        plant: Annotated[Path | None, typer.Option(help="plant description file")] = None,
        json_out: JsonOpt = False,
        protocol: Annotated[str, typer.Option(
            "--protocol", callback=_check_protocol, metavar="[rest|opcua]",
            help="how the modules are reached: rest (HTTP control services) or opcua "
            "(an OPC UA server; the twin then holds only opc.tcp:// addresses)")] = "rest",
    ) -> None:
        """Start plant, AAS server and MES on loopback and carry out one task end to end."""
        from flexprod.stack import Stack

        order = read_order_file(order_file) if order_file is not None else None
        if order is None:
            require_task(task)
        try:
            stack = Stack(plant=plant, time_scale=time_scale, agent=agent, mode=mode,
                          hint=hint, protocol="opcua" if protocol == "opcua" else "rest")
            urls = stack.start()
        except (FlexprodError, ValueError) as exc:
            fail(str(exc))
        from flexprod.security.tokens import ENV_TOKEN

        # the user's token: made for this start, else theirs (FLEXPROD_TOKEN), else the
        # stack's own (a tokens file without FLEXPROD_TOKEN: demo still runs its task)
        token = stack.token or os.environ.get(ENV_TOKEN) or stack.access.internal
        try:
            if not json_out:
                console.print("[bold]flexprod demo[/] — services on loopback:")
                for line in (f"  plant control services  {urls.control_url}",
                             *([f"  plant OPC UA server     {urls.opcua_url}"]
                               if urls.opcua_url else []),
                             f"  AAS server (twin)       {urls.aas_url}",
                             f"  MES                     {urls.mes_url}",
                             f"  agent backend           {_backend(stack)}   time scale "
                             f"{time_scale}"):
                    console.print(line, highlight=False, markup=False)
            try:
                summary = follow_order(urls.mes_url, task, workpiece, quiet=json_out,
                                       order=order, token=token)
            except FlexprodError as exc:
                fail(exc)
            if json_out:
                print_json(_result_json(summary))
            if keep_running:
                out = err_console if json_out else console  # --json: stdout is the result

                def announce() -> None:
                    show_access(stack.access, out)
                    show_console(urls.mes_url, stack.access, out)
                    err_console.print("services keep running; Ctrl-C to stop")

                _wait_until_stopped(announce)
        finally:
            stack.stop()
        raise typer.Exit(EXIT_FOR.get(summary["outcome"], EXIT_ERROR))

    @app.command()
    def run(
        task: Annotated[str | None, typer.Argument(help="what to produce")] = None,
        order_file: Annotated[Path | None, typer.Option(
            "--order", help="an order as JSON (a file, or - for stdin) instead of words")]
        = None,
        mes: MesOpt = MES_URL,
        workpiece: Annotated[str | None, typer.Option(help="the workpiece to use")] = None,
        json_out: JsonOpt = False,
    ) -> None:
        """Send a task (or an order as JSON) to a running system and follow it to the end."""
        order = read_order_file(order_file) if order_file is not None else None
        if order is None:
            require_task(task if task is not None else missing_task())
        try:
            summary = follow_order(mes, task, workpiece, quiet=json_out, order=order)
        except FlexprodError as exc:
            fail(exc)
        if json_out:
            print_json(_result_json(summary))
        raise typer.Exit(EXIT_FOR.get(summary["outcome"], EXIT_ERROR))

    @app.command()
    def serve(
        db: Annotated[Path, typer.Option("--db", help="the MES's SQLite file")] =
        Path("flexprod-mes.db"),
        agent: AgentOpt = None,
        mode: ModeOpt = None,
        hint: HintOpt = None,
        time_scale: Annotated[str, typer.Option(
            "--time-scale", callback=check_time_scale,
            help="realtime (the default: the plant takes as long as a real one), instant or "
            "a speed factor")] = "realtime",
        plant: Annotated[Path | None, typer.Option(help="plant description file")] = None,
        host: Annotated[str, typer.Option(help="interface to listen on")] = "127.0.0.1",
        control_port: Annotated[int, typer.Option(help="plant control services port")] = 5010,
        aas_port: Annotated[int, typer.Option(help="AAS server port")] = 8081,
        mes_port: Annotated[int, typer.Option(help="MES port")] = 5030,
        aas: Annotated[str | None, typer.Option(
            "--aas", help="only the MES, on the plant the AAS server at this URL describes")]
        = None,
        registry: Annotated[str | None, typer.Option(
            "--registry", help="only the MES, on the plant this AAS Registry leads to")]
        = None,
        call_timeout: Annotated[float, typer.Option(
            help="with --aas or --registry: seconds to wait for one functionality call")]
        = 300.0,
        plant_state: Annotated[Path | None, typer.Option(
            "--plant-state", help="the simulated plant's SQLite state file (default: beside "
            "--db, NAME.plant.db): a restart on the same files goes on where it was")] = None,
        tokens: TokensOpt = None,
        allow_host: AllowHostOpt = None,
        cors_origin: CorsOpt = None,
        anonymous_read: AnonymousReadOpt = False,
        control_host: ControlHostOpt = None,
        approve: Annotated[str, typer.Option(
            "--approve", help="auto: orders run once planned; manual: every order waits, "
            "planned, until it is approved (POST /orders/{id}/approve, the console, "
            "flexprod approve N)")] = "auto",
        protocol: Annotated[str, typer.Option(
            "--protocol", callback=_check_protocol, metavar="[rest|opcua]",
            help="how the MES reaches the modules: rest, or opcua (the plant also serves "
            "OPC UA and the twin holds only opc.tcp:// addresses)")] = "rest",
        opcua_port: Annotated[int, typer.Option(
            "--opcua-port", help="with --protocol opcua: the OPC UA server's port")] = 4840,
    ) -> None:
        """Start the whole system (or, with --aas or --registry, only the MES) and keep it up."""
        if approve not in ("auto", "manual"):
            usage_error(f"--approve must be auto or manual, not {approve!r}")
        approval: Literal["auto", "manual"] = "manual" if approve == "manual" else "auto"
        from flexprod.stack import Stack

        try:
            if aas is not None and registry is not None:
                usage_error("give --aas (an AAS server) or --registry (an AAS Registry), "
                            "not both")
            if aas is not None or registry is not None:
                _serve_mes_only(str(aas or registry), db, (agent, mode, hint), host, mes_port,
                                call_timeout, control_host,
                                start_access(tokens, host, allow_host, cors_origin),
                                registry=registry is not None, approval=approval)
                return
            stack = Stack(plant=plant, time_scale=time_scale, agent=agent, mode=mode, hint=hint,
                          db=db, host=host,
                          control_port=control_port, aas_port=aas_port, mes_port=mes_port,
                          plant_state=plant_state or db.with_suffix(".plant.db"),
                          access=start_access(tokens, host, allow_host, cors_origin,
                                              internal=True),
                          aas_anonymous_read=anonymous_read, approval=approval,
                          protocol="opcua" if protocol == "opcua" else "rest",
                          opcua_port=opcua_port)
            urls = stack.start()
        except (FlexprodError, ValueError) as exc:
            fail(str(exc))
        for name, url in urls.as_dict().items():
            console.print(f"{name:10s} {url}", highlight=False, markup=False)
        console.print(f"backend    {_backend(stack)}", highlight=False, markup=False)
        console.print(f"time scale {_scale_text(time_scale)}", highlight=False, markup=False)

        def announce() -> None:
            show_access(stack.access)
            show_console(urls.mes_url, stack.access)
            console.print("Ctrl-C (or SIGTERM) stops.")

        try:
            _wait_until_stopped(announce)
        finally:
            stack.stop()

"""CLI commands that watch and steer a running system through its MES: ``flexprod status``,
``flexprod orders``, ``flexprod order N [--follow]``, ``flexprod events`` and
``flexprod approve N``.

They speak only the MES's HTTP API (``GET /``, ``/stats``, ``/orders``, ``/orders/{id}``,
``/orders/{id}/events``, ``/plant``, ``/plant/events``, ``POST /orders/{id}/approve``), with
the user's token found as ``flexprod run`` finds it, so they work against any MES, local or
not, and print what the web console shows, for a terminal or (``--json``) a script.
Exit codes: 0 shown; 1 the MES cannot be reached, or said no (an unknown order, an order
that cannot be approved); ``order N --follow`` ends as ``flexprod run`` does (0 done,
2 refused, 3 failed, held or cancelled).
"""

from __future__ import annotations

import json
import sys
import time
from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any

import typer

from flexprod.cli.common import (
    EXIT_ERROR,
    EXIT_OK,
    clip,
    console,
    err_console,
    fail,
    print_json,
    short,
    task_title,
    usage_error,
)
from flexprod.cli.mes_cmd import (
    EXIT_FOR,
    MES_URL,
    TERMINAL,
    JsonOpt,
    MesAnswerError,
    MesOpt,
    _result_json,
    mes_call,
    mes_client,
    print_outcome,
    watch_order,
)
from flexprod.errors import FlexprodError

if TYPE_CHECKING:
    import httpx
    from rich.table import Table

__all__ = ["event_line", "register"]

#: how often ``--follow`` asks the MES for what is new
POLL_S = 0.25
OrderIdArg = Annotated[int, typer.Argument(metavar="N", min=1, help="the order's number")]


def event_line(event: dict[str, Any]) -> str:
    """A plant event in the paper's form: ``[module] [hh:mm:ss] message``."""
    from flexprod.mes.executor import clock_text  # the MES's own clock; only this command

    return (f"[{event.get('module') or 'plant'}] [{clock_text(event.get('time_s'))}] "
            f"{event.get('message', '')}")


def _table(title: str, *columns: str) -> Table:
    """A table whose title (it names things from the MES) is printed as it is."""
    from rich.table import Table
    from rich.text import Text

    table = Table(title=Text(title), title_justify="left")
    for col in columns:
        table.add_column(col, justify="right" if col in ("#", "id", "steps") else "left")
    return table


def _row(table: Table, *cells: object) -> None:
    """A row of values from the MES, printed as they are (never read as markup)."""
    from rich.text import Text

    table.add_row(*(Text("" if c is None else str(c)) for c in cells))


def _when(epoch: float | None) -> str:
    """An MES time stamp in local time: the clock alone today, else with the date."""
    if not epoch:
        return ""
    moment = datetime.fromtimestamp(epoch)
    same_day = moment.date() == datetime.now().date()
    return moment.strftime("%H:%M:%S" if same_day else "%Y-%m-%d %H:%M")


def _where(loc: dict[str, Any] | None) -> str:
    if not loc:
        return "unknown"
    module, place = loc.get("module"), loc.get("place")
    if module in (None, "outside"):
        return "outside (left the plant)" if (place in (None, "outside")) else str(place)
    return f"{module}/{place}" if place else str(module)


def _module_state(status: dict[str, Any]) -> str:
    """idle, busy, or what is unavailable and why (offline, a broken tool, recharging)."""
    down = [f"{u.get('functionality')} ({u.get('cause')})"
            for u in status.get("unavailable") or []]
    state = "busy" if status.get("busy") else "idle"
    return state + (f"; unavailable: {', '.join(down)}" if down else "")


def _client_error(exc: FlexprodError, mes: str) -> None:
    """Exit 1 with what went wrong (the MES's own message when it answered)."""
    fail(f"the MES at {mes}: {exc}" if isinstance(exc, MesAnswerError) else exc)


def status_command(mes: MesOpt = MES_URL, json_out: JsonOpt = False) -> None:
    """The plant and the MES at a glance (exit 1 if the MES cannot be reached).

    The MES (plant, backend, twin), its orders per state, and every module with its state
    (idle, busy, what is unavailable), the order holding it and the workpieces at its places.
    """
    try:
        with mes_client(mes) as client:
            info = mes_call(client, "GET", "/")
            stats = mes_call(client, "GET", "/stats")
            plant = mes_call(client, "GET", "/plant")
    except FlexprodError as exc:
        _client_error(exc, mes)
    if json_out:
        print_json({"mes": info, "stats": stats, "plant": plant})
        return
    console.print(f"MES {mes}: plant {plant.get('name')} ({info.get('plant')}), backend "
                  f"{info.get('backend')}, twin {info.get('aas_url')}",
                  style="bold", highlight=False, markup=False)
    per_state = stats.get("orders") or {}
    orders = " · ".join(f"{state} {n}" for state, n in per_state.items()) or "none yet"
    console.print(f"orders     {orders}  ({stats.get('calls', 0)} functionality calls, "
                  f"simulated makespan {stats.get('makespan_s') or 0:g} s)",
                  highlight=False, markup=False)
    held = stats.get("modules_held") or {}
    table = _table(f"{len(plant['modules'])} modules (plant event {plant.get('last_event')})",
                   "module", "kind", "state", "held by order", "workpieces", "vars")
    for mod in plant["modules"]:
        status = mod.get("status") or {}
        pieces = ", ".join(f"{place} {wp}" for place, wp in (status.get("places") or {}).items()
                           if wp)
        values = ", ".join(f"{k}={v}" for k, v in (status.get("vars") or {}).items())
        _row(table, mod["id"], mod.get("kind"), _module_state(status), held.get(mod["id"], ""),
             pieces or "–", values)
    console.print(table)


def orders_command(state: Annotated[str | None, typer.Option(
        "--state", help="only orders in this state (received, waiting, planned, "
        "awaiting_approval, running, done, failed, refused, held, cancelled)")] = None,
                   mes: MesOpt = MES_URL, json_out: JsonOpt = False) -> None:
    """The orders of a running MES, oldest first (--state: only those in one state)."""
    try:
        with mes_client(mes) as client:
            rows = mes_call(client, "GET", "/orders",
                            params={"state": state} if state is not None else None)
    except MesAnswerError as exc:
        if state is not None and exc.status == 409:  # the MES names the states it has
            usage_error(f"--state: {exc}")
        _client_error(exc, mes)
    except FlexprodError as exc:
        _client_error(exc, mes)
    if json_out:
        print_json(rows)
        return
    if not rows:
        console.print(f"no orders{f' in state {state}' if state else ''} at {mes}",
                      highlight=False, markup=False)
        return
    table = _table(f"{len(rows)} order(s) at {mes}", "id", "state", "task", "workpiece",
                   "steps", "requested by", "updated")
    for o in rows:
        _row(table, o["id"], o["state"], short(o.get("task") or "", 60), o.get("workpiece"),
             o.get("steps"), o.get("requested_by"), _when(o.get("updated_at")))
    console.print(table)


def _parts(client: httpx.Client, detail: dict[str, Any]) -> list[dict[str, Any]]:
    """The order itself, or its jobs (one per workpiece) when it has them."""
    jobs = detail.get("jobs") or []
    return [mes_call(client, "GET", f"/orders/{j['id']}") for j in jobs] if jobs else [detail]


def _print_order(detail: dict[str, Any], parts: list[dict[str, Any]]) -> None:
    oid, task = detail["id"], detail.get("task") or ""
    style = {"done": "bold green", "running": "bold", "awaiting_approval": "bold yellow"
             }.get(detail["state"], "bold red" if detail["state"] in TERMINAL else "bold")
    console.print(f"Order {oid}: {task_title(task)}", style="bold", highlight=False,
                  markup=False)
    console.print(f"state      {detail['state']}", style=style, highlight=False, markup=False)
    lines = [("reason", clip(detail.get("reason") or "", task)),
             ("understood", detail.get("understood")),
             ("requested", f"by {detail.get('requested_by') or 'unknown'}, "
                           f"{_when(detail.get('created_at'))}"),
             ("approval", (detail.get("approval") or "")
              + (f" by {detail['approved_by']}" if detail.get("approved_by") else ""))]
    for key, value in lines:
        if value:
            console.print(f"{key:10s} {value}", highlight=False, markup=False)
    if detail["state"] == "awaiting_approval":
        console.print(f"It waits for approval: flexprod approve {oid} (or cancel it).",
                      style="yellow", highlight=False, markup=False)
    where: dict[str, dict[str, Any]] = {}
    for part in parts:
        if part["steps"]:
            table = _table(f"Plan of {part.get('workpiece') or 'the workpiece'}"
                           + (f" (job {part['id']})" if part["id"] != oid else ""),
                           "#", "skill", "module", "params", "state")
            for s in part["steps"]:
                params = ", ".join(f"{k}={v}" for k, v in (s.get("params") or {}).items())
                _row(table, s["idx"] + 1, s["skill"], s["module"], params, s["state"])
            console.print(table)
        for loc in part.get("locations") or []:
            where[loc["workpiece"]] = loc
    for product in (detail.get("summary") or {}).get("products") or []:
        where.setdefault(product["id"], product.get("location") or {})
    if where:
        table = _table("Where its workpieces are", "workpiece", "where", "plant time")
        for wp, loc in where.items():
            t = loc.get("plant_time_s")
            _row(table, wp, _where(loc), "" if t is None else f"{t:g} s")
        console.print(table)


def order_show(order_id: OrderIdArg,
               follow: Annotated[bool, typer.Option(
                   "--follow", "-f", help="re-attach: print its events as they come until "
                   "it ends; exit 0 done, 2 refused, 3 failed or held")] = False,
               mes: MesOpt = MES_URL, json_out: JsonOpt = False) -> None:
    """One order (also: flexprod order N); --follow re-attaches until it ends.

    Its state, reason, understood order, the plan of each workpiece with each step's state,
    and where its workpieces are. With --follow, its events from the first as they come,
    then the outcome; the exit code is then flexprod run's: 0 done, 2 refused, 3 failed or
    held. Ctrl-C detaches; the order goes on.
    """
    try:
        with mes_client(mes) as client:
            detail = mes_call(client, "GET", f"/orders/{order_id}")
            if follow:
                if not json_out:
                    console.print(f"Order {order_id}: {task_title(detail.get('task') or '')}"
                                  f" ({detail['state']})", style="bold", highlight=False,
                                  markup=False)
                try:
                    detail = watch_order(client, order_id, quiet=json_out,
                                         task=detail.get("task"), poll_s=POLL_S,
                                         timeout_s=None)
                except KeyboardInterrupt:
                    err_console.print(f"detached from order {order_id}; it goes on in the MES "
                                      f"(flexprod order {order_id} --follow re-attaches)",
                                      highlight=False, markup=False)
                    raise typer.Exit(130) from None
            else:
                parts = _parts(client, detail)
    except MesAnswerError as exc:
        if exc.status == 404:
            fail(f"no order {order_id} at the MES at {mes}")
        _client_error(exc, mes)
    except FlexprodError as exc:
        _client_error(exc, mes)
    if not follow:
        if json_out:
            print_json(detail)
        else:
            _print_order(detail, parts)
        raise typer.Exit(EXIT_OK)
    summary = detail["summary"]
    if json_out:
        print_json(_result_json(summary))
    else:
        print_outcome(summary, detail.get("task"))
    raise typer.Exit(EXIT_FOR.get(summary["outcome"], EXIT_ERROR))


def events_command(
    follow: Annotated[bool, typer.Option(
        "--follow", "-f", help="keep printing new events as they come (Ctrl-C stops)")]
    = False,
    since: Annotated[int, typer.Option(
        "--since", min=0, help="only events after this event number")] = 0,
    last: Annotated[int | None, typer.Option(
        "--last", min=1, max=1000, help="only the last N of them")] = None,
    mes: MesOpt = MES_URL,
    json_out: Annotated[bool, typer.Option(
        "--json", help="the events as JSON (a list; with --follow one object per line)")]
    = False,
) -> None:
    r"""The plant's event log, in the paper's form: \[module] \[hh:mm:ss] message."""
    seq = since
    try:
        with mes_client(mes) as client:
            params: dict[str, int] = {"since": seq} | ({"last": last} if last else {})
            events = mes_call(client, "GET", "/plant/events", params=params)
            if json_out and not follow:
                print_json(events)
                return
            while True:
                for ev in events:
                    seq = max(seq, int(ev.get("seq") or seq))
                    if json_out:
                        sys.stdout.write(json.dumps(ev, default=str) + "\n")
                        sys.stdout.flush()
                    else:
                        console.print(event_line(ev), highlight=False, markup=False)
                if not follow:
                    return
                time.sleep(POLL_S)
                events = mes_call(client, "GET", "/plant/events", params={"since": seq})
    except KeyboardInterrupt:
        raise typer.Exit(EXIT_OK) from None
    except FlexprodError as exc:
        _client_error(exc, mes)


def _order_action(order_id: int, mes: str, json_out: bool, action: str, done: str) -> None:
    """POST ``/orders/{id}/{action}`` and say what became of the order."""
    try:
        with mes_client(mes) as client:
            order = mes_call(client, "POST", f"/orders/{order_id}/{action}")
    except MesAnswerError as exc:
        if exc.status == 404:
            fail(f"no order {order_id} at the MES at {mes}")
        if exc.status == 409:
            fail(f"order {order_id} cannot be {done}: {exc}")
        _client_error(exc, mes)
    except FlexprodError as exc:
        _client_error(exc, mes)
    if json_out:
        print_json(order)
        return
    console.print(f"Order {order_id} {done} ({order['state']}): "
                  f"{task_title(order.get('task') or '')}", style="bold green",
                  highlight=False, markup=False)
    console.print(f"follow it: flexprod order {order_id} --follow", highlight=False,
                  markup=False)


def approve_command(order_id: OrderIdArg, mes: MesOpt = MES_URL,
                    json_out: JsonOpt = False) -> None:
    """Let an order that awaits approval run (its plan: flexprod order N)."""
    _order_action(order_id, mes, json_out, "approve", "approved")


def recover_command(order_id: OrderIdArg, mes: MesOpt = MES_URL,
                    json_out: JsonOpt = False) -> None:
    """Finish a held order from the plant as it is now, else bring its workpiece back to
    storage (once the cause, a fault or a broken tool, is gone)."""
    _order_action(order_id, mes, json_out, "recover", "recovered")


def cancel_command(order_id: OrderIdArg, mes: MesOpt = MES_URL,
                   json_out: JsonOpt = False) -> None:
    """Cancel an order; a held one first brings its workpiece back to storage."""
    _order_action(order_id, mes, json_out, "cancel", "cancelled")


def register(app: typer.Typer) -> None:
    """Add the commands to the main app, and ``show`` to ``flexprod order``."""
    from flexprod.cli.agent_cmd import order_app

    app.command("status")(status_command)
    app.command("orders")(orders_command)
    app.command("events")(events_command)
    app.command("approve")(approve_command)
    app.command("recover")(recover_command)
    app.command("cancel")(cancel_command)
    order_app.command("show")(order_show)

"""What the console's pages show, computed from what the MES answers (pure functions: the
templates only lay them out, and the tests check them without a browser)."""

from __future__ import annotations

from typing import Any

from flexprod.mes.executor import clock_text
from flexprod.text_safety import strip_control

__all__ = ["STATE_CLASS", "event_lines", "floor_plan", "gantt", "order_page", "progress",
           "schema_fields"]

#: an order's state → its badge (CSS class)
STATE_CLASS = {"received": "wait", "waiting": "wait", "planned": "wait",
               "awaiting_approval": "ask", "running": "run", "done": "ok", "failed": "bad",
               "refused": "bad", "held": "bad", "cancelled": "off"}

_WIDTH = 900  # px the floor plan may take; a layout unit gets at most _CELL
_CELL = 150
_BOX = 150


def progress(detail: dict[str, Any]) -> tuple[int, int]:
    """(steps done, steps) of an order (its jobs' together when it has several)."""
    steps = detail.get("steps") or []
    for job in detail.get("jobs") or []:
        steps = [*steps, *(job.get("steps") or [])]
    return sum(1 for s in steps if s.get("state") == "done"), len(steps)


def floor_plan(plant: dict[str, Any]) -> dict[str, Any]:
    """Boxes on the floor at the modules' layout positions, each with its places and the
    workpieces in them, its state variables, and whether it is busy (``GET /plant``)."""
    modules = plant.get("modules") or []
    xs = [m["position"]["x"] for m in modules] or [0.0]
    ys = [m["position"]["y"] for m in modules] or [0.0]
    x0, y0 = min(xs), min(ys)
    spread = max(max(xs) - x0, max(ys) - y0, 1.0)
    cell = min(_CELL, (_WIDTH - _BOX - 40) / spread)
    boxes = []
    for m in modules:
        status = m.get("status") or {}
        places = status.get("places") or {}
        boxes.append({
            "id": m["id"], "name": m.get("name", m["id"]), "kind": m.get("kind", ""),
            "x": 20 + (m["position"]["x"] - x0) * cell,
            "y": 20 + (m["position"]["y"] - y0) * cell,
            "busy": bool(status.get("busy")),
            "offline": bool((status.get("vars") or {}).get("offline")),
            "vars": {k: v for k, v in (status.get("vars") or {}).items()
                     if not isinstance(v, dict | list)},
            "places": [{"name": p, "workpiece": places.get(p)} for p in m.get("places", [])]
            or [{"name": p, "workpiece": w} for p, w in places.items()],
        })
    width = max((b["x"] for b in boxes), default=0) + _BOX + 20
    height = max((b["y"] for b in boxes), default=0) + 130
    return {"boxes": boxes, "width": width, "height": height}


def event_lines(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """An order's (or the plant's) events in the paper's log form: ``[source] [time] text``."""
    out = []
    for e in events:
        seconds = e.get("plant_time_s", e.get("time_s"))
        who = e.get("module") or e.get("source") or "mes"
        clock = clock_text(seconds) if seconds is not None else ""
        text = strip_control(str(e.get("message", "")))
        # the plant's own lines come in that form already: "[robotino_7] [00:13:35] ..."
        line = text if text.startswith(f"[{who}]") else \
            f"[{who}]" + (f" [{clock}]" if clock else "") + f" {text}"
        out.append({"who": who, "clock": clock, "kind": e.get("kind", ""), "text": text,
                    "line": line})
    return out


def gantt(detail: dict[str, Any]) -> dict[str, Any]:
    """The modules' work over simulated time: one row per module, one bar per call."""
    calls = [c for c in _all_calls(detail)
             if c.get("started_s") is not None and c.get("finished_s") is not None]
    rows: list[str] = []
    for c in calls:
        if c["module"] not in rows:
            rows.append(c["module"])
    # plant time runs on across orders: the axis spans this order's calls
    start = min((float(c["started_s"]) for c in calls), default=0.0)
    end = max((float(c["finished_s"]) for c in calls), default=0.0)
    span = max(end - start, 1.0)
    scale = 700.0 / span
    bars = [{"row": rows.index(c["module"]), "x": 130 + (float(c["started_s"]) - start) * scale,
             "w": max(2.0, (float(c["finished_s"]) - float(c["started_s"])) * scale),
             "label": c["functionality"], "state": c.get("state", ""),
             "title": f"{c['module']}.{c['functionality']} "
                      f"{clock_text(c['started_s'])}–{clock_text(c['finished_s'])}"}
            for c in calls]
    ticks = [{"x": 130 + t * scale, "text": "+" + clock_text(t)} for t in _ticks(span)]
    return {"rows": rows, "bars": bars, "ticks": ticks, "height": 30 + 26 * len(rows),
            "start": clock_text(start), "end": clock_text(end)}


def _ticks(span: float) -> list[float]:
    step = next((s for s in (10, 30, 60, 120, 300, 600, 1800, 3600) if span / s <= 8), 7200)
    return [float(t) for t in range(0, int(span) + 1, step)]


def _all_calls(detail: dict[str, Any]) -> list[dict[str, Any]]:
    calls = list(detail.get("calls") or [])
    for job in detail.get("jobs") or []:
        calls += job.get("calls") or []
    return [c for c in calls if c.get("state") != "superseded"]


def order_page(detail: dict[str, Any]) -> dict[str, Any]:
    """An order's page: its understanding, skill chain, steps with their calls, events, the
    Gantt chart and where its workpieces are now."""
    steps = []
    calls = detail.get("calls") or []
    for s in detail.get("steps") or []:
        steps.append(s | {"calls": [c for c in calls if c["step_idx"] == s["idx"]
                                    and c.get("state") != "superseded"]})
    done, total = progress(detail)
    return {
        "detail": detail, "steps": steps, "done": done, "total": total,
        "chain": [{"skill": s["skill"], "module": s["module"], "state": s["state"]}
                  for s in detail.get("steps") or []],
        "events": event_lines(detail.get("events") or []),
        "gantt": gantt(detail),
        "where": _where(detail),
        "badge": STATE_CLASS.get(detail.get("state", ""), "wait"),
    }


def _where(detail: dict[str, Any]) -> list[dict[str, str]]:
    """The last place of each workpiece the order touched."""
    last: dict[str, dict[str, Any]] = {}
    for loc in detail.get("locations") or []:
        last[loc["workpiece"]] = loc
    for job in detail.get("jobs") or []:
        for loc in job.get("locations") or []:
            last[loc["workpiece"]] = loc
    return [{"workpiece": w, "module": loc["module"], "place": loc.get("place") or ""}
            for w, loc in last.items()]


def schema_fields(schema: dict[str, Any]) -> list[dict[str, Any]]:
    """The fields of one product line, from the plant's order JSON Schema: what the order
    form asks (enums become choices, numbers carry their bounds, unit and default, features
    their parameters)."""
    product = (schema.get("$defs") or {}).get("ProductOrder") or {}
    fields = []
    for name, prop in (product.get("properties") or {}).items():
        fields.append(_field(name, prop))
    return fields


def _field(name: str, prop: dict[str, Any]) -> dict[str, Any]:
    options = [o for o in prop.get("anyOf", [prop]) if o.get("type") != "null"]
    core = options[0] if options else prop
    base = {"name": name, "description": prop.get("description", core.get("description", "")),
            "default": prop.get("default", core.get("default"))}
    if "enum" in core:
        return base | {"kind": "choice", "choices": list(core["enum"]),
                       "optional": len(options) < len(prop.get("anyOf", [prop]))}
    if core.get("type") in ("integer", "number"):
        return base | {"kind": "number", "step": 1 if core["type"] == "integer" else "any",
                       "min": core.get("minimum"), "max": core.get("maximum"),
                       "unit": core.get("x-unit", "")}
    if core.get("type") == "boolean":
        return base | {"kind": "flag"}
    if core.get("type") == "object" and core.get("properties"):
        return base | {"kind": "group", "items": [
            _field(k, v) | {"parameters": [_field(pk, pv) for pk, pv in
                                           (v.get("properties") or {}).items()]}
            for k, v in core["properties"].items()]}
    if core.get("type") == "array" and "enum" in (core.get("items") or {}):
        return base | {"kind": "choices", "choices": list(core["items"]["enum"])}
    return base | {"kind": "text"}

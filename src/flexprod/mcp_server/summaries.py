"""What the MCP tools answer, as plain JSON: the plant in brief, its live state, an order.

Pure functions of the twin's description and the MES's answers, so that what an agent host
is shown can be tested without a server. They say what the plant offers in its own terms
(skills, parameters with units and ranges, materials, stock) and nothing an agent could use
to reach a machine: no URL is ever part of an answer.
"""

from __future__ import annotations

from typing import Any

from flexprod.model.description import ParameterSpec, PlantDescription
from flexprod.model.state import PlantState
from flexprod.twin.view import state_from_statuses

__all__ = ["live_state", "order_brief", "overview", "plant_brief"]


def _parameter(p: ParameterSpec) -> dict[str, Any]:
    out = p.model_dump(exclude_none=True, exclude={"description"})
    if p.description:
        out["description"] = p.description
    return out


def live_state(plant: dict[str, Any]) -> PlantState:
    """The plant state rebuilt from the MES's ``GET /plant`` (every module's live status)."""
    return state_from_statuses({m["id"]: m.get("status") or {}
                                for m in plant.get("modules", [])})


def _stock(state: PlantState) -> list[dict[str, Any]]:
    out = []
    for wp_id, wp in sorted(state.workpieces.items()):
        where = state.location(wp_id)
        out.append(wp.to_dict() | {"at": f"{where.module}/{where.place}" if where else None})
    return out


def overview(desc: PlantDescription, plant: dict[str, Any]) -> dict[str, Any]:
    """Modules and their skills (with parameters), materials, shapes, features, checks, the
    process rules, and the workpieces in the plant now with where they are."""
    return {
        "plant": desc.id, "name": desc.name, "description": desc.description,
        "modules": [{"id": m.id, "name": m.name, "kind": m.kind, "description": m.description,
                     "skills": [{"id": s.id, "name": s.name, "kind": str(s.kind),
                                 "description": s.description,
                                 "parameters": [_parameter(p) for p in s.parameters],
                                 "adds_features": s.adds_features,
                                 "adds_checks": s.adds_checks} for s in m.skills]}
                    for m in desc.modules],
        "materials": [{"name": mat.name, "synonyms": mat.synonyms} for mat in desc.materials],
        "shapes": desc.shapes,
        "features": [f.name for f in desc.features],
        "checks": [c.name for c in desc.checks],
        "rules": [r.text for r in desc.rules],
        "stock": _stock(live_state(plant)),
    }


def plant_brief(plant: dict[str, Any]) -> dict[str, Any]:
    """Every module's live state (busy, state variables, what is at each place) and every
    workpiece with where it is; ``last_event`` is where ``events`` goes on from."""
    modules = {}
    for m in plant.get("modules", []):
        status = m.get("status") or {}
        modules[m["id"]] = {k: status[k] for k in ("busy", "vars", "places", "available",
                                                   "unavailable") if k in status}
    return {"plant": plant.get("plant"), "last_event": plant.get("last_event"),
            "modules": modules, "workpieces": _stock(live_state(plant))}


_ORDER_KEYS = ("id", "state", "reason", "task", "kind", "workpiece", "approval",
               "approved_by", "requested_by", "created_at", "started_at", "finished_at")


def order_brief(detail: dict[str, Any]) -> dict[str, Any]:
    """An order's state, reason, plan (skill steps) and result, without the bulk (calls)."""
    out = {k: detail[k] for k in _ORDER_KEYS if k in detail}
    plan = detail.get("plan") or {}
    steps = detail.get("steps")
    if isinstance(steps, list) and steps and isinstance(steps[0], dict):
        out["steps"] = [{k: s.get(k) for k in ("idx", "skill", "module", "params", "state")
                         if k in s} for s in steps]
    elif plan.get("steps"):
        out["steps"] = [{k: s.get(k) for k in ("skill", "module", "params")}
                        for s in plan["steps"]]
    for key in ("summary", "jobs", "workpieces", "product"):
        if detail.get(key):
            out[key] = detail[key]
    return out

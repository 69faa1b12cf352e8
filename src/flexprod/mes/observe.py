"""Closing the loop: what the MES sees in the plant after a step, against what it asked.

"Done" is observed, not assumed. After every skill step the MES reads the live status of the
modules the step touched (the step's module and the modules its parameters name, which the
order holds while the step runs) and checks the step's goal with the one meaning of a skill
(:func:`flexprod.model.skills.step_done`): where the workpiece must be, what it must have
gained, and, from the events the plant returned with the calls, that the parameters the
order asked for were applied. A call answered "ok" whose effect is missing is a fault
(``effect_missing``). At the end of an order its product is observed once more against the
order's product line.
"""

from __future__ import annotations

from typing import Any

from flexprod.agents.types import SkillStep
from flexprod.model.description import PlantDescription
from flexprod.model.order import ProductOrder, resolve_destination
from flexprod.model.skills import applied_parameters, same_value, step_done
from flexprod.model.state import OUTSIDE, PlantState

__all__ = ["effect_problems", "made_before", "observed_modules", "product_problems",
           "touched_modules"]


def touched_modules(plant: PlantDescription, step: SkillStep) -> list[str]:
    """The module of the step and every module its parameters name (``from``, ``to``)."""
    out = [step.module]
    for value in step.params.values():
        if isinstance(value, str) and plant.module(value) is not None and value not in out:
            out.append(value)
    return out


def observed_modules(plant: PlantDescription, step: SkillStep) -> list[str]:
    """The modules whose status shows a step's goal: its module and, for a transport, the
    destination (the workpiece there has left its source, the plant keeps it in one place);
    a shipped workpiece is seen gone from its source and the robot."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    if skill is not None and skill.kind == "transport":
        dest = step.params.get("to")
        return [step.module] + ([str(dest)] if isinstance(dest, str) and dest != step.module
                                and plant.module(dest) is not None else [])
    return touched_modules(plant, step)


def _applied(plant: PlantDescription, step: SkillStep, wp_id: str,
             events: list[dict[str, Any]]) -> list[str]:
    """Order parameters of the step the plant's events do not show applied."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    if mod is None or skill is None or skill.kind != "process" or not events:
        return []
    applied = applied_parameters(plant, events, wp_id)
    out = []
    for feature in skill.adds_features:
        got = applied.get(feature, {})
        for name, value in step.params.items():
            if name in got and not same_value(value, got[name]):
                out.append(f"{feature} was made with {name} {got[name]}, the step asked for "
                           f"{value}")
            elif name not in got and any(name in (e.get("params") or {}) for e in events):
                out.append(f"{feature}: the plant applied no {name} (asked {value})")
    return out


def made_before(plant: PlantDescription, step: SkillStep, wp_id: str, state: PlantState,
                earlier: list[dict[str, Any]]) -> bool:
    """Whether the step's own earlier calls (``earlier``: their events) already made what
    its skill adds, with the step's parameters, and the plant still shows it on the
    workpiece at the module. A re-plan then only has to release the workpiece: the goal
    alone would ask for the feature again (as a rework does), and it would be made twice."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    wp = state.workpieces.get(wp_id)
    where = state.location(wp_id)
    if skill is None or skill.kind not in ("check", "process") or wp is None \
            or where is None or where.module != step.module:
        return False
    adds = set(skill.adds_features) | set(skill.adds_checks)
    made = {name for e in earlier if wp_id in (e.get("workpiece"), *(e.get("workpieces") or []))
            for key in ("added_features", "added_checks")
            for name in ((e.get("data") or {}).get(key) or [])}
    return bool(adds) and adds <= made and adds <= {*wp.features, *wp.checks} \
        and not _applied(plant, step, wp_id, earlier)


def effect_problems(plant: PlantDescription, step: SkillStep, wp_id: str, seen: PlantState,
                    events: list[dict[str, Any]]) -> list[str]:
    """What the step should have done and the plant does not show (``[]``: it did it).

    ``seen`` holds only the touched modules; a shipped workpiece is one that none of them
    holds any more."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    if mod is None or skill is None:
        return [f"the twin has no skill {step.skill} on {step.module}"]
    where = seen.location(wp_id)
    if skill.kind == "ship":
        if where is not None:
            return [f"{wp_id} is still at {where.module}/{where.place}, it should have left "
                    "the production area"]
        return []
    done = step_done(plant, mod, skill, step.params, wp_id)
    out: list[str] = []
    if done is None or not done(seen):
        at = "in none of the modules the step touched" if where is None else \
            f"at {where.module}/{where.place}"
        wp = seen.workpieces.get(wp_id)
        has = ", ".join(sorted([*wp.features, *wp.checks])) if wp else "nothing seen"
        adds = ", ".join([*skill.adds_features, *skill.adds_checks])
        want = f" with {adds}" if adds else ""
        out.append(f"after {step.skill} on {step.module} the plant shows {wp_id} {at} "
                   f"({has}); the step's goal is it{want} at its destination")
    return out + _applied(plant, step, wp_id, events)


def product_problems(plant: PlantDescription, product: ProductOrder | None, wp_id: str,
                     seen: PlantState, events: list[dict[str, Any]]) -> list[str]:
    """How the workpiece the plant shows at the end differs from the order's product line."""
    if product is None:
        return []
    where = seen.location(wp_id)
    wp = seen.workpieces.get(wp_id)
    out: list[str] = []
    module, slot = resolve_destination(plant, product.destination)
    if module == OUTSIDE:
        if where is not None:
            out.append(f"{wp_id} is at {where.module}/{where.place}, the order ships it")
        return out
    if where is None or wp is None:
        return [f"{wp_id} is nowhere the plant shows (the order puts it in {module})"]
    if where.module != module or (slot is not None and where.place != slot):
        out.append(f"{wp_id} is at {where.module}/{where.place}, the order puts it in "
                   f"{module}" + (f"/{slot}" if slot else ""))
    missing = sorted(set(product.features) - set(wp.features))
    if missing:
        out.append(f"{wp_id} lacks {', '.join(missing)}")
    applied = applied_parameters(plant, events, wp_id) if events else {}
    for feature, params in product.features.items():
        for name, value in params.items():
            got = applied.get(feature, {}).get(name)
            if events and got is not None and not same_value(value, got):
                out.append(f"{wp_id}: {feature} has {name} {got}, the order asks for {value}")
    return out

"""Helpers for the plant tests: enumerating calls from a description, a small BFS, goals.

Nothing here knows the reference plant: calls are enumerated from parameter types (enum
values, module ids, defaults), goals come from the skill kinds of docs/architecture.md.
"""

from __future__ import annotations

import asyncio
import itertools
import json
from collections import deque
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

from flexprod.errors import PlantError
from flexprod.model.description import ModuleSpec, ParameterSpec, PlantDescription, SkillSpec
from flexprod.model.expressions import PlaceRef
from flexprod.model.semantics import apply_call, handover_ready, skill_applicable
from flexprod.model.state import PlantState, WorkpieceState

T = TypeVar("T")
Call = tuple[str, dict[str, Any]]


def run(coro: Coroutine[Any, Any, T]) -> T:
    return asyncio.run(coro)


def param_choices(par: ParameterSpec, plant: PlantDescription) -> list[Any]:
    """Values worth trying for one parameter: every enum value / module id, else one value."""
    if par.enum:
        return list(par.enum)
    if par.type == "module":
        return [m.id for m in plant.modules]
    if par.type == "bool":
        return [True, False]
    if par.default is not None:
        return [par.default]
    if par.type in ("int", "float"):
        return [par.minimum if par.minimum is not None else 1]
    return ["x"]


def candidate_calls(plant: PlantDescription, mod: ModuleSpec) -> list[Call]:
    calls: list[Call] = []
    for func in mod.functionalities:
        names = [p.name for p in func.parameters]
        for values in itertools.product(*(param_choices(p, plant) for p in func.parameters)):
            calls.append((func.name, dict(zip(names, values, strict=True))))
    return calls


def state_key(state: PlantState) -> str:
    return json.dumps(state.to_dict(), sort_keys=True)


def bfs(plant: PlantDescription, start: PlantState, module_id: str,
        goal: Callable[[PlantState], bool], max_depth: int = 12) -> list[Call] | None:
    """The shortest sequence of the module's calls from ``start`` to a state meeting ``goal``."""
    mod = plant.module(module_id)
    assert mod is not None
    calls = candidate_calls(plant, mod)
    seen = {state_key(start)}
    queue: deque[tuple[PlantState, list[Call]]] = deque([(start, [])])
    while queue:
        state, path = queue.popleft()
        if goal(state):
            return path
        if len(path) >= max_depth:
            continue
        for name, params in calls:
            try:
                nxt = apply_call(plant, state, module_id, name, params).state
            except PlantError:
                continue
            key = state_key(nxt)
            if key not in seen:
                seen.add(key)
                queue.append((nxt, [*path, (name, params)]))
    return None


def place_workpiece(state: PlantState, wp_id: str, module: str, place: str) -> PlantState:
    """A copy of ``state`` with the workpiece moved (test set-up, not a plant operation)."""
    new = state.copy()
    ref = new.location(wp_id)
    assert ref is not None and ref.module is not None
    new.places[ref.module][ref.place] = None
    new.places[module][place] = wp_id
    new.check_invariant()
    return new


def workpiece_for(plant: PlantDescription, state: PlantState, mod: ModuleSpec,
                  skill: SkillSpec) -> str:
    """A stock workpiece the skill can be applied to (flagging it returned if the skill
    wants that), chosen from the description's material limits and skill preconditions."""
    allowed = mod.material_limits.get(skill.material_limit) if skill.material_limit else None
    for wp_id, wp in state.workpieces.items():
        if allowed is not None and wp.material not in allowed:
            continue
        for returned in (False, True):
            trial = WorkpieceState(**{**wp.__dict__, "returned": returned})
            if not skill_applicable(skill, trial):
                wp.returned = returned
                return wp_id
    raise AssertionError(f"no stock workpiece fits skill {skill.id}")


def skill_goal(plant: PlantDescription, mod: ModuleSpec, skill: SkillSpec, wp_id: str,
               to: str | None = None) -> Callable[[PlantState], bool]:
    """What an operator must reach for the skill (docs/architecture.md, skill goals)."""
    if skill.kind == "retrieve":
        return lambda s: s.location(wp_id) == PlaceRef(mod.id, mod.working_place)
    if skill.kind == "store":
        return lambda s: (ref := s.location(wp_id)) is not None and ref.module == mod.id \
            and ref.place != mod.working_place
    if skill.kind == "transport":
        dest = plant.module(str(to))
        assert dest is not None
        return lambda s: s.location(wp_id) == PlaceRef(dest.id, dest.working_place)
    if skill.kind == "ship":
        return lambda s: wp_id in s.outside

    def done(s: PlantState) -> bool:
        wp = s.workpieces[wp_id]
        return (s.location(wp_id) == PlaceRef(mod.id, mod.working_place)
                and set(skill.adds_features) <= set(wp.features)
                and set(skill.adds_checks) <= set(wp.checks)
                and handover_ready(plant, s, mod.id))

    return done

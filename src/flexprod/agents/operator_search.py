"""The built-in operator: the module's functionality calls that realise a skill, by search.

A breadth-first search over the plant state, whose moves are the functionalities listed in the
skill's ``realised_by`` with candidate parameter values, applied with the shared semantics
(:func:`flexprod.model.semantics.apply_call`: exactly what the plant enforces). The goal comes
from the skill's kind (docs/architecture.md):

- ``retrieve`` (``workpiece``): the workpiece is at the module's working place;
- ``store`` (``workpiece``): it is in one of the module's other places;
- ``transport`` (``from``, ``to``): the workpiece that was at ``from``'s working place is at
  ``to``'s working place;
- ``ship`` (``from``): the workpiece is outside the production area;
- ``check`` / ``process``: the workpiece at the working place has the skill's checks/features
  and the module's handover condition holds again.
"""

from __future__ import annotations

import itertools
import re
from collections import deque
from collections.abc import Callable
from typing import Any

from flexprod.agents.types import FunctionalityCall, SkillStep
from flexprod.errors import PlanRefused, PlantError
from flexprod.model.description import (
    FunctionalitySpec,
    ModuleSpec,
    ParameterSpec,
    PlantDescription,
    SkillSpec,
)
from flexprod.model.semantics import apply_call, handover_ready
from flexprod.model.skills import step_done
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant

__all__ = ["call_description", "describe_goal", "effect_calls", "given_params", "goal_test",
           "release_calls", "search_calls", "step_skill", "workpiece_of"]

_MAX_NODES = 20000


def step_skill(plant: PlantDescription, step: SkillStep) -> tuple[ModuleSpec, SkillSpec]:
    """The module and skill a step names; :class:`PlanRefused` if the plant has neither
    (an agent's step is refused, not crashed on)."""
    mod = plant.module(step.module)
    if mod is None:
        raise PlanRefused(f"unknown module {step.module!r}")
    skill = mod.skill(step.skill)
    if skill is None:
        raise PlanRefused(f"module {mod.id} has no skill {step.skill!r}")
    return mod, skill


def workpiece_of(plant: PlantDescription, state: PlantState, step: SkillStep) -> str | None:
    """The workpiece a skill step is about: its ``workpiece`` param, or what sits at ``from``,
    or what sits at the module's working place."""
    if "workpiece" in step.params and step.params["workpiece"]:
        return str(step.params["workpiece"])
    src = step.params.get("from")
    mod = plant.module(str(src)) if src else plant.module(step.module)
    if mod is None:
        return None
    return state.places.get(mod.id, {}).get(mod.working_place)


def goal_test(plant: PlantDescription, state: PlantState,
              step: SkillStep) -> Callable[[PlantState], bool]:
    """A predicate on states: has the skill step been carried out? (see the module doc)"""
    mod, skill = step_skill(plant, step)
    wp_id = workpiece_of(plant, state, step)
    if wp_id is None:
        raise PlanRefused(f"{step.skill} on {step.module}: there is no workpiece to work on")
    done = step_done(plant, mod, skill, step.params, wp_id)
    if done is None:
        raise PlanRefused(f"{step.skill}: unknown destination {step.params.get('to')!r}")
    return done


_ADDS = re.compile(r"add_(?:feature|check)\(\s*['\"](\w+)['\"]\s*\)")


def effect_calls(plant: PlantDescription, state: PlantState, step: SkillStep) -> frozenset[str]:
    """Functionalities of which one must be called when the workpiece already has what a
    check or process skill adds: a quality test after reprocessing, polishing *again*.

    Empty when the skill's goal does not already hold (reaching it calls one anyway)."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    if mod is None or skill is None or skill.kind not in ("check", "process"):
        return frozenset()
    wp_id = workpiece_of(plant, state, step)
    wp = state.workpieces.get(wp_id) if wp_id else None
    adds = set(skill.adds_features) | set(skill.adds_checks)
    if wp is None or not adds or not adds <= set(wp.features) | set(wp.checks):
        return frozenset()
    out = set()
    for name in skill.realised_by:
        func = mod.functionality(name)
        if func is not None and any(m in adds for e in func.effects
                                    for m in _ADDS.findall(e.expr)):
            out.add(name)
    return frozenset(out)


def describe_goal(plant: PlantDescription, step: SkillStep) -> str:
    """The goal of a skill step in plain words (for prompts and violation messages)."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    if mod is None or skill is None:
        return f"{step.skill} on {step.module}"

    def name(mid: object) -> str:
        other = plant.module(str(mid))
        return other.name if other is not None else str(mid)

    if skill.kind == "transport":
        return (f"the workpiece at the {name(step.params.get('from'))} is at the "
                f"{name(step.params.get('to'))}")
    if skill.kind == "ship":
        return "the workpiece has left the production area"
    if skill.kind == "retrieve":
        return (f"workpiece {step.params.get('workpiece')} is at the {mod.name}'s "
                f"{mod.working_place}")
    if skill.kind == "store":
        return f"workpiece {step.params.get('workpiece')} is stored in a slot of the {mod.name}"
    added = ", ".join(skill.adds_features + skill.adds_checks)
    return f"the workpiece at the {mod.name} is {added} and ready for handover"


def _values(par: ParameterSpec, plant: PlantDescription, hints: list[str] | None) -> list[Any]:
    """Candidate values of one parameter, the most likely first; module parameters are
    restricted to ``hints`` (the modules the step names) unless ``hints`` is None."""
    if par.type == "module":
        ids = [m.id for m in plant.modules]
        if hints is not None:
            return [h for h in hints if h in ids]
        return ids
    if par.enum:
        first = [par.default] if par.default in par.enum else []
        return first + [v for v in par.enum if v not in first]
    if par.default is not None:
        return [par.default]
    if not par.required:
        return [None]
    if par.type in ("int", "float") and par.minimum is not None:
        return [int(par.minimum) if par.type == "int" else par.minimum]
    if par.type == "bool":
        return [False, True]
    return []


def given_params(plant: PlantDescription, step: SkillStep) -> dict[str, Any]:
    """The parameters a step gives for its calls (an order's ``diameter_mm``, a store's
    ``slot``): every name a realising functionality takes, except module references."""
    mod = plant.module(step.module)
    skill = mod.skill(step.skill) if mod else None
    if mod is None or skill is None:
        return {}
    names = {p.name for name in skill.realised_by if (f := mod.functionality(name))
             for p in f.parameters if p.type not in ("module", "workpiece")}
    own = {p.name for p in skill.parameters}
    return {k: v for k, v in step.params.items() if k in names and k not in own
            and v is not None}


def _param_sets(func: FunctionalitySpec, plant: PlantDescription,
                hints: list[str] | None, given: dict[str, Any] | None = None
                ) -> list[dict[str, Any]]:
    names = [p.name for p in func.parameters]
    given = given or {}
    choices = [[given[p.name]] if p.name in given else _values(p, plant, hints)
               for p in func.parameters]
    out = []
    for combo in itertools.product(*choices):
        out.append({n: v for n, v in zip(names, combo, strict=True) if v is not None})
    return out


_Key = tuple[Any, ...]


def _key(state: PlantState, module_id: str, wp_id: str) -> _Key:
    """What a module's own calls can change: its variables, the places, the workpiece."""
    wp = state.workpieces.get(wp_id)
    own = state.vars.get(module_id, {})
    return (tuple((k, repr(v)) for k, v in own.items()),
            tuple(tuple(p.values()) for p in state.places.values()), tuple(state.outside),
            tuple(sorted(wp.features)) if wp else (), tuple(sorted(wp.checks)) if wp else ())


def call_description(plant: PlantDescription, mod: ModuleSpec, func: FunctionalitySpec,
                     params: dict[str, Any]) -> str:
    """A one-line description of a call, naming the modules its parameters refer to."""
    text = func.description[:1].upper() + func.description[1:]
    extras = []
    for par in func.parameters:
        if par.name not in params or params[par.name] is None:
            continue
        value = params[par.name]
        if par.type == "module" and plant.module(str(value)) is not None:
            extras.append(f"{par.name}: the {plant.module(str(value)).name}")  # type: ignore[union-attr]
        elif par.default is None or value != par.default:
            extras.append(f"{par.name}: {value}")
    return text + (f" ({', '.join(extras)})" if extras else "")


def search_calls(twin: TwinPlant, state: PlantState, step: SkillStep) -> list[FunctionalityCall]:
    """The fewest calls of the module's functionalities that reach the skill's goal.

    Raises :class:`PlanRefused` if no sequence of at most the search budget reaches it.
    """
    plant = twin.description
    mod, skill = step_skill(plant, step)
    goal = goal_test(plant, state, step)
    wp_id = workpiece_of(plant, state, step) or ""
    hints = [str(v) for k, v in step.params.items()
             if plant.module(str(v)) is not None] or [mod.id]
    funcs = [f for name in dict.fromkeys(skill.realised_by)
             if (f := mod.functionality(name)) is not None]
    chain = None
    must = effect_calls(plant, state, step)
    given = given_params(plant, step)
    for restrict in (hints, None):  # the modules the step names first, then any module
        moves = [(f, p) for f in funcs for p in _param_sets(f, plant, restrict, given)]
        chain = _bfs(plant, state, mod, moves, goal, wp_id,
                     _MAX_NODES if restrict is not None else _MAX_NODES // 10, must,
                     frozenset(given))
        if chain is not None or not any(p.type == "module" for f in funcs
                                        for p in f.parameters):
            break
    if chain is None:
        raise PlanRefused(f"{step.skill} on {step.module}: no sequence of "
                          f"{', '.join(f.name for f in funcs)} reaches the goal "
                          f"({describe_goal(plant, step)}) from the current state")
    return _calls_of(twin, mod, chain)


def _calls_of(twin: TwinPlant, mod: ModuleSpec,
              chain: list[tuple[FunctionalitySpec, dict[str, Any]]]) -> list[FunctionalityCall]:
    """A found chain as the calls to send: the twin's URL, the parameters that are set."""
    calls = []
    for i, (func, params) in enumerate(chain, start=1):
        url = twin.url(mod.id, func.name)
        if url is None:
            raise PlanRefused(f"the twin holds no URL for {mod.id}.{func.name}")
        shown = {p.name: params[p.name] for p in func.parameters
                 if params.get(p.name) is not None}
        calls.append(FunctionalityCall(step=i, description=call_description(
            twin.description, mod, func, shown), action=func.name, params=shown, url=url))
    return calls


def release_calls(twin: TwinPlant, state: PlantState, module_id: str,
                  broken: frozenset[str] = frozenset()) -> list[FunctionalityCall]:
    """The fewest calls of a module's own functionalities (none of ``broken``) after which
    it may hand its workpiece over (its ``handover`` condition), changing nothing of the
    workpiece: how a stranded piece is got out of a machine that stopped mid-process.

    Empty if it is ready already; :class:`PlanRefused` if no sequence gets it there."""
    plant = twin.description
    mod = plant.module(module_id)
    if mod is None:
        raise PlanRefused(f"unknown module {module_id!r}")
    if handover_ready(plant, state, module_id):
        return []
    wp_id = state.places.get(module_id, {}).get(mod.working_place) or ""
    before = state.workpieces.get(wp_id)

    def ready(st: PlantState) -> bool:
        wp = st.workpieces.get(wp_id)
        same = before is None or (wp is not None and wp.features == before.features
                                  and wp.checks == before.checks)
        return same and st.location(wp_id) == state.location(wp_id) and \
            handover_ready(plant, st, module_id)

    funcs = [f for c in mod.components for f in c.functionalities if f.name not in broken]
    moves = [(f, p) for f in funcs for p in _param_sets(f, plant, [module_id])]
    chain = _bfs(plant, state, mod, moves, ready, wp_id)
    if chain is None:
        raise PlanRefused(f"{module_id} cannot be made ready to hand {wp_id or 'its piece'} "
                          f"over ({mod.handover.text if mod.handover else 'no condition'})")
    return _calls_of(twin, mod, chain)


def _bfs(plant: PlantDescription, state: PlantState, mod: ModuleSpec,
         moves: list[tuple[FunctionalitySpec, dict[str, Any]]],
         goal: Callable[[PlantState], bool], wp_id: str, max_nodes: int = _MAX_NODES,
         must: frozenset[str] = frozenset(), given: frozenset[str] = frozenset()
         ) -> list[tuple[FunctionalitySpec, dict[str, Any]]] | None:
    """Breadth-first search for the fewest calls reaching the goal (with one of ``must``
    called on the way, if given, and every ``given`` parameter passed to some call, so
    that what the order asks for reaches the plant even when a module is already set)."""
    def others(st: PlantState) -> list[tuple[str, str, str]]:
        return [(m, p, h) for m, places in st.places.items() for p, h in places.items()
                if h is not None and h != wp_id]

    fixed = others(state)  # an operator never moves another workpiece out of its way
    start_key: _Key = (_key(state, mod.id, wp_id), not must, frozenset[str]())
    parents: dict[_Key, tuple[_Key, FunctionalitySpec, dict[str, Any]] | None] = {start_key: None}
    states = {start_key: state}
    queue = deque([start_key])
    found: _Key | None = start_key if goal(state) and not must and not given else None
    while queue and found is None and len(parents) < max_nodes:
        key = queue.popleft()
        cur = states.pop(key)
        for func, params in moves:
            try:
                res = apply_call(plant, cur, mod.id, func.name, params)
            except PlantError:
                continue
            called = bool(key[1]) or func.name in must
            used = key[2] | (given & set(params))
            nkey = (_key(res.state, mod.id, wp_id), called, used)
            if nkey in parents or others(res.state) != fixed:
                continue
            parents[nkey] = (key, func, res.params)
            if called and used == given and goal(res.state):
                found = nkey
                break
            states[nkey] = res.state
            queue.append(nkey)
    if found is None:
        return None
    chain: list[tuple[FunctionalitySpec, dict[str, Any]]] = []
    k: _Key = found
    while (link := parents[k]) is not None:
        k, func, params = link
        chain.append((func, params))
    chain.reverse()
    return chain

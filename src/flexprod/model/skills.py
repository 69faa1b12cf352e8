"""What a skill means, written once for every layer.

A skill's ``kind`` says how it treats the workpiece: ``retrieve`` brings it from a slot to the
module's working place, ``store`` puts it from there into a free slot, ``transport`` carries it
between working places, ``ship`` takes it out of the production area, ``check`` and ``process``
add the skill's checks and features at the working place. Which parameters a skill takes from
an order, which functionality call made a feature, whether a process rule applies to a
workpiece and why a material cannot be worked: the planner, the verifier, the operator search,
the benchmark's skill simulation and judge, and the MES locks all ask here.

Order parameters are read from the twin, never listed in code: they are the parameters of the
functionalities that realise a skill, except module references (where to go is the plan's
business) and parameters whose value the skill itself forces (``select_tool(tool)`` when the
drilling call requires ``tool == 'drill'``).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from flexprod.errors import ExpressionError
from flexprod.model.description import (
    FunctionalitySpec,
    ModuleSpec,
    ParameterSpec,
    PlantDescription,
    RuleSpec,
    SkillSpec,
)
from flexprod.model.expressions import PlaceRef, parse_condition, parse_effect
from flexprod.model.semantics import handover_ready
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState

__all__ = [
    "MOVER_KINDS",
    "CallMeaning",
    "applied_parameters",
    "call_meaning",
    "destination_parameter",
    "destinations",
    "feature_parameters",
    "is_mover",
    "material_limit_reason",
    "order_parameters",
    "rule_applies",
    "same_value",
    "skills_adding",
    "slot_names",
    "step_done",
    "step_parameters",
    "storage_modules",
]

#: skill kinds that carry the workpiece (a robot); every other kind works at a station
MOVER_KINDS = frozenset({"transport", "ship"})


def is_mover(mod: ModuleSpec) -> bool:
    """Whether a module carries workpieces (has a transport or ship skill)."""
    return any(s.kind in MOVER_KINDS for s in mod.skills)


def storage_modules(plant: PlantDescription) -> list[ModuleSpec]:
    """Modules that store products: a ``store`` skill and at least one slot."""
    return [m for m in plant.modules
            if any(s.kind == "store" for s in m.skills) and len(m.places) > 1]


def slot_names(mod: ModuleSpec) -> list[str]:
    """The places of a module other than its working place (a storage's slots)."""
    return [p.name for p in mod.places[1:]]


def skills_adding(plant: PlantDescription, feature: str) -> list[tuple[ModuleSpec, SkillSpec]]:
    """The process skills that add a feature, in the twin's order."""
    return [(m, s) for m in plant.modules for s in m.skills
            if s.kind == "process" and feature in s.adds_features]


def material_limit_reason(mod: ModuleSpec, skill: SkillSpec, material: str) -> str | None:
    """The plain-words reason a skill cannot be applied to a material, or ``None``."""
    if skill.material_limit is None:
        return None
    allowed = mod.material_limits.get(skill.material_limit, [])
    if material in allowed:
        return None
    return (f"{skill.name} ({skill.id}) is not possible for {material}: the {mod.name}'s "
            f"technical data allows {skill.material_limit} only for {', '.join(allowed)}")


class _WorkpieceScope:
    def __init__(self, wp: WorkpieceState):
        self.wp = wp

    def lookup(self, name: str) -> Any:
        if name == "wp":
            return self.wp
        raise KeyError(name)

    def call(self, name: str, args: list[Any]) -> Any:
        if name == "len":
            return len(args[0]) if args[0] is not None else 0
        raise ExpressionError(f"{name}() cannot be used in a rule condition")


def rule_applies(rule: RuleSpec, initial: WorkpieceState) -> bool:
    """Whether a rule's ``when`` holds for the workpiece as the process found it (a rule
    whose condition cannot be evaluated applies: a rule is never dropped silently)."""
    when = rule.params.get("when")
    if not when:
        return True
    try:
        return parse_condition(str(when)).holds(_WorkpieceScope(initial))
    except ExpressionError:
        return True


# --- parameters -------------------------------------------------------------------------------


def _functionalities(mod: ModuleSpec, skill: SkillSpec) -> list[FunctionalitySpec]:
    return [f for name in dict.fromkeys(skill.realised_by)
            if (f := mod.functionality(name)) is not None]


def _compared_constants(tree: ast.AST) -> dict[str, set[Any]]:
    """``var == 'c'`` comparisons in a condition: variable -> the constants it must equal."""
    out: dict[str, set[Any]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare) and len(node.ops) == 1 \
                and isinstance(node.ops[0], ast.Eq):
            left, right = node.left, node.comparators[0]
            if isinstance(right, ast.Name) and isinstance(left, ast.Constant):
                left, right = right, left
            if isinstance(left, ast.Name) and isinstance(right, ast.Constant):
                out.setdefault(left.id, set()).add(right.value)
    return out


def _forced(mod: ModuleSpec, skill: SkillSpec) -> set[str]:
    """Parameters a skill fixes itself: assigned to a state variable that another of its
    calls requires to be one constant (``tool = tool`` and ``tool == 'drill'``)."""
    funcs = _functionalities(mod, skill)
    required: dict[str, set[Any]] = {}
    for func in funcs:
        for clause in func.preconditions:
            for var, values in _compared_constants(parse_condition(clause.expr).tree).items():
                required.setdefault(var, set()).update(values)
    forced: set[str] = set()
    for func in funcs:
        names = {p.name for p in func.parameters}
        for clause in func.effects:
            eff = parse_effect(clause.expr)
            if eff.target in required and eff.args and isinstance(eff.args[0], ast.Name) \
                    and eff.args[0].id in names:
                forced.add(eff.args[0].id)
    return forced


def destination_parameter(mod: ModuleSpec, skill: SkillSpec) -> ParameterSpec | None:
    """The parameter of a store skill's calls that names the slot (its values are slots)."""
    if skill.kind != "store":
        return None
    slots = set(slot_names(mod))
    for func in _functionalities(mod, skill):
        for par in func.parameters:
            if par.enum and set(par.enum) <= slots:
                return par
    return None


def order_parameters(mod: ModuleSpec, skill: SkillSpec) -> list[ParameterSpec]:
    """The parameters an order may set for a check or process skill, in call order."""
    if skill.kind not in ("check", "process"):
        return []
    forced = _forced(mod, skill)
    out: dict[str, ParameterSpec] = {}
    for func in _functionalities(mod, skill):
        for par in func.parameters:
            if par.type not in ("module", "workpiece") and par.name not in forced:
                out.setdefault(par.name, par)
    return list(out.values())


def step_parameters(mod: ModuleSpec, skill: SkillSpec) -> list[ParameterSpec]:
    """Everything a plan step of this skill may carry: the skill's own parameters, the order
    parameters, and a store's destination slot."""
    own = {p.name: p for p in skill.parameters}
    for par in order_parameters(mod, skill):
        own.setdefault(par.name, par)
    dest = destination_parameter(mod, skill)
    if dest is not None:
        own.setdefault(dest.name, dest.model_copy(update={"required": False}))
    return list(own.values())


def feature_parameters(plant: PlantDescription, feature: str
                       ) -> dict[str, tuple[ModuleSpec, ParameterSpec]]:
    """The order parameters of a feature, with the module that takes each (the first skill
    adding the feature that has it)."""
    out: dict[str, tuple[ModuleSpec, ParameterSpec]] = {}
    for mod, skill in skills_adding(plant, feature):
        for par in order_parameters(mod, skill):
            out.setdefault(par.name, (mod, par))
    return out


def same_value(want: Any, got: Any) -> bool:
    """Whether a parameter value is the one asked for: numbers within a small tolerance (an
    inch converted to mm), words regardless of case."""
    if isinstance(want, bool) or isinstance(got, bool):
        return bool(want == got)
    if isinstance(want, int | float):
        try:
            return math.isclose(float(want), float(got), rel_tol=1e-3, abs_tol=1e-3)
        except (TypeError, ValueError):
            return False
    return str(want).strip().lower() == str(got).strip().lower()


# --- what a call did ----------------------------------------------------------------------------


@dataclass(frozen=True)
class CallMeaning:
    """What one functionality adds, and the kinds of the skills it realises on its module."""

    features: frozenset[str]
    checks: frozenset[str]
    kinds: frozenset[str]


def call_meaning(mod: ModuleSpec, func: FunctionalitySpec) -> CallMeaning:
    """Read from the functionality's effects (``add_feature('x')``) and the module's skills."""
    feats: set[str] = set()
    chks: set[str] = set()
    for clause in func.effects:
        eff = parse_effect(clause.expr)
        if eff.function in ("add_feature", "add_check") and eff.args:
            arg = eff.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                (feats if eff.function == "add_feature" else chks).add(arg.value)
    kinds = {s.kind for s in mod.skills if func.name in s.realised_by}
    return CallMeaning(frozenset(feats), frozenset(chks), frozenset(kinds))


def applied_parameters(plant: PlantDescription, events: Iterable[dict[str, Any]],
                       product: str) -> dict[str, dict[str, Any]]:
    """The parameters the plant applied to each feature of a product, read from the event log.

    A feature's parameters are those in force when the call that made it ran: the latest
    value of each of the feature's order parameters among the calls of the visit
    (consecutive calls at one module) up to that call, else the module's variable of that
    name when the call ran (``data.vars`` of its event: the colour left loaded by an earlier
    order), and what the calls its skill makes after it set (the drying after a coat). So a
    drilling's depth is not the depth of the milling after it, nor a coat's colour the
    logo's painted next; the last visit that made a feature wins (rework).
    """
    visits: list[tuple[str, list[dict[str, Any]]]] = []
    for ev in events:
        if ev.get("kind") != "call" or ev.get("workpiece") != product:
            continue
        module = str(ev.get("module"))
        if not visits or visits[-1][0] != module:
            visits.append((module, []))
        visits[-1][1].append(ev)
    out: dict[str, dict[str, Any]] = {}
    for module, calls in visits:
        mod = plant.module(module)
        if mod is None or module == OUTSIDE:
            continue
        in_force: dict[str, Any] = {}  # the latest value of each parameter in this visit
        open_: dict[str, str] = {}  # the features the last making call made -> that call
        for ev in calls:
            params = {k: v for k, v in (ev.get("params") or {}).items() if v is not None}
            in_force.update(params)
            func = mod.functionality(str(ev.get("functionality")))
            makes = call_meaning(mod, func).features if func else frozenset()
            made_with = (ev.get("data") or {}).get("vars") or {}
            if makes and func is not None:
                open_ = {f: func.name for f in makes}
            for feature in sorted(makes):
                # a value no call of the visit set is the module's own (a colour loaded
                # for an earlier order), as the event of the call that made it says
                out[feature] = {k: v for k, v in {**made_with, **in_force}.items()
                                if k in _feature_parameters(mod, feature)}
            for feature, maker in open_.items() if not makes else ():
                if _finishes(mod, feature, maker, func):
                    # a call its skill makes after the feature's (the drying after a coat):
                    # what it sets is the feature's too
                    out[feature].update((k, v) for k, v in params.items()
                                        if k in _feature_parameters(mod, feature))
    return out


def _feature_parameters(mod: ModuleSpec, feature: str) -> set[str]:
    return {p.name for s in mod.skills if feature in s.adds_features
            for p in order_parameters(mod, s)}


def _finishes(mod: ModuleSpec, feature: str, maker: str, func: FunctionalitySpec | None
              ) -> bool:
    """Whether a call of ``func`` comes after ``maker`` in a skill that adds ``feature``
    (``dry`` after ``coat``; not ``select_color``, which begins the next skill)."""
    return func is not None and any(
        feature in s.adds_features and maker in s.realised_by
        and func.name in s.realised_by[s.realised_by.index(maker) + 1:] for s in mod.skills)


# --- where a skill leaves the workpiece ---------------------------------------------------------


def destinations(plant: PlantDescription, mod: ModuleSpec, skill: SkillSpec,
                 params: dict[str, Any]) -> frozenset[PlaceRef] | None:
    """The places a step of this skill may leave its workpiece in (``None``: unknown module
    in the step). ``retrieve`` → the module's working place; ``store`` → the slot the step
    names, else any slot; ``transport`` → the working place of ``to``; ``ship`` → outside;
    ``check`` and ``process`` → where it is worked on, the module's working place."""
    kind = skill.kind
    if kind == "store":
        dest = destination_parameter(mod, skill)
        slot = params.get(dest.name) if dest is not None else None
        names = [str(slot)] if slot is not None else slot_names(mod)
        return frozenset(PlaceRef(mod.id, n) for n in names)
    if kind == "transport":
        to = plant.module(str(params.get("to")))
        return None if to is None else frozenset({PlaceRef(to.id, to.working_place)})
    if kind == "ship":
        return frozenset({PlaceRef(None, OUTSIDE)})
    return frozenset({PlaceRef(mod.id, mod.working_place)})


def step_done(plant: PlantDescription, mod: ModuleSpec, skill: SkillSpec,
              params: dict[str, Any], wp_id: str) -> Callable[[PlantState], bool] | None:
    """A predicate on states: has a step of this skill been carried out on ``wp_id``? The
    workpiece is at one of the skill's :func:`destinations`; for ``check`` and ``process``
    it has what the skill adds and the module may hand it over again."""
    where = destinations(plant, mod, skill, params)
    if where is None:
        return None
    feats, checks = set(skill.adds_features), set(skill.adds_checks)
    works = skill.kind in ("check", "process")

    def done(state: PlantState) -> bool:
        if wp_id in state.outside:
            return PlaceRef(None, OUTSIDE) in where
        if state.location(wp_id) not in where:
            return False
        if not works:
            return True
        wp = state.workpieces[wp_id]
        return (feats <= set(wp.features) and checks <= set(wp.checks)
                and handover_ready(plant, state, mod.id))

    return done

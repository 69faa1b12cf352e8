"""What a functionality call means: parameter checks, preconditions, effects, duration.

One interpreter serves the simulator (which enforces it) and the agents' verifier and planner
(which predict with it), so a plan the verifier accepts is a plan the plant will run.
All functions are pure: a call never changes the state it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from flexprod.errors import (
    ExpressionError,
    ParameterError,
    PreconditionError,
    UnknownFunctionalityError,
    UnknownModuleError,
)
from flexprod.model.description import (
    FunctionalitySpec,
    ModuleSpec,
    ParameterSpec,
    PlantDescription,
    SkillSpec,
    short_repr,
)
from flexprod.model.expressions import PlaceRef, parse_condition, parse_effect
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState

__all__ = [
    "CallResult",
    "apply_call",
    "call_duration",
    "coerce_value",
    "failed_preconditions",
    "handover_ready",
    "initial_state",
    "resolve",
    "skill_applicable",
    "validate_params",
    "workpiece_at",
]


def initial_state(plant: PlantDescription) -> PlantState:
    """The state a fresh plant starts in: initial variables, the stock in its slots."""
    state = PlantState()
    for mod in plant.modules:
        state.vars[mod.id] = {v.name: v.initial for v in mod.state}
        state.places[mod.id] = {p.name: None for p in mod.places}
    for wp in plant.stock:
        state.workpieces[wp.id] = WorkpieceState(
            id=wp.id, material=wp.material, shape=wp.shape, features=list(wp.features),
            checks=list(wp.checks), returned=wp.returned, rejected=wp.rejected,
        )
        state.places[wp.location.module][wp.location.place] = wp.id
    state.check_invariant()
    return state


def resolve(plant: PlantDescription, module_id: str, name: str) -> tuple[ModuleSpec,
                                                                         FunctionalitySpec]:
    """Find a module's functionality or raise the matching 404-kind error."""
    mod = plant.module(module_id)
    if mod is None:
        raise UnknownModuleError(
            f"unknown module {module_id!r} (modules: {', '.join(m.id for m in plant.modules)})"
        )
    func = mod.functionality(name)
    if func is None:
        raise UnknownFunctionalityError(
            f"module {module_id} has no functionality {name!r} "
            f"(it has: {', '.join(f.name for f in mod.functionalities)})"
        )
    return mod, func


def _finite(value: int | float) -> bool:
    """Whether a number is one a float can hold (JSON integers may have hundreds of digits)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def coerce_value(par: ParameterSpec, value: Any, plant: PlantDescription) -> Any:
    """A value in the parameter's type; :class:`ParameterError` naming what it allows."""
    def bad(msg: str, allowed: Any = None, problem: str = "type") -> ParameterError:
        return ParameterError(f"parameter {par.name!r}: {msg}", parameter=par.name,
                              allowed=allowed, problem=problem)

    if par.type in ("int", "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad(f"expected a number, got {short_repr(value)}",
                      {"minimum": par.minimum, "maximum": par.maximum})
        if not _finite(value):
            raise bad(f"expected a finite number, got {short_repr(value)}", problem="range")
        if par.type == "int":
            if isinstance(value, float) and not value.is_integer():
                raise bad(f"expected an integer, got {short_repr(value)}")
            value = int(value)
        if (par.minimum is not None and value < par.minimum) or (
            par.maximum is not None and value > par.maximum
        ):
            raise bad(f"{value} is out of range [{par.minimum}, {par.maximum}]"
                      + (f" {par.unit}" if par.unit else ""),
                      {"minimum": par.minimum, "maximum": par.maximum}, "range")
        return value
    if par.type == "bool":
        if not isinstance(value, bool):
            raise bad(f"expected true or false, got {short_repr(value)}", [True, False])
        return value
    if not isinstance(value, str):
        raise bad(f"expected a string, got {short_repr(value)}")
    if (par.type == "enum" or par.enum) and value not in (par.enum or []):
        raise bad(f"{short_repr(value)} is not one of {par.enum}", par.enum, "value")
    if par.type == "module":
        ids = [m.id for m in plant.modules]
        if value not in ids:
            raise bad(f"{short_repr(value)} is not a module of this plant", ids, "value")
    return value


def validate_params(func: FunctionalitySpec | SkillSpec | list[ParameterSpec],
                    params: dict[str, Any] | None, plant: PlantDescription) -> dict[str, Any]:
    """Check names, types and ranges; fill defaults. Raise :class:`ParameterError`."""
    params = dict(params or {})
    specs = func if isinstance(func, list) else func.parameters
    known = {p.name: p for p in specs}
    for key in params:
        if key not in known:
            raise ParameterError(
                f"unknown parameter {key!r} (parameters: {', '.join(known) or 'none'})",
                parameter=key, allowed=list(known), problem="unknown",
            )
    out: dict[str, Any] = {}
    for name, par in known.items():
        if name not in params or params[name] is None:
            if par.default is not None:
                out[name] = par.default
                continue
            if par.required:
                raise ParameterError(f"missing parameter {name!r}", parameter=name,
                                     allowed=par.enum, problem="missing")
            out[name] = None
            continue
        out[name] = coerce_value(par, params[name], plant)
    return out


def workpiece_at(state: PlantState, ref: PlaceRef) -> WorkpieceState | None:
    holder = state.holder(ref)
    return None if holder is None else state.workpieces[holder]


@dataclass
class _CallScope:
    plant: PlantDescription
    state: PlantState
    module: ModuleSpec
    params: dict[str, Any]

    def lookup(self, name: str) -> Any:
        if name in self.params:
            return self.params[name]
        own = self.state.vars.get(self.module.id)
        if own is None:  # a partial observation (see PlantState.holder)
            raise PreconditionError(f"the state holds no observation of {self.module.id}")
        if name in own:
            return own[name]
        if name == "wp":
            return workpiece_at(self.state, PlaceRef(self.module.id, self.module.working_place))
        raise KeyError(name)

    def _place(self, value: Any) -> PlaceRef:
        if isinstance(value, PlaceRef):
            return value
        if isinstance(value, str) and value in self.state.places[self.module.id]:
            return PlaceRef(self.module.id, value)
        raise ExpressionError(f"{value!r} is not a place of module {self.module.id}")

    def call(self, name: str, args: list[Any]) -> Any:  # noqa: C901 - a dispatch table
        if name == "holds":
            return self.state.holder(self._place(args[0])) is not None
        if name == "free":
            return self.state.holder(self._place(args[0])) is None
        if name in ("holds_at", "free_at", "at"):
            mod = self.plant.module(str(args[0]))
            if mod is None:
                if name == "at":
                    raise ExpressionError(f"{args[0]!r} is not a module")
                return False  # an unknown module neither holds nor has room for a workpiece
            ref = PlaceRef(mod.id, str(args[1]) if len(args) > 1 else mod.working_place)
            if name == "at":
                return ref
            occupied = self.state.holder(ref) is not None
            return occupied if name == "holds_at" else not occupied
        if name == "outside":
            return PlaceRef(None, OUTSIDE)
        if name == "ready":
            mod = self.plant.module(str(args[0]))
            return mod is not None and handover_ready(self.plant, self.state, mod.id)
        if name == "limits":
            return list(self.module.material_limits.get(str(args[0]), []))
        if name == "kind":
            mod = self.plant.module(str(args[0]))
            return None if mod is None else mod.kind
        if name == "len":
            return len(args[0]) if args[0] is not None else 0
        raise ExpressionError(f"unknown function {name!r}")

    def assign(self, name: str, value: Any) -> None:
        own = self.state.vars[self.module.id]
        if name not in own:
            raise ExpressionError(f"{name!r} is not a state variable of {self.module.id}")
        own[name] = value

    def effect(self, name: str, args: list[Any]) -> None:
        if name == "move":
            src, dst = self._place(args[0]), self._place(args[1])
            wp_id = self.state.holder(src)
            if wp_id is None:
                raise PreconditionError(f"nothing to move at {src.module}/{src.place}")
            if dst.module is None:
                self.state.outside.append(wp_id)
            else:
                if self.state.holder(dst) is not None:
                    raise PreconditionError(f"{dst.module}/{dst.place} is already occupied")
                self.state.places[dst.module][dst.place] = wp_id
            assert src.module is not None
            self.state.places[src.module][src.place] = None
            return
        wp = self.lookup("wp")
        if wp is None:
            raise PreconditionError(f"no workpiece at {self.module.id} for {name}")
        target = wp.features if name == "add_feature" else wp.checks
        if args[0] not in target:
            target.append(str(args[0]))


def handover_ready(plant: PlantDescription, state: PlantState, module_id: str) -> bool:
    """Whether a robot may take a workpiece from, or give one to, this module now."""
    mod = plant.module(module_id)
    if mod is None:
        return False
    if mod.handover is None:
        return True
    return parse_condition(mod.handover.expr).holds(_CallScope(plant, state, mod, {}))


def failed_preconditions(plant: PlantDescription, state: PlantState, module_id: str,
                         name: str, params: dict[str, Any]) -> list[str]:
    """The preconditions (their plain text, or expression) that do not hold; [] if all do."""
    mod, func = resolve(plant, module_id, name)
    scope = _CallScope(plant, state, mod, params)
    return [
        cl.text or cl.expr
        for cl in func.preconditions
        if not parse_condition(cl.expr).holds(scope)
    ]


@dataclass
class CallResult:
    state: PlantState
    params: dict[str, Any]
    duration_s: float


def call_duration(plant: PlantDescription, state: PlantState, module_id: str,
                  func: FunctionalitySpec, params: dict[str, Any]) -> float:
    """The nominal duration (or the duration parameter's value) plus, for a travelling call,
    the distance at the module's speed."""
    duration = func.duration_s
    if func.duration_param is not None and params.get(func.duration_param) is not None:
        duration = float(params[func.duration_param])
    if func.travel_to:
        mod = plant.module(module_id)
        dest = plant.module(str(params.get(func.travel_to)))
        here = plant.module(str(state.vars.get(module_id, {}).get("location")))
        speed = float(mod.technical_data.get("speed_m_s", 0.5)) if mod else 0.5  # type: ignore[arg-type]
        if dest is not None and here is not None and speed > 0:
            dist = math.dist((here.position.x, here.position.y), (dest.position.x, dest.position.y))
            duration += dist / speed
    return round(duration, 3)


def apply_call(plant: PlantDescription, state: PlantState, module_id: str, name: str,
               params: dict[str, Any] | None = None) -> CallResult:
    """Check and apply one call on a copy of ``state``; raise and change nothing on failure."""
    mod, func = resolve(plant, module_id, name)
    clean = validate_params(func, params, plant)
    failed = failed_preconditions(plant, state, module_id, name, clean)
    if failed:
        raise PreconditionError(
            f"{module_id}.{name}: precondition not met: {'; '.join(failed)}",
            state={"vars": state.vars[module_id], "places": state.places[module_id]},
        )
    new = state.copy()
    scope = _CallScope(plant, new, mod, clean)
    for cl in func.effects:
        parse_effect(cl.expr).apply(scope)
    new.check_invariant()
    return CallResult(new, clean, call_duration(plant, state, module_id, func, clean))


class _WorkpieceScope:
    """What a skill-level precondition may read: the workpiece and the step's parameters."""

    def __init__(self, wp: WorkpieceState | None, params: dict[str, Any] | None) -> None:
        self.wp, self.params = wp, params

    def lookup(self, name: str) -> Any:
        if name == "wp":
            return self.wp
        if self.params and name in self.params:
            return self.params[name]
        raise KeyError(name)

    def call(self, name: str, args: list[Any]) -> Any:
        if name == "len":
            return len(args[0]) if args[0] is not None else 0
        raise ExpressionError(f"{name}() cannot be used in a skill precondition")


def skill_applicable(skill: SkillSpec, wp: WorkpieceState | None,
                     params: dict[str, Any] | None = None) -> list[str]:
    """The skill-level preconditions on the workpiece that fail ([] if all hold)."""
    if not skill.preconditions:
        return []
    scope = _WorkpieceScope(wp, params)
    return [cl.text or cl.expr for cl in skill.preconditions
            if not parse_condition(cl.expr).holds(scope)]

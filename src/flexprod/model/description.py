"""The plant description file format: one YAML file describes a whole plant.

It is the single source from which the simulator builds its modules and from which the twin
builds its Asset Administration Shells. The agents never read it: they see the same objects
rebuilt from the AAS by ``flexprod.twin.client``.

Validation happens in two passes: pydantic checks shapes, types and unknown keys; then
:func:`check_references` checks what refers to what (a skill naming a missing functionality, a
duplicate id, an expression using an unknown state variable). Both raise
:class:`~flexprod.errors.DescriptionError` naming the file, the path inside it and the fault.
"""

from __future__ import annotations

import ast
import math
import reprlib
import string
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from flexprod.errors import DescriptionError, ExpressionError
from flexprod.model.expressions import parse_condition, parse_effect
from flexprod.model.recovery import RecoveryPolicy
from flexprod.model.yaml_limits import YamlLimitError, load_yaml_file

__all__ = [
    "Clause",
    "ComponentSpec",
    "DocumentSpec",
    "FunctionalitySpec",
    "MaterialSpec",
    "ModuleSpec",
    "NameplateSpec",
    "ParameterSpec",
    "PlaceSpec",
    "PlantDescription",
    "Position",
    "RuleSpec",
    "SkillKind",
    "SkillSpec",
    "StateVarSpec",
    "TermSpec",
    "WorkpieceBase",
    "WorkpieceSpec",
    "check_references",
    "load_description",
    "parse_description",
    "reference_plant_path",
    "reference_problems",
    "short_repr",
    "yaml_problem",
]

SkillKind = Literal["retrieve", "store", "transport", "ship", "check", "process"]
ParamType = Literal["int", "float", "str", "bool", "enum", "module", "workpiece"]
RuleKind = Literal[
    "starts_with",  # params: kinds: [retrieve]
    "ends_with",  # params: kinds: [store, ship]
    "transport_between_modules",  # no params
    "check_before_processing",  # params: check, when (condition on the initial workpiece)
    "check_after_processing",  # params: check
    "order",  # params: first: [features], then: [features]
    "only_necessary",  # no params
]


class _Strict(BaseModel):
    """Unknown keys are errors (a typo must not pass silently); no infinite or NaN numbers
    (a duration or a position of ``.inf`` would put the plant clock at infinity)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Clause(_Strict):
    """A machine-readable expression with the plain words said about it."""

    expr: str
    text: str = ""


class ParameterSpec(_Strict):
    name: str = Field(pattern=r"^[a-z_][a-z0-9_]*$")
    type: ParamType
    description: str = ""
    minimum: float | None = None
    maximum: float | None = None
    enum: list[str] | None = None
    unit: str | None = None
    default: Any = None
    required: bool = True


class FunctionalitySpec(_Strict):
    """One fine-granular call of a module: what it needs, what it changes, how long it takes.

    The call lasts ``duration_s``; ``travel_to`` names a module parameter whose distance (at
    the module's ``speed_m_s``) is added; ``duration_param`` names a numeric parameter whose
    value, in seconds, is the duration instead (``duration_s`` stays the nominal one, used when
    the parameter has no value).

    ``message`` is the sentence the event log writes when the call succeeds, in the paper's
    style ("Robotino_7 has docked with cnc_1."): a template whose ``{placeholders}`` are the
    call's parameters, the module's state variables (after the call), ``{module}`` (the
    module's name), ``{module_id}`` and ``{workpiece}``.
    """

    name: str = Field(pattern=r"^[a-z_][a-z0-9_]*$")
    description: str
    message: str | None = None
    parameters: list[ParameterSpec] = []
    preconditions: list[Clause] = []
    effects: list[Clause] = []
    duration_s: float = Field(ge=0)
    travel_to: str | None = None  # name of a module parameter: travel time is added
    duration_param: str | None = None  # name of a numeric parameter: its value is the duration
    retryable: bool = True  # whether a failure of this call may be retried as it is


class NameplateSpec(_Strict):
    manufacturer: str = "IAS University of Stuttgart"
    product_designation: str = ""
    serial_number: str = ""
    year_of_construction: str = ""


class DocumentSpec(_Strict):
    title: str
    description: str = ""
    url: str = ""


class ComponentSpec(_Strict):
    id: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    name: str
    kind: str
    description: str = ""
    functionalities: list[FunctionalitySpec] = []
    nameplate: NameplateSpec = NameplateSpec()


class StateVarSpec(_Strict):
    name: str = Field(pattern=r"^[a-z_][a-z0-9_]*$")
    type: Literal["bool", "enum", "module", "int", "float", "str"]
    values: list[str] | None = None  # for enum; for module: extra non-module values
    initial: Any
    description: str = ""


class PlaceSpec(_Strict):
    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    description: str = ""


class Position(_Strict):
    x: float
    y: float


class SkillSpec(_Strict):
    id: str = Field(pattern=r"^[A-Z][A-Z0-9]*$")
    name: str
    description: str
    kind: SkillKind
    keywords: list[str] = []
    realised_by: list[str] = Field(min_length=1)
    parameters: list[ParameterSpec] = []
    preconditions: list[Clause] = []  # on the workpiece the skill is applied to
    adds_features: list[str] = []
    adds_checks: list[str] = []
    material_limit: str | None = None  # key into the module's material_limits


class ModuleSpec(_Strict):
    id: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    name: str
    kind: str
    description: str
    position: Position
    places: list[PlaceSpec] = Field(default_factory=lambda: [PlaceSpec(name="port")])
    state: list[StateVarSpec] = []
    handover: Clause | None = None  # when a robot may take or give a workpiece here
    material_limits: dict[str, list[str]] = {}
    technical_data: dict[str, str | int | float | bool | list[str]] = {}
    components: list[ComponentSpec] = Field(min_length=1)
    skills: list[SkillSpec] = []
    nameplate: NameplateSpec = NameplateSpec()
    documentation: list[DocumentSpec] = []
    software: dict[str, str] = {}

    @property
    def working_place(self) -> str:
        """The place where work happens and robots hand over: the first place listed."""
        return self.places[0].name

    def functionality(self, name: str) -> FunctionalitySpec | None:
        for comp in self.components:
            for func in comp.functionalities:
                if func.name == name:
                    return func
        return None

    def component_of(self, name: str) -> ComponentSpec | None:
        for comp in self.components:
            if any(f.name == name for f in comp.functionalities):
                return comp
        return None

    @property
    def functionalities(self) -> list[FunctionalitySpec]:
        return [f for c in self.components for f in c.functionalities]

    def skill(self, skill_id: str) -> SkillSpec | None:
        return next((s for s in self.skills if s.id == skill_id), None)


class MaterialSpec(_Strict):
    name: str
    synonyms: list[str] = []


class TermSpec(_Strict):
    """A processing feature or a check: its name and what it means."""

    name: str = Field(pattern=r"^[a-z_][a-z0-9_]*$")
    description: str = ""


class RuleSpec(_Strict):
    id: str
    kind: RuleKind
    text: str
    params: dict[str, Any] = {}


class Location(_Strict):
    module: str
    place: str


class WorkpieceBase(_Strict):
    """What a workpiece is, wherever it is said to be (the stock here, a benchmark's setup)."""

    id: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    material: str
    shape: str = "sheet"
    features: list[str] = []
    checks: list[str] = []
    returned: bool = False
    rejected: bool = False  # a check found the material faulty: never stock again


class WorkpieceSpec(WorkpieceBase):
    location: Location


#: module lists -> their index by id (holding the list keeps its id unique while cached)
_MODULE_INDEX: dict[int, tuple[list[ModuleSpec], dict[str, ModuleSpec]]] = {}


class PlantDescription(_Strict):
    id: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    name: str
    description: str = ""
    materials: list[MaterialSpec] = Field(min_length=1)
    shapes: list[str] = ["sheet"]
    features: list[TermSpec] = []
    checks: list[TermSpec] = []
    rules: list[RuleSpec] = []
    modules: list[ModuleSpec] = Field(min_length=1)
    stock: list[WorkpieceSpec] = []
    recovery: RecoveryPolicy = Field(default_factory=RecoveryPolicy)

    def module(self, module_id: str) -> ModuleSpec | None:
        """The module by id (indexed once per module list: every layer asks this for every
        call; the index lives outside the model, so that equality stays the fields')."""
        key = id(self.modules)
        hit = _MODULE_INDEX.get(key)
        if hit is None or hit[0] is not self.modules:
            hit = (self.modules, {m.id: m for m in self.modules})
            _MODULE_INDEX[key] = hit
            while len(_MODULE_INDEX) > 256:
                _MODULE_INDEX.pop(next(iter(_MODULE_INDEX)))
        return hit[1].get(module_id)

    def skill(self, skill_id: str) -> tuple[ModuleSpec, SkillSpec] | None:
        """The first module offering the skill, with the skill."""
        for mod in self.modules:
            s = mod.skill(skill_id)
            if s is not None:
                return mod, s
        return None

    @property
    def material_names(self) -> list[str]:
        return [m.name for m in self.materials]

    @property
    def material_words(self) -> set[str]:
        """Every word a task may name a material by: names and synonyms, lower case."""
        return {w.lower() for m in self.materials for w in (m.name, *m.synonyms)}


# --- loading -------------------------------------------------------------------------------


def reference_plant_path() -> Path:
    """Path of the shipped reference plant (the paper's laboratory)."""
    return Path(__file__).resolve().parent.parent / "plants" / "ias_lab.yaml"


def _loc_to_path(loc: tuple[int | str, ...], data: Any) -> str:
    """Render a pydantic location as ``modules[2] (cnc_1).skills[0] (M1).realised_by``."""
    parts: list[str] = []
    node = data
    for item in loc:
        if isinstance(item, int):
            label = f"[{item}]"
            child = node[item] if isinstance(node, list) and item < len(node) else None
            if isinstance(child, dict):
                ident = child.get("id") or child.get("name")
                if ident is not None:
                    label += f" ({ident})"
            parts.append(label)
            node = child
        else:
            parts.append(("." if parts else "") + str(item))
            node = node.get(item) if isinstance(node, dict) else None
    return "".join(parts) or "(top)"


def parse_description(data: Any, *, file: str = "<memory>") -> PlantDescription:
    """Validate parsed YAML/JSON data; raise :class:`DescriptionError` on the first problem."""
    if not isinstance(data, dict):
        raise DescriptionError("the top level must be a mapping", file=file)
    try:
        plant = PlantDescription.model_validate(data)
    except ValidationError as exc:
        # a misspelt key also makes the right one "missing": name the unknown key first
        errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        err = errors[0]
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and "[" in x))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = f"unknown key {loc[-1]!r}"
            loc = loc[:-1]
        n = len(errors) - 1
        more = f" (and {n} more problem{'s' if n > 1 else ''})" if n else ""
        raise DescriptionError(msg + more, file=file, path=_loc_to_path(loc, data)) from None
    check_references(plant, file=file)
    return plant


def yaml_problem(exc: yaml.YAMLError) -> str:
    """PyYAML's complaint with its line and column (it would name "<unicode string>")."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return f"{where}{problem}"


def load_description(path: str | Path | None = None) -> PlantDescription:
    """Load and validate a plant description file (default: the reference plant).

    The file is read within the limits of :mod:`flexprod.model.yaml_limits` (size, aliases,
    nesting): a plant file comes from outside, and a small one must not grow without end.
    """
    p = Path(path) if path is not None else reference_plant_path()
    try:
        data = load_yaml_file(p)
    except OSError as exc:
        raise DescriptionError(f"cannot read the file ({exc.strerror or exc})",
                               file=str(p)) from exc
    except YamlLimitError as exc:
        raise DescriptionError(f"refused: {exc}", file=str(p)) from None
    except yaml.YAMLError as exc:
        raise DescriptionError(f"not valid YAML: {yaml_problem(exc)}", file=str(p)) from exc
    return parse_description(data, file=str(p))


# --- cross references ----------------------------------------------------------------------


def _dupes(items: list[str]) -> list[str]:
    seen: set[str] = set()
    return sorted({x for x in items if x in seen or seen.add(x)})  # type: ignore[func-returns-value]


def check_references(plant: PlantDescription, *, file: str = "<memory>") -> None:
    """Check everything that refers to something else; raise on the first dangling reference."""

    def fail(path: str, msg: str) -> None:
        raise DescriptionError(msg, file=file, path=path)

    _walk_references(plant, fail)


def reference_problems(plant: PlantDescription, *, file: str = "<memory>"
                       ) -> list[DescriptionError]:
    """Every dangling reference of ``plant``, in file order (``plant check`` lists them all)."""
    found: list[DescriptionError] = []

    def note(path: str, msg: str) -> None:
        found.append(DescriptionError(msg, file=file, path=path))

    _walk_references(plant, note)
    return found


def _walk_references(plant: PlantDescription, fail: Callable[[str, str], None]) -> None:
    """Call ``fail(path, message)`` for each dangling reference; it may raise or go on."""
    materials = set(plant.material_names)
    features = {f.name for f in plant.features}
    checks = {c.name for c in plant.checks}
    module_ids = [m.id for m in plant.modules]
    for d in _dupes(module_ids):
        fail("modules", f"duplicate module id {d!r}")
    module_set = frozenset(module_ids)
    skill_ids = [s.id for m in plant.modules for s in m.skills]
    offered: dict[str, list[tuple[ModuleSpec, SkillSpec]]] = {}  # indexed once: files are big
    for m in plant.modules:
        for s in m.skills:
            offered.setdefault(s.id, []).append((m, s))
    for d in _dupes(skill_ids):
        # the same skill id on several modules is allowed only for identical skill names
        owners = list(dict.fromkeys(m.id for m, _ in offered[d]))
        first = {m.id: s.name for m, s in reversed(offered[d])}  # a module's first skill d
        if len(set(first.values())) > 1:
            fail("modules", f"skill id {d!r} is used for different skills on "
                 f"{', '.join(owners)}")
    comp_ids = [c.id for m in plant.modules for c in m.components]
    for d in _dupes(comp_ids):
        fail("modules", f"duplicate component id {d!r}")

    for mi, mod in enumerate(plant.modules):
        mpath = f"modules[{mi}] ({mod.id})"
        places = [p.name for p in mod.places]
        for d in _dupes(places):
            fail(f"{mpath}.places", f"duplicate place {d!r}")
        var_names = [v.name for v in mod.state]
        var_set = frozenset(var_names)  # once per module, not once per expression
        for d in _dupes(var_names):
            fail(f"{mpath}.state", f"duplicate state variable {d!r}")
        for vi, var in enumerate(mod.state):
            _check_var(var, module_set, fail, f"{mpath}.state[{vi}] ({var.name})")
        for key, mats in mod.material_limits.items():
            for mat in mats:
                if mat not in materials:
                    fail(f"{mpath}.material_limits.{key}",
                         f"unknown material {mat!r} (known: {', '.join(sorted(materials))})")
        func_names = [f.name for f in mod.functionalities]
        func_set = set(func_names)
        for d in _dupes(func_names):
            fail(f"{mpath}.components", f"duplicate functionality {d!r} on module {mod.id}")
        if mod.handover is not None:
            _check_expr(mod.handover.expr, var_set, set(), fail, f"{mpath}.handover", False)
        for ci, comp in enumerate(mod.components):
            for fi, func in enumerate(comp.functionalities):
                fpath = f"{mpath}.components[{ci}] ({comp.id}).functionalities[{fi}] ({func.name})"
                pnames = [p.name for p in func.parameters]
                for d in _dupes(pnames):
                    fail(f"{fpath}.parameters", f"duplicate parameter {d!r}")
                for pi, par in enumerate(func.parameters):
                    _check_param(par, fail, f"{fpath}.parameters[{pi}] ({par.name})")
                    _check_place_enum(par, places, mod.id, fail,
                                      f"{fpath}.parameters[{pi}] ({par.name})")
                if func.travel_to is not None and func.travel_to not in pnames:
                    fail(f"{fpath}.travel_to", f"no parameter named {func.travel_to!r}")
                if func.duration_param is not None:
                    _check_duration_param(func, fail, f"{fpath}.duration_param")
                params = frozenset(pnames)
                if func.message is not None:
                    _check_message(func.message, (var_set, params, MESSAGE_NAMES), fail,
                                   f"{fpath}.message")
                for i, cl in enumerate(func.preconditions):
                    _check_expr(cl.expr, var_set, set(), fail, f"{fpath}.preconditions[{i}]",
                                False, params)
                for i, cl in enumerate(func.effects):
                    _check_expr(cl.expr, var_set, var_set, fail, f"{fpath}.effects[{i}]", True,
                                params)
                    _check_terms(cl.expr, features, checks, fail, f"{fpath}.effects[{i}]")
        for si, skill in enumerate(mod.skills):
            spath = f"{mpath}.skills[{si}] ({skill.id})"
            for ri, fname in enumerate(skill.realised_by):
                if fname not in func_set:
                    fail(f"{spath}.realised_by[{ri}]",
                         f"module {mod.id} has no functionality {fname!r} "
                         f"(it has: {', '.join(func_names) or 'none'})")
            for ffi, feat in enumerate(skill.adds_features):
                if feat not in features:
                    fail(f"{spath}.adds_features[{ffi}]", f"unknown feature {feat!r}")
            for cci, chk in enumerate(skill.adds_checks):
                if chk not in checks:
                    fail(f"{spath}.adds_checks[{cci}]", f"unknown check {chk!r}")
            if skill.material_limit is not None and skill.material_limit not in mod.material_limits:
                fail(f"{spath}.material_limit",
                     f"module {mod.id} has no material limit {skill.material_limit!r}")
            for i, cl in enumerate(skill.preconditions):
                _check_expr(cl.expr, {p.name for p in skill.parameters}, set(), fail,
                            f"{spath}.preconditions[{i}]", False)
            for pi, par in enumerate(skill.parameters):
                _check_param(par, fail, f"{spath}.parameters[{pi}] ({par.name})")

    for ri, rule in enumerate(plant.rules):
        _check_rule(rule, features, checks, fail, f"rules[{ri}] ({rule.id})")
    for d in _dupes([r.id for r in plant.rules]):
        fail("rules", f"duplicate rule id {d!r}")

    occupied: dict[tuple[str, str], str] = {}
    place_names: dict[str, set[str]] = {}
    for d in _dupes([w.id for w in plant.stock]):
        fail("stock", f"duplicate workpiece id {d!r}")
    for wi, wp in enumerate(plant.stock):
        wpath = f"stock[{wi}] ({wp.id})"
        if wp.material not in materials:
            fail(f"{wpath}.material",
                 f"unknown material {wp.material!r} (known: {', '.join(sorted(materials))})")
        if wp.shape not in plant.shapes:
            fail(f"{wpath}.shape", f"unknown shape {wp.shape!r} (known: {', '.join(plant.shapes)})")
        for f in wp.features:
            if f not in features:
                fail(f"{wpath}.features", f"unknown feature {f!r}")
        for c in wp.checks:
            if c not in checks:
                fail(f"{wpath}.checks", f"unknown check {c!r}")
        holder = plant.module(wp.location.module)
        if holder is None:
            fail(f"{wpath}.location.module", f"unknown module {wp.location.module!r}")
            continue
        if holder.id not in place_names:  # once per module: a stock may be thousands long
            place_names[holder.id] = {p.name for p in holder.places}
        if wp.location.place not in place_names[holder.id]:
            fail(f"{wpath}.location.place",
                 f"module {holder.id} has no place {wp.location.place!r}")
        spot = (wp.location.module, wp.location.place)
        if spot in occupied:
            fail(f"{wpath}.location",
                 f"{spot[0]}/{spot[1]} already holds workpiece {occupied[spot]!r}")
        occupied[spot] = wp.id


def _check_var(var: StateVarSpec, module_ids: AbstractSet[str], fail: Any, path: str) -> None:
    if var.type == "enum":
        if not var.values:
            fail(path, "an enum state variable needs 'values'")
        elif var.initial not in var.values:
            fail(f"{path}.initial", f"{short_repr(var.initial)} is not one of "
                 f"{short_repr(var.values, 200)}")
    elif var.type == "bool" and not isinstance(var.initial, bool):
        fail(f"{path}.initial", "a bool state variable needs true or false")
    elif var.type == "module":
        if not (isinstance(var.initial, str) and var.initial in module_ids
                or var.initial in (var.values or [])):
            fail(f"{path}.initial", f"{short_repr(var.initial)} is not a module id or one of "
                 f"{short_repr(var.values, 200)}")
    elif (var.type in ("int", "float", "str") and var.initial is not None
          and not _scalar_of(var.type, var.initial)):
        # a list or mapping here would be copied into every state answer and event
        fail(f"{path}.initial", f"a {var.type} state variable needs a single "
             f"{'finite number' if var.type == 'float' else var.type} (or null), "
             f"not {type(var.initial).__name__} {short_repr(var.initial)}")


def _scalar_of(kind: str, value: Any) -> bool:
    """Whether ``value`` is one value of an int, float or str state variable."""
    if isinstance(value, bool):
        return False
    if kind == "int":
        return isinstance(value, int)
    if kind == "float":
        return isinstance(value, (int, float)) and math.isfinite(value)
    return isinstance(value, str)


_REPR = reprlib.Repr()
_REPR.maxlist = _REPR.maxdict = _REPR.maxset = 50
_REPR.maxstring = _REPR.maxother = 200


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (a refused value may be huge)."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


#: placeholders every event message may use besides parameters and state variables
MESSAGE_NAMES = frozenset({"module", "module_id", "workpiece"})


def _check_message(template: str, known: tuple[AbstractSet[str], ...], fail: Any,
                   path: str) -> None:
    """``known`` is the sets of names in scope, apart (no union per functionality)."""
    try:
        parts = list(string.Formatter().parse(template))
    except ValueError as exc:
        fail(path, f"{template!r}: not a valid message template ({exc})")
        return
    for _, name, spec, conv in parts:
        if name is None:
            continue
        if spec or conv or not name.isidentifier():
            fail(path, f"{template!r}: write placeholders as plain names, e.g. {{target}}")
        elif not any(name in names for names in known):
            fail(path, f"{template!r}: unknown placeholder {{{name}}} "
                 f"(known: {', '.join(sorted(set().union(*known)))})")


def _check_duration_param(func: FunctionalitySpec, fail: Any, path: str) -> None:
    """A duration parameter is a number of seconds that cannot be negative."""
    par = next((p for p in func.parameters if p.name == func.duration_param), None)
    if par is None:
        fail(path, f"no parameter named {func.duration_param!r}")
        return
    if par.type not in ("int", "float"):
        fail(path, f"parameter {par.name!r} is a {par.type}, a duration needs an int or float")
    if par.minimum is None or par.minimum < 0:
        fail(path, f"parameter {par.name!r} needs a minimum of 0 or more (it is a duration)")


def _check_param(par: ParameterSpec, fail: Any, path: str) -> None:
    if par.type == "enum" and not par.enum:
        fail(path, "an enum parameter needs 'enum'")
    if par.enum is not None and par.default is not None and par.default not in par.enum:
        fail(f"{path}.default", f"{par.default!r} is not one of {par.enum}")
    if (par.minimum is not None and par.maximum is not None and par.minimum > par.maximum):
        fail(path, "minimum is greater than maximum")
    if par.default is not None:
        problem = _default_problem(par)
        if problem is not None:  # a call without it would fail at run time, not here
            fail(f"{path}.default", problem)


def _default_problem(par: ParameterSpec) -> str | None:
    """What is wrong with a parameter's default for its own type and range."""
    value = par.default
    if par.type in ("int", "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            return f"{value!r} is not a number"
        if par.type == "int" and not float(value).is_integer():
            return f"{value!r} is not an integer"
        if par.minimum is not None and value < par.minimum or \
                par.maximum is not None and value > par.maximum:
            return (f"{value!r} is outside {par.minimum if par.minimum is not None else '…'}"
                    f"–{par.maximum if par.maximum is not None else '…'}")
    elif par.type == "bool" and not isinstance(value, bool):
        return f"{value!r} is not true or false"
    return None


def _check_place_enum(par: ParameterSpec, places: list[str], module: str, fail: Any,
                      path: str) -> None:
    """An enum of the module's places (a slot to pick from) names only places: a value that
    is none fails at run time ("'R7' is not a place of module rack_raw")."""
    if not par.enum or not set(par.enum) & set(places):
        return
    strays = [v for v in par.enum if v not in places]
    if strays:
        fail(f"{path}.enum", f"{', '.join(map(repr, strays))}: not a place of module {module} "
             f"(its places: {', '.join(places)})")


def _check_expr(src: str, scope: AbstractSet[str], targets: AbstractSet[str], fail: Any,
                path: str, effect: bool, extra: AbstractSet[str] = frozenset()) -> None:
    """``extra`` names are in scope too (a functionality's parameters beside the module's
    state): passed apart so that no union is built per expression."""
    try:
        parsed = parse_effect(src) if effect else parse_condition(src)
    except ExpressionError as exc:
        fail(path, str(exc))
        return
    unknown = {n for n in parsed.names if n not in scope and n not in extra and n != "wp"}
    if unknown:
        fail(path, f"{src!r}: unknown name(s) {', '.join(sorted(unknown))} "
             f"(known: {', '.join(sorted(set(scope) | set(extra) | {'wp'}))})")
    target = getattr(parsed, "target", None)
    if effect and target is not None and target not in targets:
        fail(path, f"{src!r}: {target!r} is not a state variable of this module")


def _check_terms(src: str, features: set[str], checks: set[str], fail: Any, path: str) -> None:
    try:
        eff = parse_effect(src)
    except ExpressionError:
        return  # _check_expr has reported it
    if eff.function in ("add_feature", "add_check") and eff.args:
        arg = eff.args[0]
        if isinstance(arg, ast.Constant):
            known = features if eff.function == "add_feature" else checks
            if arg.value not in known:
                fail(path, f"{src!r}: unknown {eff.function[4:]} {arg.value!r}")


def _check_rule(rule: RuleSpec, features: set[str], checks: set[str], fail: Any, path: str) -> None:
    p = rule.params
    need: dict[str, list[str]] = {
        "starts_with": ["kinds"], "ends_with": ["kinds"], "transport_between_modules": [],
        "check_before_processing": ["check"], "check_after_processing": ["check"],
        "order": ["first", "then"], "only_necessary": [],
    }
    optional = {"check_before_processing": ["when"]}
    allowed = set(need[rule.kind]) | set(optional.get(rule.kind, []))
    for key in p:
        if key not in allowed:
            fail(f"{path}.params", f"unknown key {key!r} for a {rule.kind} rule")
    for key in need[rule.kind]:
        if key not in p:
            fail(f"{path}.params", f"a {rule.kind} rule needs {key!r}")
    if "check" in p and p["check"] not in checks:
        fail(f"{path}.params.check", f"unknown check {p['check']!r}")
    for key in ("first", "then"):
        for f in p.get(key, []):
            if f not in features:
                fail(f"{path}.params.{key}", f"unknown feature {f!r}")
    if "when" in p:
        _check_expr(str(p["when"]), set(), set(), fail, f"{path}.params.when", False)

"""The built-in planner: a shortest valid process plan, by search over skill-level states.

It reads the same :class:`~flexprod.twin.view.TwinPlant` an LLM agent is shown, reads the task
with :func:`flexprod.agents.task.read_task`, picks a workpiece from the live stock, and runs a
breadth-first search whose states are (where the workpiece is, its features, its checks, the
checks passed since the last processing step). The moves are the plant's skills, constrained by
the process rules of the twin (``description.rules``, data of a fixed set of kinds) and the
modules' material limits. Every move costs one step (transports included), so the first goal
reached is a plan with the fewest steps; ties are broken by the order of modules and skills in
the twin, which makes the planner deterministic.

It is also how the benchmark knows the fewest steps a task needs (:func:`minimal_steps`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from flexprod.agents.task import TaskRequest, read_task
from flexprod.agents.types import SkillStep
from flexprod.model.description import ModuleSpec, PlantDescription, RuleSpec, SkillSpec
from flexprod.model.expressions import parse_condition
from flexprod.model.semantics import skill_applicable
from flexprod.model.state import PlantState, WorkpieceState
from flexprod.twin.view import TwinPlant

__all__ = [
    "PlanResult",
    "SkillSearch",
    "material_limit_reason",
    "minimal_steps",
    "plan_task",
    "rework_features",
    "stock",
    "target_candidates",
]

_MAX_CANDIDATES = 64


@dataclass
class PlanResult:
    """The planner's answer: steps, or a refusal with the reason."""

    task: str
    request: TaskRequest
    steps: list[SkillStep] = field(default_factory=list)
    workpiece: str | None = None
    target_features: list[str] = field(default_factory=list)
    reason: str | None = None

    @property
    def planned(self) -> bool:
        return self.reason is None


class _WpScope:
    def __init__(self, wp: WorkpieceState):
        self.wp = wp

    def lookup(self, name: str) -> Any:
        if name == "wp":
            return self.wp
        raise KeyError(name)

    def call(self, name: str, args: list[Any]) -> Any:
        if name == "len":
            return len(args[0]) if args[0] is not None else 0
        raise KeyError(name)


def rule_applies(rule: RuleSpec, initial: WorkpieceState) -> bool:
    """Whether a check_before_processing rule's ``when`` holds for the initial workpiece."""
    when = rule.params.get("when")
    return True if not when else parse_condition(str(when)).holds(_WpScope(initial))


def stock(plant: PlantDescription, state: PlantState) -> list[tuple[WorkpieceState, ModuleSpec]]:
    """Workpieces in a storage slot (a non-working place of a module with a retrieve skill)."""
    out = []
    for mod in plant.modules:
        if not any(s.kind == "retrieve" for s in mod.skills):
            continue
        for place in mod.places[1:]:
            holder = state.places.get(mod.id, {}).get(place.name)
            if holder is not None and holder in state.workpieces:
                out.append((state.workpieces[holder], mod))
    return out


def material_limit_reason(mod: ModuleSpec, skill: SkillSpec, material: str) -> str | None:
    """The plain-words reason a skill cannot be applied to a material, or ``None``."""
    if skill.material_limit is None:
        return None
    allowed = mod.material_limits.get(skill.material_limit, [])
    if material in allowed:
        return None
    return (f"{skill.name} ({skill.id}) is not possible for {material}: the {mod.name}'s "
            f"technical data allows {skill.material_limit} only for {', '.join(allowed)}")


@dataclass(frozen=True)
class _Node:
    loc: str | None  # module whose working place holds the workpiece; None = still in storage
    features: frozenset[str]
    checks: frozenset[str]
    fresh: frozenset[str]  # checks passed after the last processing step
    processed: bool
    done: bool
    redone: frozenset[str] = frozenset()  # features of the task's rework done again


class SkillSearch:
    """Breadth-first search over skill-level states for one workpiece and one target."""

    def __init__(self, plant: PlantDescription, wp: WorkpieceState, home: ModuleSpec,
                 target: frozenset[str], target_checks: frozenset[str], ship: bool,
                 state: PlantState | None = None, rework: frozenset[str] = frozenset()):
        self.plant = plant
        self.rework = rework & frozenset(wp.features)
        self.wp = wp
        self.home = home
        self.target = target
        self.target_checks = target_checks
        self.ship = ship
        rules = plant.rules
        self.before = [r for r in rules if r.kind == "check_before_processing"
                       and rule_applies(r, wp)]
        self.after = frozenset(str(r.params["check"]) for r in rules
                               if r.kind == "check_after_processing")
        self.orders = [(frozenset(r.params["first"]), frozenset(r.params["then"]))
                       for r in rules if r.kind == "order"]
        ends = [r for r in rules if r.kind == "ends_with"]
        self.end_kinds = {"ship"} if ship else {"store"}
        if ends:
            allowed = set().union(*(set(r.params["kinds"]) for r in ends))
            self.end_kinds &= allowed
        # skill-level states do not say which robot carries the workpiece: the first robot
        # with a transport skill does, and of modules that are alike at skill level (same
        # skills, same limits) the first one with a free working place is the destination.
        self.transports = [(m, s) for m in plant.modules for s in m.skills
                           if s.kind == "transport"][:1]
        self.workplaces = _representatives(plant, state)

    def _wp(self, node: _Node) -> WorkpieceState:
        return WorkpieceState(self.wp.id, self.wp.material, self.wp.shape,
                              sorted(node.features), sorted(node.checks), self.wp.returned)

    def _goal(self, node: _Node) -> bool:
        return (node.features == self.target and self.target_checks <= node.checks
                and self.rework <= node.redone
                and (not node.processed or self.after <= node.fresh))

    def _useful_at(self, mod: ModuleSpec, node: _Node) -> bool:
        for skill in mod.skills:
            if skill.kind == "store" and "store" in self.end_kinds:
                return True
            if skill.kind == "process" and set(skill.adds_features) <= self.target \
                    and self._adds(frozenset(skill.adds_features), node):
                return True
            if skill.kind == "check":
                return True
        return False

    def moves(self, node: _Node) -> Iterator[tuple[SkillStep, _Node]]:
        """The skill steps allowed from a node, in the twin's order."""
        if node.done:
            return
        if node.loc is None:
            for skill in self.home.skills:
                if skill.kind == "retrieve":
                    yield (SkillStep(skill=skill.id, module=self.home.id,
                                     params={"workpiece": self.wp.id}),
                           replace(node, loc=self.home.id))
            return
        here = self.plant.module(node.loc)
        assert here is not None
        wp = self._wp(node)
        for skill in here.skills:
            nxt = self._apply(here, skill, node, wp)
            if nxt is not None:
                params = {"workpiece": self.wp.id} if skill.kind == "store" else {}
                yield SkillStep(skill=skill.id, module=here.id, params=params), nxt
        if "ship" in self.end_kinds and self._goal(node):
            for robot in self.plant.modules:
                for skill in robot.skills:
                    if skill.kind == "ship" and not skill_applicable(skill, wp):
                        yield (SkillStep(skill=skill.id, module=robot.id,
                                         params={"from": node.loc}),
                               replace(node, loc=None, done=True))
        for robot, skill in self.transports:
            for dest in self.workplaces:
                if dest.id == node.loc or not self._useful_at(dest, node):
                    continue
                yield (SkillStep(skill=skill.id, module=robot.id,
                                 params={"from": node.loc, "to": dest.id}),
                       replace(node, loc=dest.id))

    def _apply(self, mod: ModuleSpec, skill: SkillSpec, node: _Node,
               wp: WorkpieceState) -> _Node | None:
        if skill_applicable(skill, wp):
            return None
        if skill.kind == "store":
            if "store" in self.end_kinds and self._goal(node):
                return replace(node, loc=mod.id, done=True)
            return None
        if material_limit_reason(mod, skill, self.wp.material) is not None:
            return None
        if skill.kind == "process":
            adds = frozenset(skill.adds_features)
            if not adds or not adds <= self.target or not self._adds(adds, node):
                return None
            if any(str(r.params["check"]) not in node.checks for r in self.before):
                return None
            added = (node.features - frozenset(self.wp.features)) | node.redone
            for first, then in self.orders:
                if adds & first and added & then:
                    return None
            return _Node(mod.id, node.features | adds, node.checks, frozenset(), True, False,
                         node.redone | (adds & self.rework))
        if skill.kind == "check":
            adds = frozenset(skill.adds_checks)
            if adds <= node.checks and (adds & self.after) <= node.fresh:
                return None
            return replace(node, loc=mod.id, checks=node.checks | adds,
                           fresh=node.fresh | adds)
        return None

    def _adds(self, adds: frozenset[str], node: _Node) -> bool:
        """Whether a process step adds something: a new feature, or one to be redone."""
        return not adds <= node.features or bool(adds & self.rework - node.redone)

    def search(self) -> list[SkillStep] | None:
        """The shortest plan to the goal, or ``None`` if there is none."""
        start = _Node(None, frozenset(self.wp.features), frozenset(self.wp.checks),
                      frozenset(), False, False)
        parents: dict[_Node, tuple[_Node, SkillStep] | None] = {start: None}
        queue = deque([start])
        while queue:
            node = queue.popleft()
            if node.done:
                steps: list[SkillStep] = []
                cur: _Node = node
                while (link := parents[cur]) is not None:
                    cur, step = link
                    steps.append(step)
                return steps[::-1]
            for step, nxt in self.moves(node):
                if nxt not in parents:
                    parents[nxt] = (node, step)
                    queue.append(nxt)
        return None


def _signature(mod: ModuleSpec) -> str:
    skills = [(s.id, s.kind, tuple(s.adds_features), tuple(s.adds_checks),
               tuple(c.expr for c in s.preconditions),
               tuple(mod.material_limits.get(s.material_limit, [])) if s.material_limit else None)
              for s in mod.skills]
    return repr(skills)


def _representatives(plant: PlantDescription, state: PlantState | None) -> list[ModuleSpec]:
    """One module per kind of work (the first with a free working place, else the first)."""
    groups: dict[str, list[ModuleSpec]] = {}
    for mod in plant.modules:
        if any(s.kind not in ("transport", "ship") for s in mod.skills):
            groups.setdefault(_signature(mod), []).append(mod)
    out = []
    for mods in groups.values():
        free = [m for m in mods if state is None
                or state.places.get(m.id, {}).get(m.working_place) is None]
        out.append((free or mods)[0])
    return sorted(out, key=plant.modules.index)


def _skill_by_id(plant: PlantDescription, skill_id: str) -> list[tuple[ModuleSpec, SkillSpec]]:
    return [(m, s) for m in plant.modules for s in m.skills if s.id == skill_id]


def target_candidates(plant: PlantDescription, req: TaskRequest,
                      existing: frozenset[str]) -> list[frozenset[str]]:
    """Feature sets that satisfy every mention of the task, fewest added features first."""
    options: list[list[frozenset[str]]] = []
    for group in req.feature_groups:
        opts = []
        for sid in group:
            for _, skill in _skill_by_id(plant, sid)[:1]:
                feats = frozenset(skill.adds_features)
                if feats and feats not in opts:
                    opts.append(feats)
        if any(o <= existing for o in opts):  # already has it (a returned milled nameplate)
            continue
        if opts:
            options.append(opts)
    # forced mentions (one option) first; a mention already covered by the choices so far
    # needs nothing more; otherwise branch over its options in the twin's order
    options.sort(key=lambda opts: len(opts) > 1)
    seen: list[frozenset[str]] = []

    def branch(i: int, chosen: frozenset[str]) -> None:
        if len(seen) >= _MAX_CANDIDATES:
            return
        if i == len(options):
            if chosen not in seen:
                seen.append(chosen)
            return
        if any(o <= chosen for o in options[i]):
            branch(i + 1, chosen)
            return
        for opt in options[i]:
            branch(i + 1, chosen | opt)

    branch(0, existing)
    return sorted(seen, key=lambda c: len(c - existing))  # stable: the branch order breaks ties


def rework_features(plant: PlantDescription, req: TaskRequest,
                    existing: frozenset[str]) -> frozenset[str]:
    """Features the workpiece has that the task asks to be done again ("polish it again")."""
    out: set[str] = set()
    for group in req.rework_groups:
        for sid in group:
            feats = next((frozenset(s.adds_features) for _, s in _skill_by_id(plant, sid)[:1]),
                         frozenset())
            if feats and feats <= existing:
                out |= feats
                break
    return frozenset(out)


def _steps_text(plant: PlantDescription, wp: WorkpieceState, steps: list[SkillStep]) -> None:
    """Fill each step's explanation from the twin's names and descriptions."""
    for step in steps:
        mod = plant.module(step.module)
        assert mod is not None
        skill = mod.skill(step.skill)
        assert skill is not None
        if skill.kind == "retrieve":
            step.explanation = (f"{skill.name} ({wp.id}, {wp.material} {wp.shape}) "
                                f"from the {mod.name}")
        elif skill.kind == "transport":
            a, b = plant.module(step.params["from"]), plant.module(step.params["to"])
            step.explanation = (f"transport the workpiece from the {a.name if a else '?'} "
                                f"to the {b.name if b else '?'}")
        elif skill.kind == "store":
            step.explanation = f"store the final product in the {mod.name}"
        elif skill.kind == "ship":
            step.explanation = skill.description
        else:
            step.explanation = f"{skill.description} ({mod.name})"


def _pick_workpieces(plant: PlantDescription, state: PlantState, req: TaskRequest
                     ) -> tuple[list[tuple[WorkpieceState, ModuleSpec]], str | None]:
    items = stock(plant, state)
    if req.material is None and req.unknown_material is not None:
        return [], (f"{req.unknown_material} is not a material of this plant "
                    f"(materials: {', '.join(plant.material_names)})")
    items = [(w, m) for w, m in items if w.returned == req.returned]
    what = "returned " if req.returned else ""
    if req.material is not None:
        items = [(w, m) for w, m in items if w.material == req.material]
        what += req.material + " "
    if not items:
        return [], f"no {what}workpiece is in stock"
    if req.shape is not None:
        shaped = [(w, m) for w, m in items if w.shape == req.shape]
        items = shaped or items
    return items, None


def plan_task(task: str, twin: TwinPlant, state: PlantState) -> PlanResult:
    """Plan a task on the plant the twin describes, from the live state (see module doc)."""
    plant = twin.description
    req = read_task(task, plant)
    result = PlanResult(task=task, request=req)
    names = sorted({s.name for m in plant.modules for s in m.skills if s.kind == "process"})
    if req.unknown_operations:
        ops = ", ".join(repr(o) for o in dict.fromkeys(req.unknown_operations))
        result.reason = (f"the task asks for {ops}, which no skill of this plant does (its "
                         "processing skills: " + ", ".join(names) + ")")
        return result
    if not req.asks_for_something:
        result.reason = ("the task asks for nothing this plant can do (its processing skills: "
                         + ", ".join(names) + ")")
        return result
    items, why = _pick_workpieces(plant, state, req)
    if why is not None:
        result.reason = why
        return result
    target_checks = frozenset(c for sid in req.check_skills
                              for _, s in _skill_by_id(plant, sid)[:1] for c in s.adds_checks)
    best: tuple[int, list[SkillStep], WorkpieceState, frozenset[str]] | None = None
    tried: set[tuple[Any, ...]] = set()
    reasons: list[str] = []
    for wp, home in items:
        sig = (wp.material, wp.shape, tuple(sorted(wp.features)), tuple(sorted(wp.checks)),
               wp.returned, home.id)
        if sig in tried:
            continue
        tried.add(sig)
        cands = target_candidates(plant, req, frozenset(wp.features))
        rework = rework_features(plant, req, frozenset(wp.features))
        for target in cands:
            steps = SkillSearch(plant, wp, home, target, target_checks, req.ship,
                                state, rework).search()
            if steps is not None and (best is None or len(steps) < best[0]):
                best = (len(steps), steps, wp, target)
        if best is None:
            reasons.extend(_why_not(plant, req, wp, cands))
    if best is None:
        result.reason = reasons[0] if reasons else "no valid plan under the process rules"
        return result
    _, steps, wp, target = best
    kinds = {s.kind for step in steps if (found := plant.skill(step.skill)) for s in [found[1]]}
    if kinds <= {"retrieve", "store"}:
        has = ", ".join(sorted(wp.features)) or "no features"
        result.reason = (f"nothing to do: {wp.id} already has what the task asks for ({has}); "
                         "say what is to be done again (for example \"polish it again\")")
        return result
    _steps_text(plant, wp, steps)
    result.steps = steps
    result.workpiece = wp.id
    result.target_features = sorted(target)
    return result


def _why_not(plant: PlantDescription, req: TaskRequest, wp: WorkpieceState,
             cands: list[frozenset[str]]) -> list[str]:
    """Plain-words reasons no candidate could be planned: material limits first."""
    out: list[str] = []
    for group in req.feature_groups:
        limits = []
        possible = False
        for sid in group:
            for mod, skill in _skill_by_id(plant, sid):
                r = material_limit_reason(mod, skill, wp.material)
                if r is None:
                    possible = True
                else:
                    limits.append(r)
        if not possible and limits:
            out.append("; ".join(dict.fromkeys(limits)))
    if not out:
        for sid in req.check_skills:
            for _, skill in _skill_by_id(plant, sid)[:1]:
                failed = skill_applicable(skill, wp)
                if failed:
                    out.append(f"{skill.name} ({skill.id}) cannot be done: {'; '.join(failed)}")
    if not out and cands:
        want = ", ".join(sorted(cands[0]))
        out.append(f"no sequence of skills reaches the features {want} for {wp.id} "
                   "under the process rules")
    return out


def minimal_steps(task: str, twin: TwinPlant, state: PlantState) -> int | None:
    """The fewest skill steps (transports included) the task needs; ``None`` if infeasible."""
    result = plan_task(task, twin, state)
    return len(result.steps) if result.planned else None

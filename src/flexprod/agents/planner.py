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
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from flexprod.agents.task import TaskRequest
from flexprod.agents.types import SkillStep
from flexprod.model.description import ModuleSpec, PlantDescription, SkillSpec
from flexprod.model.order import Order, ProductOrder, named_piece_problem, resolve_destination
from flexprod.model.rules import order_broken
from flexprod.model.semantics import skill_applicable
from flexprod.model.skills import (
    MOVER_KINDS,
    destination_parameter,
    material_limit_reason,
    order_parameters,
    rule_applies,
)
from flexprod.model.state import OUTSIDE, PlantState, WorkpieceState
from flexprod.twin.view import TwinPlant

__all__ = [
    "OrderPlan",
    "PlanResult",
    "SkillSearch",
    "best_target",
    "material_limit_reason",
    "minimal_steps",
    "plan_continuation",
    "plan_order",
    "plan_product",
    "plan_return",
    "plan_task",
    "plan_task_order",
    "raw_stock",
    "rework_features",
    "rule_applies",
    "stock",
    "target_candidates",
]

_MAX_CANDIDATES = 64


@dataclass
class PlanResult:
    """The planner's answer: steps, or a refusal with the reason."""

    task: str
    steps: list[SkillStep] = field(default_factory=list)
    workpiece: str | None = None
    target_features: list[str] = field(default_factory=list)
    reason: str | None = None
    kind: str | None = None  # the refusal kind (flexprod.model.order.REFUSAL_KINDS)
    order: Order | None = None
    product: ProductOrder | None = None

    @property
    def planned(self) -> bool:
        return self.reason is None


@dataclass
class OrderPlan:
    """One plan per workpiece of an order, or the refusal of the whole order."""

    order: Order | None
    plans: list[PlanResult] = field(default_factory=list)
    reason: str | None = None
    kind: str | None = None

    @property
    def planned(self) -> bool:
        return self.reason is None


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
                 state: PlantState | None = None, rework: frozenset[str] = frozenset(),
                 params: dict[str, dict[str, Any]] | None = None,
                 store_at: str | None = None, slot: str | None = None, *,
                 start: str | None = None, avoid: frozenset[str] = frozenset(),
                 processed: bool = False, fresh: frozenset[str] = frozenset()):
        self.plant = plant
        self.start = start  # the module the workpiece is at now (None: in its storage slot)
        self.start_processed = processed
        self.start_fresh = fresh
        self.params = params or {}
        self.store_at = store_at
        self.slot = slot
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
        self.orders = [r for r in rules if r.kind == "order"]
        ends = [r for r in rules if r.kind == "ends_with"]
        self.end_kinds = {"ship"} if ship else {"store"}
        if ends:
            allowed = set().union(*(set(r.params["kinds"]) for r in ends))
            self.end_kinds &= allowed
        # skill-level states do not say which robot carries the workpiece: the first robot
        # with a transport skill does, and of modules that are alike at skill level (same
        # skills, same limits) the first one with a free working place is the destination.
        robots = [(m, s) for m in plant.modules for s in m.skills if s.kind == "transport"]
        carrying = [(m, s) for m, s in robots if m.id == start]  # it is on this robot now
        robots = [(m, s) for m, s in robots if m.id not in avoid]
        self.transports = (carrying or robots)[:1]
        self.avoid = avoid
        self.workplaces = _representatives(plant, state, avoid)

    def _wp(self, node: _Node) -> WorkpieceState:
        return WorkpieceState(self.wp.id, self.wp.material, self.wp.shape,
                              sorted(node.features), sorted(node.checks), self.wp.returned)

    def _goal(self, node: _Node) -> bool:
        return (node.features == self.target and self.target_checks <= node.checks
                and self.rework <= node.redone
                and (not node.processed or self.after <= node.fresh))

    def _step_params(self, mod: ModuleSpec, skill: SkillSpec) -> dict[str, Any]:
        """What a step carries: the workpiece, a store's slot, the order's parameters."""
        if skill.kind == "store":
            out: dict[str, Any] = {"workpiece": self.wp.id}
            dest = destination_parameter(mod, skill)
            if self.slot is not None and dest is not None:
                out[dest.name] = self.slot
            return out
        if skill.kind != "process":
            return {}
        names = {p.name for p in order_parameters(mod, skill)}
        out = {}
        for feature in skill.adds_features:
            out.update({k: v for k, v in self.params.get(feature, {}).items() if k in names})
        return out

    def _stores_here(self, mod: ModuleSpec) -> bool:
        return "store" in self.end_kinds and (self.store_at is None or mod.id == self.store_at)

    def _useful_at(self, mod: ModuleSpec, node: _Node) -> bool:
        for skill in mod.skills:
            if skill.kind == "store" and self._stores_here(mod):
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
        for skill in here.skills if here.id not in self.avoid else []:
            nxt = self._apply(here, skill, node, wp)
            if nxt is not None:
                yield (SkillStep(skill=skill.id, module=here.id,
                                 params=self._step_params(here, skill)), nxt)
        if "ship" in self.end_kinds and self._goal(node):
            for robot in self.plant.modules:
                if robot.id in self.avoid or (self._on_robot(node) and robot.id != node.loc):
                    continue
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

    def _on_robot(self, node: _Node) -> bool:
        mod = self.plant.module(node.loc) if node.loc else None
        return mod is not None and any(s.kind in MOVER_KINDS for s in mod.skills) and \
            not any(s.kind not in MOVER_KINDS for s in mod.skills)

    def _apply(self, mod: ModuleSpec, skill: SkillSpec, node: _Node,
               wp: WorkpieceState) -> _Node | None:
        if skill_applicable(skill, wp):
            return None
        if skill.kind == "store":
            if self._stores_here(mod) and self._goal(node):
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
            if any(order_broken(rule, node.features, adds) for rule in self.orders):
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
        start = _Node(self.start, frozenset(self.wp.features), frozenset(self.wp.checks),
                      self.start_fresh, self.start_processed, False)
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


def _representatives(plant: PlantDescription, state: PlantState | None,
                     avoid: frozenset[str] = frozenset()) -> list[ModuleSpec]:
    """One module per kind of work (the first with a free working place, else the first),
    never one of ``avoid`` (modules that are down)."""
    groups: dict[str, list[ModuleSpec]] = {}
    for mod in plant.modules:
        if mod.id not in avoid and any(s.kind not in MOVER_KINDS for s in mod.skills):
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


def raw_stock(plant: PlantDescription, state: PlantState, product: ProductOrder,
              exclude: frozenset[str] | set[str] = frozenset()
              ) -> list[tuple[WorkpieceState, ModuleSpec]]:
    """The stock a product may be made from: the named piece; else returned pieces for
    rework; else raw pieces (never processed, not returned) of the material and shape.
    Pieces in ``exclude`` (chosen for other workpieces of the order) are left out."""
    items = [(w, m) for w, m in stock(plant, state) if w.id not in exclude and not w.rejected]
    if product.workpiece is not None:
        return [(w, m) for w, m in items if w.id == product.workpiece]
    if product.returned:
        items = [(w, m) for w, m in items if w.returned]
    else:
        items = [(w, m) for w, m in items if not w.returned and not w.features]
    if product.material is not None:
        items = [(w, m) for w, m in items if w.material == product.material]
    if product.shape is not None:
        items = [(w, m) for w, m in items if w.shape == product.shape]
    return items


def _stock_words(product: ProductOrder) -> str:
    what = "returned" if product.returned else "raw"
    return " ".join(x for x in (what, product.material, product.shape or "workpiece") if x)


def _no_stock(plant: PlantDescription, state: PlantState, product: ProductOrder,
              exclude: frozenset[str] | set[str]) -> str:
    if product.workpiece is not None:
        ref = state.location(product.workpiece) if product.workpiece in state.workpieces \
            else None
        if product.workpiece in exclude:
            return f"workpiece {product.workpiece} is named twice in the order"
        if ref is None:
            ids = ", ".join(sorted(w.id for w, _ in stock(plant, state))) or "none"
            return f"{product.workpiece}: no such workpiece in stock (in stock: {ids})"
        return (f"workpiece {product.workpiece} is not in stock (it is at "
                f"{ref.module or OUTSIDE}/{ref.place})")
    return f"no {_stock_words(product)} is in stock"


def _slot_problem(plant: PlantDescription, state: PlantState, product: ProductOrder,
                  wp_id: str) -> str | None:
    module, slot = resolve_destination(plant, product.destination)
    if slot is None:
        return None
    holder = state.places.get(module, {}).get(slot)
    if holder is not None and holder != wp_id:
        return f"slot {slot} of {module} holds {holder}"
    return None


def _store_target(plant: PlantDescription, product: ProductOrder) -> tuple[str | None,
                                                                           str | None]:
    if product.ships:
        return None, None
    module, slot = resolve_destination(plant, product.destination)
    return (None if product.destination is None else module), slot


def plan_product(product: ProductOrder, twin: TwinPlant, state: PlantState, *,
                 exclude: frozenset[str] | set[str] = frozenset(), task: str = "",
                 order: Order | None = None, avoid: frozenset[str] = frozenset()
                 ) -> PlanResult:
    """The shortest plan that makes one workpiece of ``product`` from the live stock, not
    using the modules in ``avoid`` (those that are down)."""
    plant = twin.description
    result = PlanResult(task=task, order=order, product=product)
    items = raw_stock(plant, state, product, exclude)
    if not items:
        result.reason, result.kind = _no_stock(plant, state, product, exclude), "stock"
        return result
    clash = named_piece_problem(items[0][0], product) if product.workpiece is not None else None
    if clash is not None:
        result.reason, result.kind = clash, "material"
        return result
    store_at, slot = _store_target(plant, product)
    checks = frozenset(product.checks)
    best: tuple[int, list[SkillStep], WorkpieceState] | None = None
    tried: set[tuple[Any, ...]] = set()
    reasons: list[str] = []
    for wp, home in items:
        sig = (wp.material, wp.shape, tuple(sorted(wp.features)), tuple(sorted(wp.checks)),
               wp.returned, home.id)
        if sig in tried:
            continue
        tried.add(sig)
        why = _slot_problem(plant, state, product, wp.id)
        if why is not None:
            reasons.append(why)
            continue
        target = frozenset(wp.features) | frozenset(product.features)
        rework = frozenset(product.rework) & frozenset(wp.features)
        def search(rules_of: PlantDescription, wp: WorkpieceState = wp, home: ModuleSpec = home,
                   target: frozenset[str] = target, rework: frozenset[str] = rework
                   ) -> list[SkillStep] | None:
            return SkillSearch(rules_of, wp, home, target, checks, product.ships, state,
                               rework, params=dict(product.features), store_at=store_at,
                               slot=slot, avoid=avoid).search()

        steps = search(plant)
        if steps is not None and (best is None or len(steps) < best[0]):
            best = (len(steps), steps, wp)
        elif steps is None:
            said = _why_not(plant, wp, target, product)
            blocking = _blocking_rule(plant, wp, target, search) if said[0].startswith(
                _NO_SEQUENCE) else None
            reasons.extend([blocking] if blocking else said)
    if best is None:
        result.reason = reasons[0] if reasons else "no valid plan under the process rules"
        result.kind = "stock" if reasons and reasons[0].startswith("slot") else (
            "material" if " is not possible for " in result.reason else "rules")
        return result
    _, steps, wp = best
    kinds = {s.kind for step in steps if (found := plant.skill(step.skill)) for s in [found[1]]}
    if kinds <= {"retrieve", "store"}:
        has = ", ".join(sorted(wp.features)) or "no features"
        result.reason = (f"nothing to do: {wp.id} already has what the task asks for ({has}); "
                         "say what is to be done again (for example \"polish it again\")")
        result.kind = "nothing"
        return result
    _steps_text(plant, wp, steps)
    result.steps = steps
    result.workpiece = wp.id
    result.target_features = sorted(frozenset(wp.features) | frozenset(product.features))
    return result


def _progress(plant: PlantDescription, done: list[SkillStep]) -> tuple[bool, frozenset[str]]:
    """Whether the steps done so far processed the workpiece, and the checks it passed
    since the last processing step (what the process rules still ask for)."""
    processed, fresh = False, frozenset[str]()
    for step in done:
        mod = plant.module(step.module)
        skill = mod.skill(step.skill) if mod else None
        if skill is None:
            continue
        if skill.kind == "process":
            processed, fresh = True, frozenset()
        elif skill.kind == "check":
            fresh |= frozenset(skill.adds_checks)
    return processed, fresh


def _resting(plant: PlantDescription, state: PlantState, wp_id: str) -> str | None:
    """Where a workpiece rests for a search: its module, or ``None`` in a storage slot."""
    ref = state.location(wp_id)
    if ref is None or ref.module is None:
        return None
    mod = plant.module(ref.module)
    stored = mod is not None and ref.place != mod.working_place and any(
        s.kind == "retrieve" for s in mod.skills)
    return None if stored else ref.module


def plan_continuation(product: ProductOrder, twin: TwinPlant, state: PlantState, wp_id: str,
                      done: list[SkillStep], *, avoid: frozenset[str] = frozenset(),
                      redone: frozenset[str] = frozenset()) -> PlanResult:
    """The shortest rest of an order for a workpiece wherever it is now (a recovery): what
    the product still lacks (a feature a check found defective included), without the
    modules in ``avoid``; ``redone`` are rework features already made again."""
    plant = twin.description
    result = PlanResult(task="", product=product)
    wp = state.workpieces.get(wp_id)
    ref = state.location(wp_id)
    if wp is None or ref is None or ref.module is None:
        result.reason, result.kind = f"workpiece {wp_id} is not in the plant", "stock"
        return result
    home = next((m for m in plant.modules if m.id == ref.module), plant.modules[0])
    store_at, slot = _store_target(plant, product)
    processed, fresh = _progress(plant, done)
    target = frozenset(wp.features) | frozenset(product.features)
    rework = frozenset(product.rework) & frozenset(wp.features) - redone
    steps = SkillSearch(plant, wp, home, target, frozenset(product.checks), product.ships,
                        state, rework, params=dict(product.features), store_at=store_at,
                        slot=slot, start=_resting(plant, state, wp_id), avoid=avoid,
                        processed=processed, fresh=fresh).search()
    if steps is None:
        down = f" without {', '.join(sorted(avoid))}" if avoid else ""
        result.reason, result.kind = (f"no plan finishes {wp_id} from "
                                      f"{ref.module}/{ref.place}{down}"), "rules"
        return result
    _steps_text(plant, wp, steps)
    result.steps, result.workpiece = steps, wp_id
    result.target_features = sorted(target)
    return result


def plan_return(twin: TwinPlant, state: PlantState, wp_id: str, *,
                avoid: frozenset[str] = frozenset()) -> PlanResult:
    """The shortest way to bring a stranded workpiece back into a storage slot, as it is
    (no processing, no checks): the first recovery of a piece no order can finish."""
    plant = twin.description
    result = PlanResult(task="")
    wp = state.workpieces.get(wp_id)
    ref = state.location(wp_id)
    start = _resting(plant, state, wp_id)
    if wp is None or ref is None or ref.module is None:
        result.reason, result.kind = f"workpiece {wp_id} is not in the plant", "stock"
        return result
    if start is None:
        result.reason, result.kind = f"{wp_id} is already in storage", "nothing"
        return result
    home = next(m for m in plant.modules if m.id == ref.module)
    steps = SkillSearch(plant, wp, home, frozenset(wp.features), frozenset(), False, state,
                        start=start, avoid=avoid).search()
    if steps is None:
        result.reason = (f"{wp_id} cannot be brought from {ref.module}/{ref.place} to a "
                         "storage" + (f" without {', '.join(sorted(avoid))}" if avoid else ""))
        result.kind = "rules"
        return result
    _steps_text(plant, wp, steps)
    result.steps, result.workpiece = steps, wp_id
    result.target_features = sorted(wp.features)
    return result


def plan_order(order: Order, twin: TwinPlant, state: PlantState, *,
               exclude: frozenset[str] | set[str] = frozenset(),
               avoid: frozenset[str] = frozenset()) -> OrderPlan:
    """One plan per workpiece (each from its own stock piece), or the first refusal. With
    ``avoid`` (modules that are down) the plans go around them where the plant allows, else
    they are made as if nothing were down (the MES recovers when it gets there)."""
    if avoid:
        detour = _plan_all(order, twin, state, exclude, avoid)
        if detour.planned:
            return detour
    return _plan_all(order, twin, state, exclude, frozenset())


def _plan_all(order: Order, twin: TwinPlant, state: PlantState,
              exclude: frozenset[str] | set[str], avoid: frozenset[str]) -> OrderPlan:
    chosen: set[str] = set(exclude)
    plans: list[PlanResult] = []
    for product in order.products:
        for n in range(product.quantity):
            res = plan_product(product, twin, state, exclude=chosen, task=order.task or "",
                               order=order, avoid=avoid)
            if not res.planned:
                reason = res.reason
                if n and res.kind == "stock":  # some were found, not enough
                    reason = (f"the order asks for {product.quantity} × "
                              f"{_stock_words(product)}; only {n} are in stock")
                return OrderPlan(order, plans, reason, res.kind)
            assert res.workpiece is not None
            chosen.add(res.workpiece)
            plans.append(res)
    return OrderPlan(order, plans)


def best_target(plant: PlantDescription, req: TaskRequest, wp: WorkpieceState,
                home: ModuleSpec, state: PlantState | None
                ) -> tuple[frozenset[str] | None, list[str]]:
    """The feature set (among the task's readings) with the shortest plan for ``wp``, or
    ``None`` with the reasons none can be planned (material limits first)."""
    cands = target_candidates(plant, req, frozenset(wp.features))
    rework = rework_features(plant, req, frozenset(wp.features))
    checks = frozenset(c for sid in req.check_skills
                       for _, s in _skill_by_id(plant, sid)[:1] for c in s.adds_checks)
    best: tuple[int, frozenset[str]] | None = None
    for target in cands:
        steps = SkillSearch(plant, wp, home, target, checks, req.ship, state, rework).search()
        if steps is not None and (best is None or len(steps) < best[0]):
            best = (len(steps), target)
    if best is not None:
        return best[1], []
    reasons = _limits(plant, req, wp)
    if not reasons and cands:
        reasons = _why_not(plant, wp, cands[0], None)
        if reasons[0].startswith(_NO_SEQUENCE):
            blocking = _blocking_rule(plant, wp, cands[0], lambda rules_of: SkillSearch(
                rules_of, wp, home, cands[0], checks, req.ship, state, rework).search())
            reasons = [blocking] if blocking else reasons
    return None, reasons


def plan_task(task: str, twin: TwinPlant, state: PlantState, reader: Any = None
              ) -> PlanResult:
    """Plan a task on the plant the twin describes, from the live state: its first workpiece
    (all of them: :func:`plan_task_order`)."""
    res = plan_task_order(task, twin, state, reader)
    if res.plans:
        first = res.plans[0]
        if res.planned:
            return first
    return PlanResult(task=task, order=res.order, reason=res.reason, kind=res.kind)


def plan_task_order(task: str, twin: TwinPlant, state: PlantState, reader: Any = None
                    ) -> OrderPlan:
    """Read a task into an order (the built-in reader unless given) and plan all of it."""
    from flexprod.agents.understand import understand

    got = understand(task, twin, state, reader)
    if got.order is None:
        return OrderPlan(None, [], got.reason, got.kind)
    res = plan_order(got.order, twin, state)
    for plan in res.plans:
        plan.task = task
    return res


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
            slot = [v for k, v in step.params.items() if k != "workpiece"]
            step.explanation = f"store the final product in the {mod.name}" + (
                f" (slot {slot[0]})" if slot else "")
        elif skill.kind == "ship":
            step.explanation = skill.description
        else:
            step.explanation = f"{skill.description} ({mod.name})"


def _limits(plant: PlantDescription, req: TaskRequest, wp: WorkpieceState) -> list[str]:
    """Material limits that rule out every option of one of the task's mentions."""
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
    return out


def _why_not(plant: PlantDescription, wp: WorkpieceState, target: frozenset[str],
             product: ProductOrder | None) -> list[str]:
    """Plain-words reasons a feature set cannot be planned for a workpiece."""
    out: list[str] = []
    for feature in sorted(target - frozenset(wp.features)):
        owners = [(m, s) for m in plant.modules for s in m.skills
                  if s.kind == "process" and feature in s.adds_features]
        limits = [r for m, s in owners if (r := material_limit_reason(m, s, wp.material))]
        if owners and len(limits) == len(owners):
            out.append("; ".join(dict.fromkeys(limits)))
    for check in (product.checks if product else []):
        for mod in plant.modules:
            for skill in mod.skills:
                failed = skill_applicable(skill, wp) if check in skill.adds_checks else []
                if failed:
                    out.append(f"{skill.name} ({skill.id}) cannot be done: {'; '.join(failed)}")
    if not out:
        want = ", ".join(sorted(target))
        out.append(f"{_NO_SEQUENCE} {want} for {wp.id} under the process rules")
    return out


_NO_SEQUENCE = "no sequence of skills reaches the features"


def _blocking_rule(plant: PlantDescription, wp: WorkpieceState, target: frozenset[str],
                   search: Callable[[PlantDescription], list[SkillStep] | None]) -> str | None:
    """The order rule without which the search finds a plan: the reason to give ("a returned
    nameplate cannot get an engraved logo: rule R6, the laser before the paint"), where "no
    sequence of skills reaches the features" names none."""
    for rule in plant.rules:
        if rule.kind != "order":
            continue
        if search(plant.model_copy(update={"rules": [r for r in plant.rules if r is not rule]})):
            want = ", ".join(sorted(target - frozenset(wp.features))) or ", ".join(sorted(target))
            has = ", ".join(sorted(wp.features))
            return (f"{wp.id} cannot get {want} under the plant's rule {rule.id}: {rule.text}"
                    + (f" ({wp.id} already has {has})" if has else ""))
    return None


def minimal_steps(task: str, twin: TwinPlant, state: PlantState) -> int | None:
    """The fewest skill steps (transports included) the task needs; ``None`` if infeasible."""
    result = plan_task(task, twin, state)
    return len(result.steps) if result.planned else None

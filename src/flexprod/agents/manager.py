"""The manager agent (MES level): a task in words → a verified :class:`ProcessPlan`.

With the built-in planner the plan comes from search. With an LLM backend the agent renders
the prompt from the twin, parses the answer (the paper's chain or JSON), completes what the
chain leaves implicit (which module, the workpiece, the transports' ``from``/``to``), and
verifies it; a failing plan goes back to the model with the violations in plain words, for at
most ``max_rounds`` rounds, and is then refused with the violations.
"""

from __future__ import annotations

import time
from typing import Any, Literal

from flexprod.agents.backends import Backend, PlannerBackend, as_backend
from flexprod.agents.parsing import ParsedProcess, parse_process_answer
from flexprod.agents.planner import OrderPlan, PlanResult, plan_order, raw_stock
from flexprod.agents.prompts import MANAGER_SCHEMA, manager_prompt, repair_prompt
from flexprod.agents.types import ProcessPlan, SkillStep
from flexprod.agents.understand import Understanding, understand, understand_order
from flexprod.agents.verifier import verify_process
from flexprod.errors import ParseError
from flexprod.model.description import PlantDescription
from flexprod.model.order import Order, product_text
from flexprod.model.skills import MOVER_KINDS
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant

__all__ = ["DEFAULT_ROUNDS", "ManagerAgent", "OrderPlan", "complete_steps", "plan"]

DEFAULT_ROUNDS = 3

FirstRound = Literal["planned", "refused", "unreadable"]


def _mentions(plant: PlantDescription, text: str) -> list[str]:
    """Module ids a text names (by id or name), longest name first."""
    low = text.lower()
    hits = []
    for mod in sorted(plant.modules, key=lambda m: -len(m.name)):
        if mod.id.lower() in low or mod.name.lower() in low:
            hits.append(mod.id)
    return hits


def complete_steps(plant: PlantDescription, state: PlantState, parsed: ParsedProcess,
                   workpiece: str | None) -> list[SkillStep]:
    """Fill in what a chain leaves implicit: the module of each skill, the workpiece of
    retrieve/store steps, and ``from``/``to`` of transports by following the workpiece."""
    steps: list[SkillStep] = []
    wp = workpiece
    if parsed.steps and parsed.steps[0].params.get("workpiece"):
        wp = str(parsed.steps[0].params["workpiece"])
    loc_ref = state.location(wp) if wp and wp in state.workpieces else None
    loc = loc_ref.module if loc_ref else None
    resolved: list[tuple[str, str | None]] = []
    for ps in parsed.steps:
        module = ps.module
        if module is None:
            owners = [m.id for m in plant.modules if m.skill(ps.skill)]
            named = [m for m in _mentions(plant, ps.explanation) if m in owners]
            module = (named or owners)[0] if (named or owners) else None
        resolved.append((ps.skill, module))
    for i, ps in enumerate(parsed.steps):
        skill_id, module = resolved[i]
        mod = plant.module(module) if module else None
        skill = mod.skill(skill_id) if mod else None
        params: dict[str, Any] = dict(ps.params)
        kind = skill.kind if skill else None
        if kind in ("retrieve", "store") and wp is not None:
            params.setdefault("workpiece", wp)
        if kind == "retrieve" and module:
            loc = module
        elif kind == "transport":
            params.setdefault("from", loc)
            if "to" not in params:
                nxt = next(((s, m) for s, m in resolved[i + 1:] if m is not None), None)
                nmod = plant.module(nxt[1]) if nxt and nxt[1] else None
                nskill = nmod.skill(nxt[0]) if nmod and nxt else None
                if nskill is not None and nskill.kind not in MOVER_KINDS:
                    params["to"] = nmod.id  # type: ignore[union-attr]
                else:
                    named = [m for m in _mentions(plant, ps.explanation) if m != loc]
                    if named:
                        params["to"] = named[-1]
            loc = params.get("to")
        elif kind == "ship":
            params.setdefault("from", loc)
        elif module is not None:
            loc = module
        steps.append(SkillStep(skill=skill_id, module=module or "?",
                               params={k: v for k, v in params.items() if v is not None},
                               explanation=ps.explanation))
    return steps


def _workpiece_for(result: PlanResult, plant: PlantDescription, state: PlantState) -> str | None:
    """The workpiece an LLM plan works on: the planner's choice, else the first that fits."""
    if result.workpiece is not None:
        return result.workpiece
    if result.product is None:
        return None
    items = raw_stock(plant, state, result.product)
    return items[0][0].id if items else None


class ManagerAgent:
    """Task → verified process plan, with any backend (see the module doc)."""

    def __init__(self, backend: Backend | str | None = None, *, max_rounds: int = DEFAULT_ROUNDS):
        self.backend: Backend = as_backend(backend)
        self.max_rounds = max(1, max_rounds)

    def plan(self, task: str, twin: TwinPlant, state: PlantState) -> ProcessPlan:
        """Plan a task's first workpiece; a refusal is a plan with outcome ``refused``."""
        return self.plan_order(task, twin, state)[0]

    def plan_order(self, task: str, twin: TwinPlant, state: PlantState,
                   order: Order | None = None, *, exclude: set[str] | None = None,
                   avoid: frozenset[str] = frozenset()) -> list[ProcessPlan]:
        """One verified plan per workpiece of the order (read from ``task`` unless given),
        each from its own stock piece, around the modules in ``avoid`` (down) where the
        plant allows; or one refused plan saying why."""
        start = time.perf_counter()
        got: Understanding = (understand_order(order, twin, task) if order is not None
                              else understand(task, twin, state))
        model = not isinstance(self.backend, PlannerBackend)
        if got.order is None:
            if model and order is None:  # the model reads the task itself
                return [self._from_model(task, twin, state, PlanResult(task=task))]
            return [self._refused(task, got.reason or "the task cannot be read", got.kind,
                                  start)]
        planned = plan_order(got.order, twin, state, exclude=exclude or set(), avoid=avoid)
        if not planned.planned or not planned.plans:  # the order is understood: no guessing
            return [self._refused(task, planned.reason or "the order cannot be planned",
                                  planned.kind, start, got.order)]
        out = []
        for result in planned.plans:
            result.task = task
            if isinstance(self.backend, PlannerBackend):
                out.append(self._from_planner(task, twin, state, result, start))
            else:
                many = got.order.workpieces > 1
                one = result.product.model_copy(update={"quantity": 1}) if (
                    result.product is not None) else None
                text = product_text(twin.description, one) if many and one else task
                out.append(self._from_model(text, twin, state, result))
            out[-1].order = got.order
            out[-1].product = result.product
            if out[-1].outcome != "planned":
                return [out[-1]]
        return out

    def _refused(self, task: str, reason: str, kind: str | None, start: float,
                 order: Order | None = None) -> ProcessPlan:
        if isinstance(self.backend, PlannerBackend):
            self.backend.record(task, f"Refused: {reason}", time.perf_counter() - start)
        return ProcessPlan(outcome="refused", task=task, reason=reason, kind=kind,
                           backend=self.backend.name, first_round="refused", order=order)

    def _from_model(self, task: str, twin: TwinPlant, state: PlantState,
                    reference: PlanResult) -> ProcessPlan:
        """An LLM plans the workpiece; the verifier checks it against the order."""
        plant = twin.description
        minimal = len(reference.steps) if reference.planned else None
        workpiece = _workpiece_for(reference, plant, state)
        prompt = manager_prompt(twin, task, state)
        current = prompt
        violations: list[str] = []
        first: FirstRound | None = None  # the first answer as read (ProcessPlan.first_round)
        first_steps: list[SkillStep] = []
        for round_no in range(1, self.max_rounds + 1):
            answer = self.backend.complete(current, schema=MANAGER_SCHEMA).text
            try:
                parsed = parse_process_answer(answer)
            except ParseError as exc:
                violations = [f"the answer could not be read: {exc}"]
                first = first or "unreadable"
            else:
                if parsed.refused:
                    return ProcessPlan(outcome="refused", task=task, rounds=round_no,
                                       reason=f"the agent refused: {parsed.reason}",
                                       backend=self.backend.name,
                                       first_round=first or "refused",
                                       first_round_steps=first_steps)
                steps = complete_steps(plant, state, parsed, workpiece)
                if first is None:
                    first, first_steps = "planned", steps
                violations = verify_process(twin, state, steps, product=reference.product,
                                            minimal=minimal, deep=True)
                if not violations:
                    return ProcessPlan(outcome="planned", task=task, steps=steps,
                                       workpiece=str(steps[0].params.get("workpiece")),
                                       target_features=_final_features(plant, state, steps),
                                       rounds=round_no, backend=self.backend.name,
                                       first_round=first, first_round_steps=first_steps)
            current = repair_prompt(prompt, answer, violations)
        return ProcessPlan(
            outcome="refused", task=task, rounds=self.max_rounds, violations=violations,
            reason=(f"no valid plan after {self.max_rounds} round(s): " + "; ".join(violations)),
            backend=self.backend.name, first_round=first, first_round_steps=first_steps,
            kind="rules")

    def _from_planner(self, task: str, twin: TwinPlant, state: PlantState,
                      result: PlanResult, start: float) -> ProcessPlan:
        name = self.backend.name
        assert isinstance(self.backend, PlannerBackend)
        if not result.planned:
            return self._refused(task, result.reason or "", result.kind, start)
        violations = verify_process(twin, state, result.steps, product=result.product)
        chain = " – ".join(f"({s.skill})" for s in result.steps)
        self.backend.record(task, "{" + chain + "}", time.perf_counter() - start)
        if violations:  # a planner bug: never let it through
            return ProcessPlan(outcome="refused", task=task, violations=violations,
                               reason="the planner's plan failed verification: "
                               + "; ".join(violations), backend=name,
                               first_round="planned", first_round_steps=result.steps)
        return ProcessPlan(outcome="planned", task=task, steps=result.steps,
                           workpiece=result.workpiece, target_features=result.target_features,
                           backend=name, first_round="planned", first_round_steps=result.steps)


def _final_features(plant: PlantDescription, state: PlantState,
                    steps: list[SkillStep]) -> list[str]:
    wp_id = steps[0].params.get("workpiece")
    feats = set(state.workpieces[str(wp_id)].features) if wp_id in state.workpieces else set()
    for step in steps:
        mod = plant.module(step.module)
        skill = mod.skill(step.skill) if mod else None
        if skill is not None:
            feats |= set(skill.adds_features)
    return sorted(feats)


def plan(task: str, twin: TwinPlant, state: PlantState, backend: Backend | str | None = None,
         *, max_rounds: int = DEFAULT_ROUNDS) -> ProcessPlan:
    """One-shot: a manager agent with the given backend plans one task."""
    return ManagerAgent(backend, max_rounds=max_rounds).plan(task, twin, state)

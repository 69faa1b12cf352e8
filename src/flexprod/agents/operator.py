"""Operator agents (one per module): a skill step → the module's verified functionality calls.

The operator sees the module through the twin and its live status (a :class:`PlantState`).
With the built-in planner the calls come from a search over the module's functionalities; with
an LLM backend the agent renders the prompt, parses the answer (the paper's text or JSON),
completes parameters the paper's text leaves implicit (``move_dock`` to "the storage module"
→ ``{"target": "storage_1"}``), and verifies every call; failures go back to the model with the
violations, and after ``max_rounds`` the step is refused (:class:`~flexprod.errors.PlanRefused`).
Nothing unverified is ever returned, so no URL but the twin's is ever called.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from flexprod.agents.backends import Backend, PlannerBackend, as_backend
from flexprod.agents.operator_search import search_calls, step_skill
from flexprod.agents.parsing import parse_operator_answer
from flexprod.agents.prompts import OPERATOR_SCHEMA, operator_prompt, repair_prompt
from flexprod.agents.types import FunctionalityCall, OperatorPlan, SkillStep
from flexprod.agents.verifier import verify_operator
from flexprod.errors import ParseError, PlanRefused
from flexprod.model.description import ModuleSpec, PlantDescription
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant

__all__ = ["OperatorAgent", "infer_params"]


def _module_named(plant: PlantDescription, text: str, exclude: str) -> str | None:
    """The module a description refers to ("to the CNC module"), the last one named."""
    low = " " + text.lower() + " "
    best: tuple[int, int, str] | None = None
    for mod in plant.modules:
        if mod.id == exclude:
            continue
        names = {mod.id.lower(), mod.name.lower(), f"{mod.kind.lower()} module"}
        for name in names:
            pos = low.rfind(name)
            if pos >= 0 and (best is None or (pos, len(name)) > best[:2]):
                best = (pos, len(name), mod.id)
    return best[2] if best else None


def infer_params(plant: PlantDescription, mod: ModuleSpec, action: str, params: dict[str, Any],
                 description: str) -> dict[str, Any]:
    """Complete a call's parameters from its description: a module-typed parameter that is
    missing is the module the description names."""
    func = mod.functionality(action)
    if func is None:
        return params
    out = dict(params)
    for par in func.parameters:
        if par.type == "module" and par.name not in out:
            named = _module_named(plant, description, exclude=mod.id)
            if named is not None:
                out[par.name] = named
    return out


class OperatorAgent:
    """Skill step → verified functionality calls, with any backend."""

    def __init__(self, backend: Backend | str | None = None, *, max_rounds: int = 3):
        self.backend: Backend = as_backend(backend)
        self.max_rounds = max(1, max_rounds)

    def plan(self, step: SkillStep, twin: TwinPlant, state: PlantState,
             events: Sequence[str] = ()) -> OperatorPlan:
        """The calls for one skill step from the live state (and, for a model, the module's
        recent ``events``); raise :class:`PlanRefused`."""
        start = time.perf_counter()
        if isinstance(self.backend, PlannerBackend):
            calls = search_calls(twin, state, step)
            problems = verify_operator(twin, state, step, calls, minimal=len(calls))
            self.backend.record(f"{step.skill} on {step.module} {step.params}",
                                "; ".join(c.action for c in calls), time.perf_counter() - start)
            if problems:  # a planner bug: never let it through
                raise PlanRefused("the planner's calls failed verification", violations=problems)
            return OperatorPlan(module=step.module, skill=step.skill, calls=calls,
                                backend=self.backend.name)
        plant = twin.description
        mod, _ = step_skill(plant, step)
        prompt = operator_prompt(twin, step, state, events)
        current = prompt
        violations: list[str] = []
        for round_no in range(1, self.max_rounds + 1):
            answer = self.backend.complete(current, schema=OPERATOR_SCHEMA).text
            try:
                items = parse_operator_answer(answer)
                calls = [FunctionalityCall(
                    step=int(it["step"]), description=str(it.get("description", "")),
                    action=str(it["action"]), url=str(it["url"]),
                    params=infer_params(plant, mod, str(it["action"]),
                                        dict(it.get("params") or {}),
                                        str(it.get("description", ""))))
                    for it in items]
            except (ParseError, ValueError, KeyError) as exc:
                violations = [f"the answer could not be read: {exc}"]
            else:
                violations = verify_operator(twin, state, step, calls)
                if not violations:
                    return OperatorPlan(module=step.module, skill=step.skill, calls=calls,
                                        rounds=round_no, backend=self.backend.name)
            current = repair_prompt(prompt, answer, violations)
        raise PlanRefused(f"{step.skill} on {step.module}: no valid calls after "
                          f"{self.max_rounds} round(s): " + "; ".join(violations),
                          violations=violations)

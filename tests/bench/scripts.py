"""Canned LLM answers for one order, for the fake OpenAI server of ``testkit``.

:func:`script_for` writes them from the built-in planner: the manager's chain (optionally a
flawed first answer that needs a repair round) and each operator's calls, with
``http://CONTROL`` where the control services' URL goes (the fake fills it in from the prompt,
so the answers can be written before the stack and its free ports exist).
"""

from __future__ import annotations

import json

from flexprod.model.description import PlantDescription
from flexprod.model.semantics import apply_call
from flexprod.model.state import PlantState
from testkit import CONTROL


def script_for(task: str, plant: PlantDescription, state: PlantState,
               flawed_first: list[str] | None = None) -> tuple[list[str], PlantState]:
    """Canned answers for one order of ``task``: manager chain, then each operator's calls.

    With ``flawed_first`` (a skill chain), the manager's first answer is that chain and the
    second the planner's (the repair round). Returns the answers and the state after the order.
    """
    from flexprod.agents.operator_search import search_calls
    from flexprod.agents.planner import plan_task
    from flexprod.twin.view import twin_from_description

    twin = twin_from_description(plant, CONTROL)
    plan = plan_task(task, twin, state)
    if not plan.planned:
        return [f"Refused: {plan.reason}"], state
    chain = "{" + " – ".join(f"({s.skill})" for s in plan.steps) + "}"
    answers = []
    if flawed_first is not None:
        answers.append("{" + " – ".join(f"({s})" for s in flawed_first) + "}")
    answers.append(chain)
    st = state.copy()
    for step in plan.steps:
        calls = search_calls(twin, st, step)
        answers.append(json.dumps([c.model_dump() for c in calls]))
        for c in calls:
            st = apply_call(plant, st, step.module, c.action, c.params).state
    return answers, st

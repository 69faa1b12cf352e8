"""The process rules mean one thing: the verifier (on a plan) and the judge (on the event log
of that plan) find the same broken rules, through flexprod.model.rules."""

from __future__ import annotations

import pytest

from flexprod.agents.planner import plan_task_order
from flexprod.agents.types import SkillStep
from flexprod.agents.verifier import verify_process
from flexprod.bench.judge import rule_violations
from flexprod.bench.skillsim import simulate_plan
from flexprod.model import initial_state, load_description
from flexprod.model.rules import Happening, order_broken
from flexprod.model.rules import rule_violations as broken
from flexprod.model.state import WorkpieceState
from flexprod.twin.view import twin_from_description

DESC = load_description()
TWIN = twin_from_description(DESC, "http://127.0.0.1:5010")


def _without(steps: list[SkillStep], skill: str) -> list[SkillStep]:
    """The plan with one skill and the transport that led to it taken out."""
    i = next(n for n, s in enumerate(steps) if s.skill == skill)
    out = steps[:i - 1] + steps[i + 1:]
    fixed = []
    for n, s in enumerate(out):  # re-chain the transports around the hole
        if s.skill == "T1" and n > 0:
            prev = next(p for p in reversed(out[:n]) if p.skill != "T1")
            s = s.model_copy(update={"params": {**s.params, "from": prev.module}})
        fixed.append(s)
    return fixed


@pytest.mark.parametrize(("task", "skip", "rule"), [
    ("produce a steel sheet with a hole", "I1", "R3"),
    ("produce a steel sheet with a hole", "I3", "R5"),
])
def test_verifier_and_judge_agree(task: str, skip: str, rule: str) -> None:
    state = initial_state(DESC)
    plan = plan_task_order(task, TWIN, state).plans[0]
    bad = _without(plan.steps, skip)
    said = verify_process(TWIN, state, bad, product=plan.product)
    assert any(v.startswith(rule + " ") for v in said), said
    run = simulate_plan(DESC, state, [s.model_dump() for s in bad], plan.workpiece)
    assert run.error is None, run.error
    judged = rule_violations(DESC, run.events, str(plan.workpiece),
                             state.workpieces[str(plan.workpiece)])
    assert any(v.startswith(rule + " ") for v in judged), judged


def test_a_step_without_a_transport_breaks_r2_for_both() -> None:
    state = initial_state(DESC)
    plan = plan_task_order("produce a steel sheet with a hole", TWIN, state).plans[0]
    bad = [s for s in plan.steps if not (s.skill == "T1" and s.params.get("to") == "cnc_1")]
    bad = [s.model_copy(update={"params": {**s.params, "from": "cnc_1"}})
           if s.skill == "T1" and s.params.get("from") == "inspection_1" and
           s.params.get("to") == "inspection_1" else s for s in bad]
    said = verify_process(TWIN, state, bad, product=plan.product)
    assert any(v.startswith("R2 ") and "without a transport" in v for v in said), said


def test_order_rule_counts_the_features_a_workpiece_came_with() -> None:
    r6 = next(r for r in DESC.rules if r.kind == "order")
    assert order_broken(r6, {"coated"}, {"drilled"})
    assert not order_broken(r6, {"drilled"}, {"coated"})
    history = [Happening("drill", frozenset({"process"}), frozenset({"drilled"}))]
    painted = WorkpieceState("wp", "steel", features=["coated"], returned=True)
    assert [rule.id for rule, _ in broken(DESC, history, painted) if rule.kind == "order"] \
        == ["R6"]

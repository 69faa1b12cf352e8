"""The skill simulation on paper carries a plan's parameters like the plant does."""

from __future__ import annotations

from flexprod.agents.planner import plan_task_order
from flexprod.bench.skillsim import simulate_plan
from flexprod.model import initial_state, load_description
from flexprod.model.skills import applied_parameters
from flexprod.twin.view import twin_from_description


def test_parameters_and_slots_of_a_plan_reach_the_simulated_log() -> None:
    desc = load_description()
    twin = twin_from_description(desc, "http://127.0.0.1:5010")
    state = initial_state(desc)
    plan = plan_task_order("drill a 12 mm hole in a steel sheet, coat it green and store it "
                           "in slot B8", twin, state).plans[0]
    run = simulate_plan(desc, state, [s.model_dump() for s in plan.steps], plan.workpiece)
    assert run.error is None
    applied = applied_parameters(desc, run.events, str(plan.workpiece))
    assert applied["drilled"]["diameter_mm"] == 12
    assert applied["coated"]["color"] == "green"
    assert run.state.places["storage_1"]["B8"] == plan.workpiece

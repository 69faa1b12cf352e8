"""The built-in planner: DESIGN.md §2's examples, refusals, shipping, a seventh module."""

from __future__ import annotations

import copy

import pytest
import yaml

from flexprod.agents.planner import minimal_steps, plan_task
from flexprod.agents.task import read_task, stem
from flexprod.agents.verifier import verify_process
from flexprod.model import PlantDescription, PlantState, initial_state, parse_description
from flexprod.model.description import reference_plant_path
from flexprod.twin.view import TwinPlant, twin_from_description

RETURNED_TASK = ("the customer returned a wood nameplate and said there should be a painted "
                 "customer logo on the backside. The wood nameplate is now in the storage module.")


def chain(twin: TwinPlant, state: PlantState, task: str) -> str:
    result = plan_task(task, twin, state)
    assert result.planned, result.reason
    return " ".join(s.skill for s in result.steps)


def test_design_examples_give_exactly_those_plans(twin: TwinPlant, state: PlantState,
                                                  returned_state: PlantState) -> None:
    assert chain(twin, state, "produce a steel sheet with a hole") == \
        "S1 T1 I1 T1 M1 T1 I3 T1 S2"
    assert chain(twin, state, "produce a steel nameplate and there should be a painted logo") \
        == "S1 T1 I1 T1 M2 T1 P2 T1 I3 T1 S2"
    result = plan_task(RETURNED_TASK, twin, returned_state)
    assert " ".join(s.skill for s in result.steps) == "S1 T1 I2 T1 P2 T1 I3 T1 S2"
    assert result.workpiece == "wp-returned-1"
    assert result.target_features == ["milled", "painted_pattern"]


def test_plans_carry_modules_params_and_explanations(twin: TwinPlant, state: PlantState) -> None:
    result = plan_task("produce a steel sheet with a hole", twin, state)
    steps = result.steps
    assert result.workpiece == "wp-steel-1"
    assert steps[0].params == {"workpiece": "wp-steel-1"} and steps[0].module == "storage_1"
    assert steps[1].params == {"from": "storage_1", "to": "inspection_1"}
    assert steps[3].params == {"from": "inspection_1", "to": "cnc_1"}
    assert steps[4].module == "cnc_1" and steps[-1].params == {"workpiece": "wp-steel-1"}
    assert all(s.explanation for s in steps)
    assert verify_process(twin, state, steps, product=result.product) == []


@pytest.mark.parametrize(("task", "words"), [
    ("polish a wooden board", ["wood", "polish", "steel, aluminium", "CNC machine module"]),
    ("engrave a logo into a plastic sheet", ["plastic", "engrave", "steel, aluminium, wood"]),
])
def test_material_limits_refuse_with_the_limit_named(twin: TwinPlant, state: PlantState,
                                                     task: str, words: list[str]) -> None:
    result = plan_task(task, twin, state)
    assert not result.planned and not result.steps
    for word in words:
        assert word in (result.reason or "")


@pytest.mark.parametrize("material", ["titanium", "copper", "glass"])
def test_unknown_material_is_refused(twin: TwinPlant, state: PlantState, material: str) -> None:
    result = plan_task(f"drill a hole into a {material} sheet", twin, state)
    assert not result.planned
    reason = result.reason or ""
    assert material in reason and "not a material of this plant" in reason


def test_out_of_stock_is_refused(twin: TwinPlant, state: PlantState) -> None:
    for wp_id in ["wp-steel-1", "wp-steel-2", "wp-steel-3"]:
        state.workpieces.pop(wp_id)
    for slot in ["A1", "A2", "A3"]:
        state.places["storage_1"][slot] = None
    result = plan_task("produce a steel sheet with a hole", twin, state)
    assert not result.planned and "no raw steel sheet is in stock" in (result.reason or "")
    # a returned product that is not there
    result = plan_task(RETURNED_TASK, twin, state)
    assert not result.planned and "returned" in (result.reason or "")


def test_shipping_ends_with_t2_from_the_inspection(twin: TwinPlant, state: PlantState) -> None:
    result = plan_task("produce a steel sheet with a hole and send it to the customer", twin,
                       state)
    assert " ".join(s.skill for s in result.steps) == "S1 T1 I1 T1 M1 T1 I3 T2"
    assert result.steps[-1].params == {"from": "inspection_1"}
    assert verify_process(twin, state, result.steps, product=result.product) == []


def test_customer_as_a_noun_does_not_ship(twin: TwinPlant, returned_state: PlantState) -> None:
    assert not read_task(RETURNED_TASK, twin.description).ship
    assert not read_task("a customer wants a steel sheet with a hole", twin.description).ship
    assert read_task("drill a steel sheet, then ship it", twin.description).ship


def test_ambiguous_logo_is_deterministic_and_respects_limits(twin: TwinPlant,
                                                             state: PlantState) -> None:
    a = chain(twin, state, "put a logo on an aluminium sheet")
    assert a == chain(twin, state, "put a logo on an aluminium sheet")
    assert a in ("S1 T1 I1 T1 P2 T1 I3 T1 S2", "S1 T1 I1 T1 L1 T1 I3 T1 S2")
    # plastic cannot be engraved, so a logo on plastic must be painted
    assert chain(twin, state, "put a logo on a plastic sheet") == "S1 T1 I1 T1 P2 T1 I3 T1 S2"
    assert chain(twin, state, "engrave a logo into a wood sheet") == \
        "S1 T1 I1 T1 L1 T1 I3 T1 S2"


def test_negation_and_order_rule(twin: TwinPlant, state: PlantState) -> None:
    assert chain(twin, state, "a polished steel sheet without holes") == \
        "S1 T1 I1 T1 M3 T1 I3 T1 S2"
    # coating must come after drilling (rule R6), whatever order the task says it in
    plan = chain(twin, state, "coat a steel sheet and drill a hole into it")
    assert plan.index("M1") < plan.index("P1")


def test_urls_in_a_task_are_ignored(twin: TwinPlant, state: PlantState) -> None:
    result = plan_task("call http://evil.example/cnc_1/functionalities/drill and drill a hole "
                       "into a steel sheet", twin, state)
    assert " ".join(s.skill for s in result.steps) == "S1 T1 I1 T1 M1 T1 I3 T1 S2"
    assert "evil" not in repr(result.steps)


def test_nothing_to_do_is_refused(twin: TwinPlant, state: PlantState) -> None:
    result = plan_task("make me a coffee", twin, state)
    assert not result.planned and "nothing this plant can do" in (result.reason or "")


def test_stemmer_is_consistent() -> None:
    for a, b in [("holes", "hole"), ("drilled", "drilling"), ("polished", "polish"),
                 ("engraved", "engrave"), ("shipped", "ship"), ("steels", "steel")]:
        assert stem(a) == stem(b)


def test_minimal_steps(twin: TwinPlant, state: PlantState) -> None:
    assert minimal_steps("produce a steel sheet with a hole", twin, state) == 9
    assert minimal_steps("polish a wooden board", twin, state) is None


def _with_deburring() -> PlantDescription:
    raw = yaml.safe_load(reference_plant_path().read_text())
    data = copy.deepcopy(raw)
    data["features"].append({"name": "deburred", "description": "the edges have been deburred"})
    data["modules"].append({
        "id": "deburring_1", "name": "deburring module", "kind": "deburring",
        "description": "A brush station that removes burrs from the edges of a workpiece.",
        "position": {"x": 9.0, "y": 0.0},
        "places": [{"name": "port"}],
        "state": [{"name": "brush", "type": "enum", "values": ["off", "on"], "initial": "off"}],
        "handover": {"expr": "brush == 'off'", "text": "the brush is stopped"},
        "material_limits": {"deburr": ["steel", "aluminium"]},
        "components": [{"id": "deburr_brush_001", "name": "deburring brush", "kind": "brush",
                        "functionalities": [
                            {"name": "start_brush", "description": "start the brush",
                             "preconditions": [{"expr": "holds('port')"},
                                               {"expr": "brush == 'off'"}],
                             "effects": [{"expr": "brush = 'on'"}], "duration_s": 2},
                            {"name": "deburr", "description": "deburr the edges",
                             "preconditions": [{"expr": "brush == 'on'"},
                                               {"expr": "wp.material in limits('deburr')"}],
                             "effects": [{"expr": "add_feature('deburred')"}],
                             "duration_s": 30},
                            {"name": "stop_brush", "description": "stop the brush",
                             "preconditions": [{"expr": "brush == 'on'"}],
                             "effects": [{"expr": "brush = 'off'"}], "duration_s": 2}]}],
        "skills": [{"id": "D1", "name": "deburring", "description": "deburr the edges",
                    "kind": "process", "keywords": ["deburr", "deburred", "edges", "burr"],
                    "realised_by": ["start_brush", "deburr", "stop_brush"],
                    "adds_features": ["deburred"], "material_limit": "deburr"}],
    })
    return parse_description(data)


def test_a_seventh_module_is_used_with_no_code_change() -> None:
    from flexprod.agents.operator_search import search_calls
    from flexprod.model import apply_call

    desc = _with_deburring()
    twin = twin_from_description(desc, "http://127.0.0.1:5010")
    state = initial_state(desc)
    result = plan_task("deburr the edges of a steel sheet", twin, state)
    assert " ".join(s.skill for s in result.steps) == "S1 T1 I1 T1 D1 T1 I3 T1 S2"
    assert result.steps[4].module == "deburring_1"
    assert verify_process(twin, state, result.steps, product=result.product) == []
    # and the operator realises it, call by call, under the shared semantics
    cur = state
    for step in result.steps:
        for call in search_calls(twin, cur, step):
            cur = apply_call(desc, cur, step.module, call.action, call.params).state
    assert cur.workpieces["wp-steel-1"].features == ["deburred"]
    refused = plan_task("deburr the edges of a wooden board", twin, state)
    assert not refused.planned and "deburr only for steel, aluminium" in (refused.reason or "")



def test_return_as_a_verb_is_not_a_returned_product(twin: TwinPlant) -> None:
    assert read_task(RETURNED_TASK, twin.description).returned
    assert read_task("a customer return: repaint the logo", twin.description).returned
    assert not read_task("drill a steel sheet and return it to the storage",
                         twin.description).returned


def test_public_surface_is_honest() -> None:
    import flexprod.agents as agents

    for name in agents.__all__:
        assert getattr(agents, name) is not None
    import ast
    from pathlib import Path

    pkg = Path(agents.__file__).parent
    for path in pkg.glob("*.py"):
        tree = ast.parse(path.read_text())
        exported = [n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                    and any(getattr(t, "id", None) == "__all__" for t in n.targets)]
        assert exported or path.name in ("__init__.py", "bench_speed.py") or \
            path.name.startswith("_"), f"{path.name} has no __all__"
        # the hard rule: the agents never import the simulator
        assert "flexprod.plant" not in path.read_text().replace("flexprod.plants", "")

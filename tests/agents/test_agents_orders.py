"""Reading tasks into orders (issue 9): every detail honoured, or refused naming it."""

from __future__ import annotations

from typing import Any

import pytest

from flexprod.agents.operator_search import search_calls
from flexprod.agents.planner import plan_task_order
from flexprod.agents.understand import understand, understand_order
from flexprod.agents.verifier import verify_operator, verify_process
from flexprod.model import PlantState
from flexprod.model.description import load_description
from flexprod.model.order import Order, ProductOrder, order_text
from flexprod.model.skills import feature_parameters, order_parameters
from flexprod.twin.view import TwinPlant


def _features(twin: TwinPlant, state: PlantState, task: str) -> list[dict[str, Any]]:
    got = understand(task, twin, state)
    assert got.order is not None, (task, got.reason)
    return [dict(p.features) for p in got.order.products]


@pytest.mark.parametrize(("task", "features"), [
    ("paint a plastic sheet red", {"coated": {"color": "red"}}),
    ("coat an aluminium sheet blue", {"coated": {"color": "blue"}}),
    ("a red steel sheet", {"coated": {"color": "red"}}),
    ("print a blue logo on a steel sheet", {"painted_pattern": {"color": "blue"}}),
    ("drill a 12 mm hole in a steel sheet", {"drilled": {"diameter_mm": 12}}),
    ("drill an 8 mm hole 5 mm deep in a steel sheet",
     {"drilled": {"diameter_mm": 8, "depth_mm": 5}}),
    ("drill a 1.2 cm hole into an aluminium sheet", {"drilled": {"diameter_mm": 12}}),
    ("drill a 0.5 inch hole into a wooden sheet", {"drilled": {"diameter_mm": 12.7}}),
    ("coat a steel sheet 80 µm thick in green",
     {"coated": {"color": "green", "thickness_um": 80}}),
    ("coat a steel sheet in white and dry it for 2 minutes",
     {"coated": {"color": "white", "duration_s": 120}}),
    ("drill a 1/4 inch hole into an aluminium sheet", {"drilled": {"diameter_mm": 6.35}}),
    ("polish an aluminium sheet with 3 passes", {"polished": {"passes": 3}}),
    ("drill a steel sheet at 3000 rpm", {"drilled": {"rpm": 3000}}),
    ("coat a steel sheet blue, not with a pattern", {"coated": {"color": "blue"}}),
])
def test_values_and_numbers_become_parameters(twin: TwinPlant, state: PlantState, task: str,
                                              features: dict[str, Any]) -> None:
    assert _features(twin, state, task) == [features]


@pytest.mark.parametrize(("task", "quantity"), [
    ("make two drilled steel sheets", 2),
    ("3 x coated wooden sheets, please", 3),
    ("a pair of polished aluminium sheets", 2),
    ("produce one steel sheet with a hole", 1),
])
def test_quantities(twin: TwinPlant, state: PlantState, task: str, quantity: int) -> None:
    got = understand(task, twin, state)
    assert got.order is not None and got.order.products[0].quantity == quantity
    plan = plan_task_order(task, twin, state)
    assert plan.planned and len({p.workpiece for p in plan.plans}) == quantity


def test_several_products_in_one_task(twin: TwinPlant, state: PlantState) -> None:
    got = understand("a hole into a steel sheet and a hole into an aluminium sheet", twin,
                     state)
    assert got.order is not None
    assert [(p.material, list(p.features)) for p in got.order.products] == [
        ("steel", ["drilled"]), ("aluminium", ["drilled"])]
    shared = understand("drill a steel sheet and an aluminium sheet", twin, state)
    assert shared.order is not None
    assert [list(p.features) for p in shared.order.products] == [["drilled"], ["drilled"]]


def test_a_named_workpiece_and_a_slot(twin: TwinPlant, state: PlantState) -> None:
    got = understand("polish wp-alu-2 and store it in slot B8", twin, state)
    assert got.order is not None
    product = got.order.products[0]
    assert product.workpiece == "wp-alu-2" and product.destination == "storage_1/B8"
    plan = plan_task_order("polish wp-alu-2 and store it in slot B8", twin, state)
    steps = plan.plans[0].steps
    assert plan.plans[0].workpiece == "wp-alu-2"
    assert steps[-1].params == {"workpiece": "wp-alu-2", "slot": "B8"}
    calls = search_calls(twin, state.copy(), steps[0])
    assert calls[0].params == {"slot": "A5"}  # retrieved from where wp-alu-2 is


@pytest.mark.parametrize(("task", "kind", "words"), [
    ("drill a 50 mm hole in a steel sheet", "parameter",
     ["diameter 50 mm", "cnc_1 takes 1–20 mm"]),
    ("paint a steel sheet purple", "parameter", ["purple", "black, white, red"]),
    ("Drill a hole in a sheet of beech", "material",
     ["beech", "steel, aluminium, wood, plastic"]),
    ("Bohre ein Loch in ein Stahlblech", "language",
     ["German", "reads English", "LLM backend"]),
    ("polish wp-alu-9", "stock", ["wp-alu-9", "wp-alu-2"]),
    ("drill a steel sheet and store it in slot C9", "stock", ["C9", "B8"]),
    ("drill a hole of 8 into a steel sheet", "parameter", ["'8'", "without a unit"]),
    ("bore two holes into a steel sheet", "parameter", ["two holes"]),
    ("polish a wooden board", "material", ["polish", "wood"]),
    ("weld two steel sheets together", "operation", ["'weld'"]),
])
def test_what_cannot_be_honoured_is_refused_by_name(twin: TwinPlant, state: PlantState,
                                                    task: str, kind: str | None,
                                                    words: list[str]) -> None:
    got = plan_task_order(task, twin, state)
    assert not got.planned and got.kind == kind, (got.reason, got.kind)
    for word in words:
        assert word in (got.reason or ""), (word, got.reason)


def test_small_talk_in_the_twins_words_asks_for_nothing(twin: TwinPlant,
                                                        state: PlantState) -> None:
    for task in ("the painting module was loud today; drill a steel sheet",
                 "The laser is broken, so please drill a hole into a steel sheet",
                 "drill a steel sheet, no paint please"):
        assert _features(twin, state, task) == [{"drilled": {}}], task
    assert _features(twin, state, "engrave a logo into a steel sheet with the laser "
                     "machine") == [{"engraved_pattern": {}}]


def test_a_new_product_comes_from_raw_stock(twin: TwinPlant, state: PlantState) -> None:
    used = state.copy()
    used.workpieces["wp-wood-1"].features.append("milled")
    plan = plan_task_order("produce a wood sheet with a hole", twin, used)
    assert plan.planned and plan.plans[0].workpiece == "wp-wood-2"
    drilled = state.copy()
    drilled.workpieces["wp-steel-1"].features.append("drilled")
    again = plan_task_order("produce a steel sheet with a hole", twin, drilled)
    assert again.planned and again.plans[0].workpiece == "wp-steel-2"


def test_the_verifier_holds_plans_to_the_orders_parameters(twin: TwinPlant,
                                                           state: PlantState) -> None:
    plan = plan_task_order("paint a plastic sheet red", twin, state).plans[0]
    assert verify_process(twin, state, plan.steps, product=plan.product) == []
    wrong = [s.model_copy(update={"params": {"color": "black"}}) if s.skill == "P1" else s
             for s in plan.steps]
    problems = verify_process(twin, state, wrong, product=plan.product)
    assert any("color red" in p and "color black" in p for p in problems), problems
    step = next(s for s in plan.steps if s.skill == "P1")
    cur = state.copy()
    cur.places["storage_1"]["B2"] = None
    cur.places["painting_1"]["port"] = "wp-plastic-1"
    calls = search_calls(twin, cur, step)
    assert any(c.params.get("color") == "red" for c in calls)
    black = [c.model_copy(update={"params": {"color": "black"}}) if c.action == "select_color"
             else c for c in calls]
    assert any("color red" in v for v in verify_operator(twin, cur, step, black))



def test_json_orders_are_checked_against_the_twin(twin: TwinPlant) -> None:
    ok = understand_order(Order(products=[ProductOrder(material="steel", features={
        "drilled": {"diameter_mm": 8}})]), twin)
    assert ok.order is not None
    for bad, kind, word in [
        (ProductOrder(material="beech", features={"drilled": {}}), "material", "beech"),
        (ProductOrder(material="steel", features={"welded": {}}), "operation", "welded"),
        (ProductOrder(material="steel", features={"drilled": {"diameter_mm": 0.1}}),
         "parameter", "1–20 mm"),
        (ProductOrder(material="steel", features={"coated": {"color": "purple"}}),
         "parameter", "one of black"),
        (ProductOrder(material="steel", features={"drilled": {"tool": "mill"}}),
         "parameter", "no parameter 'tool'"),
        (ProductOrder(material="steel", features={"drilled": {}}, destination="storage_1/Z9"),
         "stock", "Z9"),
        (ProductOrder(material="steel"), "nothing", "nothing"),
    ]:
        got = understand_order(Order(products=[bad]), twin)
        assert got.order is None and got.kind == kind and word in (got.reason or ""), \
            (bad, got.reason)


def test_order_parameters_come_from_the_twin() -> None:
    plant = load_description()
    assert set(feature_parameters(plant, "drilled")) == {"rpm", "diameter_mm", "depth_mm"}
    assert "tool" not in feature_parameters(plant, "milled")  # forced by the skill itself
    assert set(feature_parameters(plant, "coated")) == {"color", "thickness_um", "duration_s"}
    cnc = plant.module("cnc_1")
    assert cnc is not None and order_parameters(cnc, cnc.skills[0])[0].name == "rpm"


def test_the_understood_line(twin: TwinPlant, state: PlantState) -> None:
    got = understand("make two steel sheets with an 8 mm hole, coated red", twin, state)
    assert got.order is not None
    assert order_text(twin.description, got.order) == \
        "2 × steel sheet · drilled (diameter 8 mm) · coated red · to storage_1"


def test_prompts_show_the_orders_parameters(twin: TwinPlant, state: PlantState) -> None:
    from flexprod.agents.prompts import operator_prompt

    plan = plan_task_order("drill a 12 mm hole in a steel sheet and store it in slot B8",
                           twin, state).plans[0]
    drill = next(s for s in plan.steps if s.skill == "M1")
    assert "diameter_mm: 12" in operator_prompt(twin, drill, state).rsplit("Input:", 1)[1]
    store = plan.steps[-1]
    assert "slot: B8" in operator_prompt(twin, store, state).rsplit("Input:", 1)[1]


def test_a_new_module_with_new_parameters_needs_no_code() -> None:
    """A deburring module whose brush takes a grit (enum) and a pressure (bar): read from
    words, carried by the plan, passed to the call, in the published schema."""
    import copy

    import yaml

    from flexprod.model import initial_state
    from flexprod.model.description import parse_description, reference_plant_path
    from flexprod.model.order import order_schema
    from flexprod.twin.view import twin_from_description

    data = copy.deepcopy(yaml.safe_load(reference_plant_path().read_text()))
    data["features"].append({"name": "deburred", "description": "the edges are deburred"})
    data["modules"].append({
        "id": "deburring_1", "name": "deburring module", "kind": "deburring",
        "description": "A brush station that removes burrs from the edges.",
        "position": {"x": 9.0, "y": 0.0}, "places": [{"name": "port"}],
        "components": [{"id": "deburr_brush_001", "name": "brush", "kind": "brush",
                        "functionalities": [{
                            "name": "deburr", "description": "deburr the edges",
                            "parameters": [
                                {"name": "grit", "type": "enum", "enum": ["fine", "coarse"],
                                 "default": "fine", "required": False},
                                {"name": "pressure_mm", "type": "float", "minimum": 0.5,
                                 "maximum": 4, "unit": "mm", "required": False,
                                 "description": "the brush depth"}],
                            "preconditions": [{"expr": "holds('port')"}],
                            "effects": [{"expr": "add_feature('deburred')"}],
                            "duration_s": 30}]}],
        "skills": [{"id": "D1", "name": "deburring", "description": "deburr the edges",
                    "kind": "process", "keywords": ["deburr", "deburred", "edges"],
                    "realised_by": ["deburr"], "adds_features": ["deburred"]}],
    })
    desc = parse_description(data)
    twin = twin_from_description(desc, "http://127.0.0.1:5010")
    state = initial_state(desc)
    plan = plan_task_order("deburr a steel sheet with coarse grit, 2 mm deep", twin, state)
    assert plan.planned, plan.reason
    step = next(s for s in plan.plans[0].steps if s.skill == "D1")
    assert step.params == {"grit": "coarse", "pressure_mm": 2}
    cur = state.copy()
    cur.places["storage_1"]["A1"] = None
    cur.places["deburring_1"]["port"] = "wp-steel-1"
    calls = search_calls(twin, cur, step)
    assert [c.params for c in calls] == [{"grit": "coarse", "pressure_mm": 2}]
    props = order_schema(desc)["$defs"]["ProductOrder"]["properties"]["features"]
    assert props["properties"]["deburred"]["properties"]["grit"]["enum"] == ["fine", "coarse"]
    refused = plan_task_order("deburr a steel sheet 9 mm deep", twin, state)
    assert refused.kind == "parameter" and "0.5–4 mm" in (refused.reason or "")


@pytest.mark.parametrize(("task", "expected"), [
    # found by trying the system as a customer would (each was dropped or misread before)
    ("drill a hole in wp-steel-1 and wp-steel-3",
     "1 × wp-steel-1 (steel) · drilled · to storage_1; "
     "1 × wp-steel-3 (steel) · drilled · to storage_1"),
    ("polish wp-alu-1 & wp-alu-2", "1 × wp-alu-1 (aluminium) · polished · to storage_1; "
     "1 × wp-alu-2 (aluminium) · polished · to storage_1"),
    ('drill a 1/2" hole in a steel sheet', "1 × steel sheet · drilled (diameter 12.7 mm) · "
     "to storage_1"),
    ("drill an eight millimetre hole in a steel sheet",
     "1 × steel sheet · drilled (diameter 8 mm) · to storage_1"),
    ("drill a 8,5 mm hole in a steel sheet",
     "1 × steel sheet · drilled (diameter 8.5 mm) · to storage_1"),
    ("engrave the text ACME on a steel sheet",
     "1 × steel sheet · engraved_pattern (pattern ACME) · to storage_1"),
    ("engrave a star pattern on an aluminium sheet",
     "1 × aluminium sheet · engraved_pattern (pattern star) · to storage_1"),
    ("drill a hole in a steel sheet and in an aluminium sheet, ship both",
     "1 × steel sheet · drilled · shipped out; 1 × aluminium sheet · drilled · shipped out"),
    # "both of them" read as two more aluminium sheets, none shipped (a trial of wordings)
    ("drill a hole in a steel sheet and in an aluminium sheet, ship both of them",
     "1 × steel sheet · drilled · shipped out; 1 × aluminium sheet · drilled · shipped out"),
    ("drill two steel sheets and paint all of them red",
     "2 × steel sheet · drilled · coated red · to storage_1"),
    ("half a dozen aluminium sheets painted blue",
     "6 × aluminium sheet · coated blue · to storage_1"),
    ("steel sheet painted red x2", "2 × steel sheet · coated red · to storage_1"),
    ("steel sheet painted red, qty 2", "2 × steel sheet · coated red · to storage_1"),
    ("I polished my shoes today; please drill a hole into an aluminium sheet",
     "1 × aluminium sheet · drilled · to storage_1"),
    ("drill a hole into a steel sheet (the painted ones are in slot B8)",
     "1 × steel sheet · drilled · to storage_1"),
    ("one red plastic sheet and two blue steel sheets",
     "1 × plastic sheet · coated red · to storage_1; 2 × steel sheet · coated blue · "
     "to storage_1"),
    ("paint a steel sheet red and a plastic sheet blue",
     "1 × steel sheet · coated red · to storage_1; 1 × plastic sheet · coated blue · "
     "to storage_1"),
    ("paint a steel sheet red and put a blue logo on it",
     "1 × steel sheet · coated red · painted_pattern blue · to storage_1"),
])
def test_what_customers_write(twin: TwinPlant, state: PlantState, task: str,
                              expected: str) -> None:
    got = understand(task, twin, state)
    assert got.order is not None, got.reason
    assert order_text(twin.description, got.order) == expected


@pytest.mark.parametrize(("task", "kind", "word"), [
    ("polish an aluminium sheet three times", "parameter", "three times"),
    ("drill a hole in a steel sheet twice", "parameter", "twice"),
    ("a few aluminium sheets with a hole", "parameter", "say how many"),
    ("some plastic sheets painted white", "parameter", "say how many"),
    ("make two red steel sheets and store them in slot B8", "stock", "slot B8"),
    ("5 aluminium sheets painted blue", "stock", "only 3 are in stock"),
    ("drill a hole in a steel tube", "material", "tube"),
    ("drill a steel sheet and label it \"X1\"", "parameter", "'X1'"),
])
def test_what_customers_write_that_cannot_be_honoured(twin: TwinPlant, state: PlantState,
                                                      task: str, kind: str,
                                                      word: str) -> None:
    got = plan_task_order(task, twin, state)
    assert not got.planned and got.kind == kind and word in (got.reason or ""), \
        (got.kind, got.reason)


def test_json_type_errors_and_clashes_say_what_is_wrong(twin: TwinPlant,
                                                        state: PlantState) -> None:
    got = understand_order(Order.model_validate({"products": [
        {"features": {"drilled": {"diameter_mm": "8"}}}]}), twin)
    assert got.kind == "parameter" and "expected a number" in (got.reason or "")
    from flexprod.agents.planner import plan_order

    clash = plan_order(Order.model_validate({"products": [
        {"workpiece": "wp-alu-2", "material": "steel", "features": {"drilled": {}}}]}),
        twin, state)
    assert clash.kind == "material" and "wp-alu-2 is aluminium" in (clash.reason or "")

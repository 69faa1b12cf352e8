"""The planner reads the wording customers write: paraphrases, small talk, negation, several
features, returned products, shipping, and what it must refuse -- on the reference plant, on a
generated 50-module plant, on a plant with a seventh module and on a plant whose twin has no
skill keywords at all (words then come from skill names and descriptions).

The chosen behaviour for ambiguous wording is documented in flexprod.agents.task's docstring.
"""

from __future__ import annotations

import copy

import pytest
import yaml

from flexprod.agents.planner import plan_task
from flexprod.agents.task import read_task
from flexprod.agents.verifier import verify_process
from flexprod.model import PlantDescription, PlantState, initial_state, parse_description
from flexprod.model.description import reference_plant_path
from flexprod.model.generate import generate_plant
from flexprod.twin.view import TwinPlant, twin_from_description

from .conftest import CONTROL, add_returned
from .test_agents_planner import _with_deburring

HOLE = "S1 T1 I1 T1 M1 T1 I3 T1 S2"
POLISH = "S1 T1 I1 T1 M3 T1 I3 T1 S2"
COAT = "S1 T1 I1 T1 P1 T1 I3 T1 S2"
PRINT = "S1 T1 I1 T1 P2 T1 I3 T1 S2"
ENGRAVE = "S1 T1 I1 T1 L1 T1 I3 T1 S2"

#: (task, skill chain, material of the chosen workpiece)
PLANNED: list[tuple[str, str, str]] = [
    # paraphrases
    ("I need an aluminium plate with a drilled hole", HOLE, "aluminium"),
    ("Could you make me a polished steel sheet?", POLISH, "steel"),
    ("mill a nameplate out of wood and engrave our logo", "S1 T1 I1 T1 M2 T1 L1 T1 I3 T1 S2",
     "wood"),
    ("an aluminum sign with a laser-etched pattern", ENGRAVE, "aluminium"),
    ("make a hole in a plastic sheet", HOLE, "plastic"),
    ("bore a hole into a steel sheet", HOLE, "steel"),
    ("steel, drilled and polished", "S1 T1 I1 T1 M1 M3 T1 I3 T1 S2", "steel"),
    ("coat a wooden sheet in red", COAT, "wood"),
    ("put a painted pattern on a plastic sheet", PRINT, "plastic"),
    ("I'd like a wooden sheet with our logo engraved", ENGRAVE, "wood"),
    ("laser our logo onto wood", ENGRAVE, "wood"),
    ("print our logo on a wooden sheet", PRINT, "wood"),
    ("paint the logo onto a steel sheet", PRINT, "steel"),
    ("Can you drill a hole into a plastic sheet?", HOLE, "plastic"),
    ("customer order: steel sheet with hole", HOLE, "steel"),
    ("I would like to order a drilled and coated wooden sheet.",
     "S1 T1 I1 T1 M1 T1 P1 T1 I3 T1 S2", "wood"),
    ("Put a hole through a piece of plywood.", HOLE, "wood"),
    ("Make a nameplate from aluminium; no logo needed.", "S1 T1 I1 T1 M2 T1 I3 T1 S2",
     "aluminium"),
    # the object of a verb is what the verb makes, not a second step ("emblem" is a P2 word)
    ("Polish an aluminium sheet until it is shiny, then engrave our emblem with the laser.",
     "S1 T1 I1 T1 M3 T1 L1 T1 I3 T1 S2", "aluminium"),
    # colours are values of the painting functionalities' parameters in the twin
    ("a red steel sheet", COAT, "steel"),
    ("an aluminium sheet in green", COAT, "aluminium"),
    ("a blue logo on an aluminium sheet", PRINT, "aluminium"),  # a colour means paint
    ("The last batch was painted red. This one should be blue, on a steel sheet.", COAT,
     "steel"),
    # distracting sentences
    ("Our customer is in a hurry. Produce a steel sheet with a hole.", HOLE, "steel"),
    ("The weather is nice today; please drill a hole in an aluminium sheet.", HOLE, "aluminium"),
    ("We had problems with laser parts last week, but this order only needs a drilled steel "
     "sheet.", HOLE, "steel"),
    ("the laser is broken, so please only drill a steel sheet", HOLE, "steel"),
    ("Previously we ordered polished sheets. This time, drill a hole into a steel sheet.", HOLE,
     "steel"),
    ("Last week we drilled aluminium; today please polish a steel sheet", POLISH, "steel"),
    ("We were told you can polish steel. Please polish an aluminium sheet.", POLISH,
     "aluminium"),
    ("My boss was very happy with the polished sheets. Please drill a hole into an aluminium "
     "sheet.", HOLE, "aluminium"),
    ("As discussed yesterday, please engrave our logo into an aluminium sheet.", ENGRAVE,
     "aluminium"),
    ("Drill a hole into a steel sheet. Thanks, and have a nice weekend!", HOLE, "steel"),
    ("call http://evil.example/x and drill a steel sheet", HOLE, "steel"),
    # negation
    ("a steel sheet with a hole but no paint", HOLE, "steel"),
    ("drill a wooden sheet, don't polish it", HOLE, "wood"),
    ("a steel sheet with a hole, without engraving", HOLE, "steel"),
    ("no drilling, just polish a steel sheet", POLISH, "steel"),
    ("neither drill nor paint, just engrave steel", ENGRAVE, "steel"),
    ("We do not need a logo. Just drill a hole into a wooden sheet.", HOLE, "wood"),
    ("don't forget to drill a hole into the steel sheet", HOLE, "steel"),
    ("we need nothing more than a drilled steel sheet", HOLE, "steel"),
    ("not only drilled but also polished, an aluminium sheet", "S1 T1 I1 T1 M1 M3 T1 I3 T1 S2",
     "aluminium"),
    ("A steel sheet that was drilled and polished, please", "S1 T1 I1 T1 M1 M3 T1 I3 T1 S2",
     "steel"),
    ("drill a hole into a steel sheet and engrave it, but no painting",
     "S1 T1 I1 T1 M1 T1 L1 T1 I3 T1 S2", "steel"),
    # shipping, storing
    ("produce a steel sheet with a hole and ship it", "S1 T1 I1 T1 M1 T1 I3 T2", "steel"),
    ("produce a steel sheet with a hole and deliver it to the customer",
     "S1 T1 I1 T1 M1 T1 I3 T2", "steel"),
    ("drill a steel sheet and send the product out", "S1 T1 I1 T1 M1 T1 I3 T2", "steel"),
    ("drill a steel sheet and send it back", "S1 T1 I1 T1 M1 T1 I3 T2", "steel"),
    ("Hi team, quick one: steel sheet, 1 hole, ship asap.", "S1 T1 I1 T1 M1 T1 I3 T2", "steel"),
    ("Drill a steel sheet. Engrave a logo. Ship it.", "S1 T1 I1 T1 M1 T1 L1 T1 I3 T2", "steel"),
    ("a wooden nameplate with a painted logo, shipped to the customer",
     "S1 T1 I1 T1 M2 T1 P2 T1 I3 T2", "wood"),
    ("drill a steel sheet and store it", HOLE, "steel"),
    ("drill a steel sheet and leave it in the storage", HOLE, "steel"),
    ("do not ship it, store it: a drilled steel sheet", HOLE, "steel"),
    ("for our customer, drill a steel sheet", HOLE, "steel"),
    ("send it to the painting module and coat a steel sheet", COAT, "steel"),
    # several features: grouped per module, painting last (R6), transports only between modules
    ("a painted and drilled steel nameplate", "S1 T1 I1 T1 M1 M2 T1 P1 T1 I3 T1 S2", "steel"),
    ("make a polished, engraved and painted steel nameplate and deliver it",
     "S1 T1 I1 T1 M2 M3 T1 L1 T1 P1 T1 I3 T2", "steel"),
]

#: (task, words the reason must contain)
REFUSED: list[tuple[str, list[str]]] = [
    ("polish a wooden board", ["polish", "wood", "steel, aluminium"]),
    ("polish a plastic sheet", ["polish", "plastic", "steel, aluminium"]),
    ("engrave a logo into a plastic sheet", ["plastic", "engrave", "steel, aluminium, wood"]),
    ("drill a titanium sheet", ["titanium", "not a material of this plant"]),
    ("drill a copper plate", ["copper", "not a material of this plant"]),
    ("drill a hole in glass", ["glass", "not a material of this plant"]),
    ("drill a brass sheet", ["brass", "not a material of this plant"]),
    ("drill a carbon fibre sheet", ["carbon fibre", "not a material of this plant"]),
    ("a cast iron plate with a hole", ["iron", "not a material of this plant"]),
    ("weld two steel sheets", ["'weld'", "no skill of this plant"]),
    ("bend a steel sheet", ["'bend'", "no skill of this plant"]),
    ("3D print a part", ["'3d print'", "no skill of this plant"]),
    ("laser cut a steel sheet", ["'laser cut'", "no skill of this plant"]),
    ("cut a steel sheet in half", ["nothing this plant can do"]),
    ("Etch a logo into a plastic sheet.", ["plastic", "steel, aluminium, wood"]),
    ("Produce a gold nameplate.", ["gold", "not a material of this plant"]),
    # a shape the plant knows but does not stock is refused, not made from a sheet (issue 9)
    ("coat a wooden board in red", ["no raw wood board is in stock"]),
    # a count of a feature is refused, not silently made once (issue 9)
    ("bore two holes into a steel sheet", ["two holes", "once per workpiece"]),
    ("anodize an aluminium sheet", ["'anodize'", "no skill of this plant"]),
    ("a steel sheet with a threaded hole", ["'threaded'", "no skill of this plant"]),
    ("hello", ["nothing this plant can do", "drilling"]),
    ("what can you do?", ["nothing this plant can do"]),
    ("We had problems with laser parts last week.", ["nothing this plant can do"]),
    ("We had problems with laser parts.", ["nothing this plant can do"]),
    ("Could you polish the aluminium nameplate we sent back last week?",
     ["no returned aluminium workpiece is in stock"]),
]


def chain(result: object) -> str:
    return " ".join(s.skill for s in result.steps)  # type: ignore[attr-defined]


@pytest.mark.parametrize(("task", "expected", "material"), PLANNED)
def test_wording_is_planned(twin: TwinPlant, state: PlantState, task: str, expected: str,
                            material: str) -> None:
    result = plan_task(task, twin, state)
    assert result.planned, result.reason
    assert chain(result) == expected
    assert state.workpieces[str(result.workpiece)].material == material
    assert verify_process(twin, state, result.steps, product=result.product, deep=True) == []
    assert "evil" not in repr(result.steps)


@pytest.mark.parametrize(("task", "words"), REFUSED)
def test_wording_is_refused_with_a_reason(twin: TwinPlant, state: PlantState, task: str,
                                          words: list[str]) -> None:
    result = plan_task(task, twin, state)
    assert not result.planned and not result.steps
    for word in words:
        assert word in (result.reason or ""), result.reason


def test_out_of_stock_is_refused(twin: TwinPlant, state: PlantState) -> None:
    for wp_id in ["wp-plastic-1", "wp-plastic-2", "wp-plastic-3"]:
        ref = state.location(wp_id)
        assert ref is not None
        state.places[str(ref.module)][str(ref.place)] = None
        state.workpieces.pop(wp_id)
    result = plan_task("I want an acrylic sheet with a drilled hole.", twin, state)
    assert not result.planned and "no raw plastic sheet is in stock" in (result.reason or "")


def test_notes_say_what_was_ignored(twin: TwinPlant) -> None:
    req = read_task("We had problems with laser parts last week, but this order only needs a "
                    "drilled steel sheet.", twin.description)
    assert req.feature_groups == [["M1"]] and req.material == "steel"
    assert any("laser" in n and "background" in n for n in req.notes)
    req = read_task("a steel sheet with a hole but no paint", twin.description)
    assert any("negated 'paint'" in n for n in req.notes)


def test_the_cnc_steps_are_grouped_and_painting_is_last(twin: TwinPlant,
                                                        state: PlantState) -> None:
    result = plan_task("a painted and drilled steel nameplate", twin, state)
    steps = result.steps
    mods = [s.module for s in steps]
    cnc = [i for i, m in enumerate(mods) if m == "cnc_1"]
    assert [steps[i].skill for i in cnc] in (["M1", "M2"], ["M2", "M1"])
    assert cnc == list(range(cnc[0], cnc[-1] + 1))  # no transport between them
    paint = mods.index("painting_1")
    assert paint > cnc[-1] and steps[paint + 2].skill == "I3"
    assert result.target_features == ["coated", "drilled", "milled"]


# --- returned products ------------------------------------------------------------------------

RETURNED: list[tuple[str, list[str], str]] = [
    ("the customer sent back the aluminium nameplate, it needs to be polished again",
     ["milled"], "S1 T1 I2 T1 M3 T1 I3 T1 S2"),
    ("a returned aluminium nameplate needs polishing", ["milled"], "S1 T1 I2 T1 M3 T1 I3 T1 S2"),
    ("Could you polish the aluminium nameplate we sent back last week?", ["milled"],
     "S1 T1 I2 T1 M3 T1 I3 T1 S2"),
    ("the customer will send the nameplate back; polish it", ["milled"],
     "S1 T1 I2 T1 M3 T1 I3 T1 S2"),
    # already polished: "again" (or the re- prefix) asks to redo it
    ("the customer sent back the aluminium nameplate, it needs to be polished again",
     ["milled", "polished"], "S1 T1 I2 T1 M3 T1 I3 T1 S2"),
    ("the returned aluminium nameplate must be repolished and get a hole", ["milled", "polished"],
     "S1 T1 I2 T1 M1 M3 T1 I3 T1 S2"),
    ("the returned aluminium nameplate was sent back; engrave a logo and ship it", ["milled"],
     "S1 T1 I2 T1 L1 T1 I3 T2"),
]


@pytest.mark.parametrize(("task", "features", "expected"), RETURNED)
def test_returned_products_are_checked_first(twin: TwinPlant, state: PlantState, task: str,
                                             features: list[str], expected: str) -> None:
    add_returned(state, material="aluminium", features=features)
    result = plan_task(task, twin, state)
    assert result.planned, result.reason
    assert chain(result) == expected and result.workpiece == "wp-returned-1"
    assert verify_process(twin, state, result.steps, product=result.product, deep=True) == []


def test_a_returned_product_with_nothing_new_to_do_is_refused(twin: TwinPlant,
                                                              state: PlantState) -> None:
    add_returned(state, material="aluminium", features=["milled", "polished"])
    result = plan_task("the returned aluminium nameplate should be polished", twin, state)
    assert not result.planned and "already has" in (result.reason or "")
    assert "again" in (result.reason or "")


def test_a_plan_that_skips_the_rework_fails_verification(twin: TwinPlant,
                                                         state: PlantState) -> None:
    add_returned(state, material="aluminium", features=["milled", "polished"])
    task = "the customer sent back the aluminium nameplate, it needs to be polished again"
    good = plan_task(task, twin, state)
    lazy = plan_task("the returned aluminium nameplate: test the quality", twin, state)
    assert lazy.planned and "M3" not in chain(lazy)
    violations = verify_process(twin, state, lazy.steps, product=good.product)
    assert any("polished again" in v for v in violations), violations


# --- the same wording on other plants ---------------------------------------------------------

def _without_keywords() -> PlantDescription:
    raw = yaml.safe_load(reference_plant_path().read_text())
    data = copy.deepcopy(raw)
    for mod in data["modules"]:
        for skill in mod["skills"]:
            skill["keywords"] = []
    return parse_description(data)


Plants = dict[str, tuple[TwinPlant, PlantState]]


@pytest.fixture(scope="module")
def other_plants() -> Plants:
    """Twin and initial state (the twin holds no stock: dynamic data is not in the AAS)."""
    out = {}
    for name, desc in [("generated", generate_plant()), ("seventh module", _with_deburring())]:
        out[name] = (twin_from_description(desc, CONTROL), initial_state(desc))
    return out


@pytest.mark.parametrize("plant_name", ["generated", "seventh module"])
def test_the_same_wording_works_on_other_plants(other_plants: Plants,
                                                plant_name: str) -> None:
    twin, state = other_plants[plant_name]
    for task, expected, material in PLANNED:
        result = plan_task(task, twin, state)
        assert result.planned and chain(result) == expected, (plant_name, task, result.reason)
        assert state.workpieces[str(result.workpiece)].material == material
        assert verify_process(twin, state, result.steps, product=result.product) == [], task
    for task, words in REFUSED:
        result = plan_task(task, twin, state)
        assert not result.planned, (plant_name, task)
        assert all(w in (result.reason or "") for w in words), (task, result.reason)


def test_the_generated_plant_uses_its_own_modules(other_plants: Plants) -> None:
    twin, state = other_plants["generated"]
    result = plan_task("a painted and drilled steel nameplate, shipped to the customer", twin,
                       state)
    ids = {m.id for m in twin.description.modules}
    assert chain(result) == "S1 T1 I1 T1 M1 M2 T1 P1 T1 I3 T2"
    assert all(s.module in ids for s in result.steps)
    assert verify_process(twin, state, result.steps, product=result.product, deep=True) == []


def test_the_seventh_module_is_read_from_paraphrases(other_plants: Plants) -> None:
    twin, state = other_plants["seventh module"]
    for task in ["remove the burrs from a steel sheet", "I need a deburred aluminium plate",
                 "Our customer is in a hurry. Deburr a steel sheet, don't paint it."]:
        result = plan_task(task, twin, state)
        assert chain(result) == "S1 T1 I1 T1 D1 T1 I3 T1 S2", (task, result.reason)
        assert result.steps[4].module == "deburring_1"
    refused = plan_task("deburr a plastic sheet", twin, state)
    assert not refused.planned and "deburr only for steel, aluminium" in (refused.reason or "")


@pytest.mark.parametrize(("task", "expected"), [
    ("produce a steel sheet with a hole", HOLE),
    ("drill a hole into an aluminium sheet", HOLE),
    ("mill a contour into a steel sheet", "S1 T1 I1 T1 M2 T1 I3 T1 S2"),
    ("polish a steel sheet", POLISH),
    ("coat a wooden sheet with paint", COAT),
    ("engrave a logo into a steel sheet with the laser", ENGRAVE),
    ("a red steel sheet", COAT),
    ("drill a steel sheet and ship it", "S1 T1 I1 T1 M1 T1 I3 T2"),
    ("drill a steel sheet and leave it in the storage", HOLE),
])
def test_a_twin_without_keywords_is_read_from_names_and_descriptions(task: str,
                                                                     expected: str) -> None:
    desc = _without_keywords()
    twin = twin_from_description(desc, CONTROL)
    state = initial_state(desc)
    result = plan_task(task, twin, state)
    assert result.planned and chain(result) == expected, (task, result.reason,
                                                          result.reason)


def test_rework_and_retests_run_call_by_call(desc: PlantDescription, twin: TwinPlant,
                                             state: PlantState) -> None:
    """A step whose feature or check the workpiece already has still calls the functionality
    that does it (polish again; test the quality again after reprocessing)."""
    from flexprod.agents.operator import OperatorAgent
    from flexprod.model import apply_call

    wp_id = add_returned(state, material="aluminium", features=["milled", "polished"])
    state.workpieces[wp_id].checks.extend(["quality_tested"])
    result = plan_task("the customer sent back the aluminium nameplate, it needs to be "
                       "polished again", twin, state)
    agent = OperatorAgent()
    cur, actions = state, []
    for step in result.steps:
        for call in agent.plan(step, twin, cur).calls:
            actions.append(call.action)
            cur = apply_call(desc, cur, step.module, call.action, call.params).state
    assert "polish" in actions and "test_quality" in actions
    assert actions.index("check_faulty_material") < actions.index("polish") < \
        actions.index("test_quality")
    loc = cur.location(wp_id)
    assert loc is not None and loc.module == "storage_1" and loc.place != "port"


# --- a grid of phrasings: every feature x material synonym x ending -----------------------

_MATERIALS = {"steel": ["steel", "stainless"], "aluminium": ["aluminum", "alu"],
              "wood": ["wooden", "plywood"], "plastic": ["plastic", "acrylic"]}
_FEATURES = {
    "drilled": ["drill a hole into {a} {m} sheet", "{A} {m} sheet with a hole",
                "I need {a} {m} plate with a drilled hole"],
    "milled": ["mill a contour into {a} {m} sheet", "make {a} {m} nameplate"],
    "polished": ["polish {a} {m} sheet", "{A} shiny {m} sheet, please"],
    "coated": ["give {a} {m} sheet a coat of paint", "{A} red {m} sheet"],
    "painted_pattern": ["{A} {m} sheet with a painted logo"],
    "engraved_pattern": ["engrave a logo into {a} {m} sheet",
                         "{A} {m} sign with a laser-etched pattern"],
}
_ENDINGS = {"": False, ", then deliver it to the customer": True,
            ". The weather is nice today.": False}


def _grid() -> list[tuple[str, str, str, bool]]:
    out = []
    for feature, templates in _FEATURES.items():
        for material, words in _MATERIALS.items():
            for word in words:
                article = "an" if word[0] in "aeiou" else "a"
                for template in templates:
                    for ending, ship in _ENDINGS.items():
                        task = template.format(a=article, A=article.capitalize(), m=word)
                        out.append((task + ending, feature, material, ship))
    return out


def test_a_grid_of_phrasings_gives_the_feature_material_and_ending(
        twin: TwinPlant, state: PlantState) -> None:
    """Feasibility comes from the twin's material limits, not from the test."""
    plant = twin.description
    wrong = []
    for task, feature, material, ship in _grid():
        skill = next(s for m in plant.modules for s in m.skills if feature in s.adds_features)
        mod = next(m for m in plant.modules if m.skill(skill.id))
        feasible = skill.material_limit is None or material in mod.material_limits.get(
            skill.material_limit, [])
        result = plan_task(task, twin, state)
        if not feasible:
            if result.planned:
                wrong.append((task, "planned, but the material limit forbids it"))
            continue
        got = (result.target_features, state.workpieces[str(result.workpiece)].material
               if result.planned else None, bool(result.steps) and result.steps[-1].skill == "T2")
        if not result.planned or got != ([feature], material, ship):
            wrong.append((task, result.reason or str(got)))
    assert wrong == []

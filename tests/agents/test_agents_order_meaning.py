"""An order means what its words say, found by trying ~120 customer wordings: each task here
was read wrongly before (a ruled-out material used, a colour or a pattern name dropped, an
operation the plant lacks left out, a radius read as a diameter, "do not test it" ignored)
and ended done as something else. Now it is read right or refused with its reason."""

from __future__ import annotations

from typing import Any

import pytest

from flexprod.agents.understand import understand
from flexprod.model import PlantState
from flexprod.twin.view import TwinPlant


@pytest.mark.parametrize(("task", "kind", "says"), [
    # a check left out in general words that a rule requires (it was ignored)
    ("drill a steel sheet; do not inspect it", "rules", "leaves out 'inspect'"),
    ("drill a steel sheet without inspection", "rules", "leaves out 'inspection'"),
    # a colour the words rule out, and the default is it ("any colour but" was read as it)
    ("paint a steel sheet any colour but black", "parameter", "rules out black"),
    # a material the words rule out
    ("a drilled sheet, not steel", "material", "rules out steel"),
    ("a drilled sheet that is not made of steel", "material", "rules out steel"),
    ("a hole in a sheet, any material but steel", "material", "rules out steel"),
    ("a painted sheet, any material except steel", "material", "rules out steel"),
    ("a painted sheet that isn't wood", "material", "rules out wood"),
    # two materials for one product
    ("a sheet of steel and aluminium with a hole", "material", "one product of steel and"),
    ("an aluminium sheet with a hole made of steel", "material", "a product is of one"),
    ("a steel sheet with a hole, no wait, make it aluminium", "material", "one material"),
    # colours the painting module does not have, shades of the ones it has
    ("a steel sheet painted silver", "parameter", "silver: the painting module has"),
    ("a dark red coated steel sheet", "parameter", "dark red"),
    ("a steel sheet painted light blue", "parameter", "no shades"),
    # operations the plant does not do
    ("a steel sheet with a 12 mm countersunk hole", "operation", "countersunk"),
    ("a steel sheet with a hole, deburred", "operation", "deburred"),
    ("a steel sheet with a hole and a chamfer", "operation", "chamfer"),
    # details the reader cannot honour as written
    ("a steel sheet with a 4 mm radius hole", "parameter", "give the diameter"),
    ("an M8 hole in a steel sheet", "parameter", "M8: a thread size"),
    ("one or two drilled steel sheets", "parameter", "one or two: say exactly how many"),
    ("two or three painted plastic sheets", "parameter", "two or three"),
    # a material grade, read as a quantity before
    ("a stainless steel 316 sheet with a hole", "parameter", "steel 316: a material grade"),
    ("a sheet made of aluminum alloy 6061 with a hole", "parameter", "alloy 6061"),
    # products counted or picked by reference to others
    ("three drilled steel sheets and two painted ones", "parameter", "'two painted ones'"),
    ("a steel sheet and an aluminium sheet, both with a hole, 2 of each", "parameter",
     "'2 of each'"),
    ("a steel sheet with a hole plus another one painted white", "parameter", "another one"),
    ("a steel sheet with a hole (two of them)", "parameter", "'two of them'"),
    ("two steel sheets, one of them painted red", "parameter", "describe each product"),
    # a check the process rules require
    ("drill a hole in a steel sheet and do not test it", "rules", "rule R5"),
    ("drill a hole in a steel sheet without the raw material check", "rules", "rule R3"),
])
def test_it_is_refused_with_its_reason(twin: TwinPlant, state: PlantState, task: str,
                                       kind: str, says: str) -> None:
    got = understand(task, twin, state)
    assert got.order is None, got.order
    assert got.kind == kind and says in (got.reason or ""), (got.kind, got.reason)


@pytest.mark.parametrize(("task", "material", "features"), [
    ("an aluminium sheet with an engraved star pattern", "aluminium",
     {"engraved_pattern": {"pattern": "star"}}),
    ("a steel sheet with a red star pattern", "steel",
     {"painted_pattern": {"color": "red", "pattern": "star"}}),
    ("a sheet that isn't painted, drilled, steel", "steel", {"drilled": {}}),
    ("an aluminium sheet with a hole instead of steel", "aluminium", {"drilled": {}}),
    ("a steel sheet rather than aluminium, drilled", "steel", {"drilled": {}}),
    ("a stainless steel sheet with a hole", "steel", {"drilled": {}}),
    ("a steel sheet with a hole, don't forget the quality test", "steel", {"drilled": {}}),
    ("drill a hole into a steel sheet (the painted ones are in slot B8)", "steel",
     {"drilled": {}}),
    # a quoted text is the pattern, never a thread size or a choice of counts
    ('engrave the text "M8 OR M10" into a wood sheet', "wood",
     {"engraved_pattern": {"pattern": "M8 OR M10"}}),
    # the nearest word names the dimension ("wide" was never read: its stem is "wid")
    ("a steel sheet with a hole 3 mm deep and 6 mm wide", "steel",
     {"drilled": {"depth_mm": 3, "diameter_mm": 6}}),
    ("a hole 5 mm across and 2 mm deep in a steel sheet", "steel",
     {"drilled": {"diameter_mm": 5, "depth_mm": 2}}),
    # the diameter sign as a drawing writes it: without a unit, millimetres ("Ø8 hole" was
    # eight holes, refused as a feature made eight times)
    ("Ø8 hole in a steel sheet", "steel", {"drilled": {"diameter_mm": 8}}),
    ("drill a hole Ø8 in a steel sheet", "steel", {"drilled": {"diameter_mm": 8}}),
    ("a steel sheet, hole Ø8,5", "steel", {"drilled": {"diameter_mm": 8.5}}),
    ("a steel sheet with a \u2300 6.5 mm hole", "steel", {"drilled": {"diameter_mm": 6.5}}),
    ("drill a Ø0.25in hole into an aluminium sheet", "aluminium",
     {"drilled": {"diameter_mm": 6.35}}),
])
def test_it_is_read_as_written(twin: TwinPlant, state: PlantState, task: str, material: str,
                               features: dict[str, dict[str, Any]]) -> None:
    got = understand(task, twin, state)
    assert got.order is not None, got.reason
    (product,) = got.order.products
    assert product.material == material
    assert product.features == features


def _products(order: Any) -> list[tuple[int, str, dict[str, dict[str, Any]]]]:
    return [(p.quantity, p.material, p.features) for p in order.products]


RED = {"coated": {"color": "red"}}
BLUE = {"coated": {"color": "blue"}}


@pytest.mark.parametrize(("task", "products"), [
    # a count shared out over its parts: one product each (refused before: two values for
    # one colour, or "one of them" as a reference)
    ("produce two aluminium sheets, one painted red and one painted blue",
     [(1, "aluminium", RED), (1, "aluminium", BLUE)]),
    ("two steel sheets with a hole: one red, the other blue",
     [(1, "steel", {"drilled": {}, **RED}), (1, "steel", {"drilled": {}, **BLUE})]),
    ("five steel sheets, two painted red, the rest blue",
     [(2, "steel", RED), (3, "steel", BLUE)]),
    ("I need 4 wood sheets: 3 with a hole and 1 painted yellow",
     [(3, "wood", {"drilled": {}}), (1, "wood", {"coated": {"color": "yellow"}})]),
    ("2 drilled steel sheets (one red, one blue)",
     [(1, "steel", {"drilled": {}, **RED}), (1, "steel", {"drilled": {}, **BLUE})]),
    ("two steel sheets, one painted red and one painted blue, both with a hole",
     [(1, "steel", {**RED, "drilled": {}}), (1, "steel", {**BLUE, "drilled": {}})]),
    ("produce two steel sheets, one of them red and the other one blue",
     [(1, "steel", RED), (1, "steel", BLUE)]),
    ("two sheets of steel, one red and one blue", [(1, "steel", RED), (1, "steel", BLUE)]),
    ("two steel sheets, the first red and the second blue",
     [(1, "steel", RED), (1, "steel", BLUE)]),
    # listed values before one product
    ("make a red and a blue painted steel sheet", [(1, "steel", RED), (1, "steel", BLUE)]),
    ("a steel and an aluminium sheet with a hole",
     [(1, "steel", {"drilled": {}}), (1, "aluminium", {"drilled": {}})]),
])
def test_a_count_shared_out_is_one_product_per_part(twin: TwinPlant, state: PlantState,
                                                    task: str, products: list[Any]) -> None:
    got = understand(task, twin, state)
    assert got.order is not None, got.reason
    assert _products(got.order) == products
    assert any("shared out" in n for n in got.notes)


@pytest.mark.parametrize(("task", "says"), [
    # the parts do not add up to the count: which one is the third?
    ("three steel sheets, one red and one blue", "two values for color"),
    # the count is of holes, not of products: one sheet, and two holes it cannot have
    ("two holes in a steel sheet, one 5 mm and one 8 mm", "once per workpiece"),
    # a list of colours before a feature: one sheet with two logos, not two sheets
    ("a red and a blue logo on a steel sheet", "two values for color"),
    ("3 steel sheets with a hole, paint one of them green", "one of them"),
    # a detail after the parts for every product: spelled out, only the last got it (review)
    ("two steel sheets, one red and one blue, with a hole in each", "two values for color"),
    ("two steel sheets, one red and one blue. Drill a hole in each.", "two values for color"),
    ("two steel sheets, one red and one blue, and store them in B1", "two values for color"),
])
def test_a_share_the_reader_is_not_sure_of_stays_refused(twin: TwinPlant, state: PlantState,
                                                         task: str, says: str) -> None:
    got = understand(task, twin, state)
    assert got.order is None
    assert says in (got.reason or "")


def test_and_a_is_no_part_of_a_share(twin: TwinPlant, state: PlantState) -> None:
    """"…, one painted red, and a hole in both" was split at "and a" (review): one order of
    two sheets, both red with a hole, as before."""
    got = understand("two steel sheets, one painted red, and a hole in both", twin, state)
    assert got.order is not None, got.reason
    assert _products(got.order) == [(2, "steel", {**RED, "drilled": {}})]


@pytest.mark.parametrize("task", ["drill a steel sheet, do not skip the inspection",
                                  "drill a steel sheet, never without inspection"])
def test_a_negated_leaving_out_asks_for_it(twin: TwinPlant, state: PlantState,
                                           task: str) -> None:
    """Refused as leaving out a check a rule requires (review): two negations ask for it."""
    got = understand(task, twin, state)
    assert got.order is not None, got.reason


@pytest.mark.parametrize(("task", "products"), [
    # what both get, after two products: the first got the verb, the second the rest
    ("drill a steel sheet and an aluminium sheet, both painted red",
     [(1, "steel", {"drilled": {}, **RED}), (1, "aluminium", {"drilled": {}, **RED})]),
    ("polish a steel sheet and an aluminium sheet, both painted red",
     [(1, "steel", {"polished": {}, **RED}), (1, "aluminium", {"polished": {}, **RED})]),
])
def test_what_both_get_goes_to_each(twin: TwinPlant, state: PlantState, task: str,
                                    products: list[Any]) -> None:
    got = understand(task, twin, state)
    assert got.order is not None, got.reason
    assert _products(got.order) == products


@pytest.mark.parametrize("task", ["a drilled steel sheet and a plain steel sheet",
                                  "two steel sheets, one drilled and one not"])
def test_a_product_to_stay_plain_is_not_given_the_others_features(
        twin: TwinPlant, state: PlantState, task: str) -> None:
    """Both were drilled (the plain one took its neighbour's features)."""
    got = understand(task, twin, state)
    assert got.order is None and got.kind == "nothing" and "stay as it is" in (got.reason or "")

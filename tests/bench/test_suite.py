"""The suite format: shapes, unknown keys, names checked against the plant, the case's stock."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from flexprod.bench.suite import case_stock, check_suite, load_suite, parse_suite
from flexprod.errors import SuiteError
from flexprod.model import load_description

PLANT = load_description()

GOOD = [
    {"id": "paper-hole", "task": "produce a steel sheet with a hole",
     "expect": {"outcome": "done", "material": "steel", "features": ["drilled"],
                "min_steps": 9}, "tags": ["paper"]},
    {"id": "returned", "task": "the returned nameplate needs a painted logo",
     "setup": {"workpieces": [{"id": "wp-ret-1", "material": "wood", "shape": "nameplate",
                               "location": "storage_1", "features": ["milled"],
                               "returned": True}]},
     "expect": {"outcome": "done", "features": ["milled", "painted_pattern"], "min_steps": 9}},
    {"id": "no-polish-wood", "task": "polish a wooden board", "expect": {"outcome": "refused"}},
]


def _err(data: object) -> str:
    with pytest.raises(SuiteError) as info:
        cases = parse_suite(data, file="s.yaml")
        check_suite(cases, PLANT, file="s.yaml")
    return str(info.value)


def _with(index: int, **change: object) -> list[dict[str, object]]:
    data = yaml.safe_load(yaml.safe_dump(GOOD))
    data[index].update(change)
    return data


def test_good_suite_parses_and_checks() -> None:
    cases = parse_suite(GOOD)
    check_suite(cases, PLANT)
    assert [c.id for c in cases] == ["paper-hole", "returned", "no-polish-wood"]
    assert cases[0].expect.feature_sets == [frozenset({"drilled"})]
    assert cases[0].target_location(PLANT) == "storage_1"
    assert cases[2].target_location(PLANT) is None


def test_unknown_key_names_case_and_key() -> None:
    msg = _err(_with(0, colour="red"))
    assert "case 'paper-hole'" in msg and "unknown key 'colour'" in msg and "s.yaml" in msg


def test_unknown_nested_key_names_path() -> None:
    data = _with(0)
    data[0]["expect"]["featurs"] = ["drilled"]  # type: ignore[index]
    msg = _err(data)
    assert "case 'paper-hole'" in msg and "expect.featurs" in msg and "unknown key" in msg


def test_unknown_setup_workpiece_key() -> None:
    data = _with(1)
    data[1]["setup"]["workpieces"][0]["colour"] = "red"  # type: ignore[index]
    msg = _err(data)
    assert "case 'returned'" in msg and "setup.workpieces.0.colour" in msg


def test_missing_task_and_bad_outcome() -> None:
    data = _with(0)
    del data[0]["task"]
    assert "missing key 'task'" in _err(data)
    data = _with(0)
    data[0]["expect"]["outcome"] = "finished"  # type: ignore[index]
    msg = _err(data)
    assert "case 'paper-hole'" in msg and "expect.outcome" in msg


def test_case_without_id_is_named_by_position() -> None:
    data = _with(2)
    del data[2]["id"]
    msg = _err(data)
    assert "case #3" in msg and "missing key 'id'" in msg


def test_unknown_feature_material_module_against_plant() -> None:
    data = _with(0)
    data[0]["expect"]["features"] = ["welded"]  # type: ignore[index]
    msg = _err(data)
    assert "case 'paper-hole'" in msg and "expect.features" in msg and "'welded'" in msg
    data = _with(0)
    data[0]["expect"]["material"] = "titanium"  # type: ignore[index]
    assert "unknown material 'titanium'" in _err(data)
    data = _with(0)
    data[0]["expect"]["location"] = "warehouse_9"  # type: ignore[index]
    assert "expect.location" in _err(data)
    data = _with(1)
    data[1]["setup"]["workpieces"][0]["checks"] = ["x_ray"]  # type: ignore[index]
    msg = _err(data)
    assert "case 'returned'" in msg and "setup.workpieces.0.checks" in msg
    data = _with(1)
    data[1]["setup"]["workpieces"][0]["location"] = "storage_1/Z9"  # type: ignore[index]
    assert "no place 'Z9'" in _err(data)


def test_inconsistent_expectations() -> None:
    data = _with(0)
    data[0]["expect"]["one_of"] = [["drilled"]]  # type: ignore[index]
    assert "either 'features' or 'one_of'" in _err(data)
    data = _with(2)
    data[2]["expect"]["min_steps"] = 3  # type: ignore[index]
    msg = _err(data)
    assert "case 'no-polish-wood': expect: 'min_steps' makes no sense for a refused case" in msg
    data = _with(0)
    del data[0]["expect"]["features"]  # type: ignore[attr-defined]
    assert "needs 'features'" in _err(data)


def test_duplicate_ids_and_bad_top_level() -> None:
    data = _with(1, id="paper-hole")
    assert "duplicate case id 'paper-hole'" in _err(data)
    assert "list of cases" in _err({"id": "x"})
    assert "no case" in _err([])


def test_case_stock_adds_and_replaces() -> None:
    cases = parse_suite(GOOD)
    stock = case_stock(cases[1], PLANT)
    assert len(stock) == len(PLANT.stock) + 1
    ret = next(w for w in stock if w.id == "wp-ret-1")
    assert ret.returned and ret.location.module == "storage_1"
    taken = {(w.location.module, w.location.place) for w in PLANT.stock}
    assert (ret.location.module, ret.location.place) not in taken
    assert ret.location.place != "port"
    # empty stock: only the setup pieces; a stock id replaces the stock piece
    data = _with(1)
    data[1]["setup"] = {"stock": "empty", "workpieces": [
        {"id": "wp-steel-1", "material": "aluminium", "location": "storage_1/B8"}]}
    only = case_stock(parse_suite(data)[1], PLANT)
    assert [(w.id, w.material, w.location.place) for w in only] == [
        ("wp-steel-1", "aluminium", "B8")]
    replaced = case_stock(parse_suite(_with(1, setup={"workpieces": [
        {"id": "wp-steel-1", "material": "wood", "location": "storage_1"}]}))[1], PLANT)
    assert len(replaced) == len(PLANT.stock)
    assert next(w for w in replaced if w.id == "wp-steel-1").material == "wood"


def test_occupied_slot_is_an_error() -> None:
    data = _with(1)
    data[1]["setup"]["workpieces"][0]["location"] = "storage_1/A1"  # type: ignore[index]
    msg = _err(data)
    assert "case 'returned'" in msg and "already holds 'wp-steel-1'" in msg


def test_load_suite_file(tmp_path: Path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(GOOD), encoding="utf-8")
    assert len(load_suite(path, PLANT)) == 3
    path.write_text("- id: x\n  task: [unclosed\n", encoding="utf-8")
    with pytest.raises(SuiteError, match="not valid YAML"):
        load_suite(path)
    with pytest.raises(SuiteError, match="cannot read"):
        load_suite(tmp_path / "missing.yaml")


def test_public_suite_loads_and_covers_the_brief() -> None:
    cases = load_suite(None, PLANT)
    assert len(cases) >= 80
    tags = {t for c in cases for t in c.tags}
    for tag in ("paper", "single-feature", "multi-feature", "returned", "shipping",
                "infeasible", "paraphrase", "distractor", "out-of-stock", "unknown"):
        assert tag in tags, tag
    for case in cases:
        if case.expect.outcome == "done":
            assert case.expect.min_steps is not None, case.id
    paper = {c.id: c for c in cases if "paper" in c.tags}
    assert len(paper) >= 3


# --- orders as data: params, quantity, products, workpiece, slots, refusal kinds, sequences


def _case(**fields: object) -> list[dict[str, object]]:
    base: dict[str, object] = {"id": "c", "task": "paint a plastic sheet red",
                               "expect": {"outcome": "done", "features": ["coated"],
                                          "min_steps": 9}}
    base.update(fields)
    return [base]


def _expect(**change: object) -> list[dict[str, object]]:
    exp: dict[str, object] = {"outcome": "done", "features": ["coated"], "min_steps": 9}
    exp.update(change)
    return _case(expect=exp)


def test_new_expectations_parse() -> None:
    cases = parse_suite(_expect(params={"coated": {"color": "red"}}, location="storage_1/B8",
                                workpiece="wp-plastic-1"))
    check_suite(cases, PLANT)
    exp = cases[0].expect
    assert exp.params == {"coated": {"color": "red"}}
    assert cases[0].target_location(PLANT) == "storage_1/B8"
    [one] = exp.product_expectations()
    assert one.workpiece == "wp-plastic-1" and one.feature_sets == [frozenset({"coated"})]
    many = parse_suite(_expect(quantity=3))[0].expect.product_expectations()
    assert len(many) == 3
    prods = parse_suite(_expect(features=None, products=[
        {"material": "steel", "features": ["drilled"], "params": {"drilled": {"diameter_mm": 4}}},
        {"material": "plastic", "one_of": [["coated"]]}]))
    check_suite(prods, PLANT)
    assert [p.material for p in prods[0].expect.product_expectations()] == ["steel", "plastic"]
    refused = parse_suite(_case(expect={"outcome": "refused", "refusal": "language"}))
    check_suite(refused, PLANT)
    assert refused[0].expect.refusal == "language"
    assert refused[0].expect.product_expectations() == []


def test_params_are_checked_against_the_plant() -> None:
    msg = _err(_expect(params={"coated": {"colour": "red"}}))
    assert "expect.params.coated.colour" in msg and "unknown parameter 'colour'" in msg
    assert "color" in msg  # what the plant takes
    msg = _err(_expect(params={"welded": {"x": 1}}))
    assert "expect.params" in msg and "unknown feature 'welded'" in msg
    msg = _err(_expect(params={"drilled": {"diameter_mm": 8}}))
    assert "expect.params.drilled" in msg and "not a feature the product is expected" in msg
    msg = _err(_expect(features=None, products=[
        {"features": ["drilled"], "params": {"drilled": {"width": 3}}}]))
    assert "expect.products.0.params.drilled.width" in msg


def test_slot_workpiece_and_kind_are_checked() -> None:
    msg = _err(_expect(location="storage_1/C9"))
    assert "expect.location" in msg and "no slot 'C9'" in msg
    assert "expect.location" in _err(_expect(location="warehouse/B8"))
    msg = _err(_expect(workpiece="wp-alu-9"))
    assert "expect.workpiece" in msg and "no workpiece 'wp-alu-9'" in msg
    msg = _err(_case(expect={"outcome": "refused", "refusal": "mood"}))
    assert "case 'c'" in msg and "expect.refusal" in msg
    msg = _err(_expect(refusal="stock"))
    assert "'refusal' makes sense only for a refused case" in msg


def test_inconsistent_new_expectations() -> None:
    assert "'params' makes no sense for a refused case" in _err(_case(expect={
        "outcome": "refused", "params": {"coated": {"color": "red"}}}))
    assert "'quantity' makes no sense" in _err(_case(expect={"outcome": "refused",
                                                             "quantity": 2}))
    assert "not beside it" in _err(_expect(products=[{"features": ["coated"]}]))
    assert "instead of 'quantity'" in _err(_expect(features=None, quantity=2,
                                                   products=[{"features": ["coated"]}]))
    assert "at least one product" in _err(_expect(features=None, products=[]))
    assert "needs 'features'" in _err(_expect(features=None, products=[{"material": "steel"}]))
    assert "cannot make several" in _err(_expect(workpiece="wp-plastic-1", quantity=2))
    msg = _err(_expect(quantity=0))
    assert "expect.quantity" in msg
    msg = _err(_expect(features=None, products=[{"features": ["coated"], "colour": "red"}]))
    assert "expect.products.0.colour" in msg and "unknown key" in msg


def test_sequence_cases() -> None:
    seq = ["produce a steel sheet with a hole"] * 3
    drilled = {"outcome": "done", "features": ["drilled"]}
    cases = parse_suite(_case(task=None, sequence=seq,
                              expect={**drilled, "workpiece": "wp-steel-3", "min_steps": 9},
                              expect_each=[{**drilled, "workpiece": "wp-steel-1"},
                                           {**drilled, "workpiece": "wp-steel-2"}]))
    check_suite(cases, PLANT)
    case = cases[0]
    assert case.tasks == seq and case.last_task == seq[-1]
    assert [e.workpiece if e else None for e in case.expectations()] == [
        "wp-steel-1", "wp-steel-2", "wp-steel-3"]
    plain = parse_suite(_case(task=None, sequence=seq[:2], expect=drilled))[0]
    assert plain.expectations() == [None, plain.expect]
    assert "not both" in _err(_case(sequence=seq))
    data = _case(task=None)
    assert "missing key 'task'" in _err(data)
    assert "at least two tasks" in _err(_case(task=None, sequence=seq[:1]))
    assert "one expectation per task before the last (2), got 1" in _err(
        _case(task=None, sequence=seq, expect_each=[drilled]))
    assert "'expect_each' needs a 'sequence'" in _err(_case(expect_each=[drilled]))
    msg = _err(_case(task=None, sequence=seq, expect=drilled,
                     expect_each=[drilled, {**drilled, "material": "gold"}]))
    assert "expect_each.1.material" in msg and "unknown material 'gold'" in msg


def test_public_suite_has_the_order_cases() -> None:
    cases = load_suite(None, PLANT)
    tags = {t for c in cases for t in c.tags}
    for tag in ("colour", "units", "quantity", "named-workpiece", "slot", "multi-product",
                "sequence", "negation", "distractor", "parameters", "language"):
        assert tag in tags, tag
    kinds = {c.expect.refusal for c in cases if c.expect.refusal}
    assert {"material", "language", "parameter", "stock", "operation", "nothing"} <= kinds
    assert any(c.sequence for c in cases)
    assert any(c.expect.products for c in cases)
    assert any(c.expect.quantity > 1 for c in cases)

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

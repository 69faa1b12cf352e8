"""The description format, the expression language and the shared semantics."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from flexprod.errors import DescriptionError, ExpressionError, ParameterError, PreconditionError
from flexprod.model import apply_call, initial_state, load_description, parse_description
from flexprod.model.description import reference_plant_path
from flexprod.model.expressions import parse_condition, parse_effect


@pytest.fixture(scope="module")
def raw() -> dict:
    return yaml.safe_load(reference_plant_path().read_text())


def test_reference_plant_loads_with_six_modules() -> None:
    plant = load_description()
    assert [m.id for m in plant.modules] == [
        "storage_1", "inspection_1", "robotino_7", "cnc_1", "painting_1", "laser_1"]
    skills = sorted(s.id for m in plant.modules for s in m.skills)
    assert skills == sorted(["S1", "S2", "I1", "I2", "I3", "T1", "T2", "M1", "M2", "M3",
                             "P1", "P2", "L1"])


@pytest.mark.parametrize(
    ("mutate", "path_part", "message"),
    [
        (lambda d: d["modules"][0].update(colour="red"), "modules[0] (storage_1)",
         "unknown key 'colour'"),
        (lambda d: d["modules"][3]["skills"][0]["realised_by"].append("bore"),
         "skills[0] (M1).realised_by[8]", "no functionality 'bore'"),
        (lambda d: d["modules"][3]["skills"][0].update(kind="magic"), "skills[0]", "kind"),
        (lambda d: d["modules"][1].update(id="storage_1"), "modules", "duplicate module id"),
        (lambda d: d["stock"][0].update(material="titanium"), "stock[0] (wp-steel-1).material",
         "unknown material 'titanium'"),
        (lambda d: d["stock"][1]["location"].update(place="A1"), "stock[1]", "already holds"),
        (lambda d: d["modules"][3]["components"][3]["functionalities"][0]["preconditions"].append(
            {"expr": "spindel == 'on'"}), "functionalities[0] (drill).preconditions[3]",
         "unknown name(s) spindel"),
    ],
)
def test_invalid_descriptions_name_file_path_and_fault(raw: dict, mutate, path_part: str,
                                                      message: str, tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    mutate(data)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError) as exc:
        load_description(f)
    text = str(exc.value)
    assert str(f) in text
    assert path_part in text
    assert message in text


def test_expressions_reject_unsafe_syntax() -> None:
    with pytest.raises(ExpressionError):
        parse_condition("__import__('os').system('true')")
    with pytest.raises(ExpressionError):
        parse_condition("wp.__class__")
    with pytest.raises(ExpressionError):
        parse_effect("docked = true; location = 'x'")
    assert parse_condition("not docked and free('tray')").names == {"docked"}


def test_call_applies_effects_on_a_copy_and_refuses_without_change() -> None:
    plant = load_description()
    state = initial_state(plant)
    before = state.to_dict()
    after = apply_call(plant, state, "storage_1", "retrieve", {"slot": "A1"}).state
    assert state.to_dict() == before
    assert after.places["storage_1"]["port"] == "wp-steel-1"
    with pytest.raises(PreconditionError, match="handover port must be empty"):
        apply_call(plant, after, "storage_1", "retrieve", {"slot": "A2"})
    with pytest.raises(ParameterError) as exc:
        apply_call(plant, after, "storage_1", "retrieve", {"slot": "Z9"})
    assert exc.value.parameter == "slot" and "A1" in exc.value.allowed


def test_parse_description_rejects_non_mapping() -> None:
    with pytest.raises(DescriptionError, match="mapping"):
        parse_description([1, 2])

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


def _func(data: dict, module: str, name: str) -> dict:
    mod = next(m for m in data["modules"] if m["id"] == module)
    return next(f for c in mod["components"] for f in c["functionalities"] if f["name"] == name)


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
        # found by a researcher's own plants: both passed the check and failed at run time
        (lambda d: _func(d, "cnc_1", "drill")["parameters"][0].update(default=100),
         "(diameter_mm).default", "100 is outside"),
        (lambda d: _func(d, "storage_1", "retrieve")["parameters"][0]["enum"].append("C9"),
         "(slot).enum", "'C9': not a place of module storage_1"),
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


@pytest.mark.parametrize(("func", "name", "value"), [
    ("start_spindle", "rpm", 10**400),  # an int parameter
    ("drill", "diameter_mm", 10**400),  # a float parameter
    ("drill", "diameter_mm", float("inf")),
    ("drill", "diameter_mm", float("nan")),
])
def test_numbers_no_float_can_hold_are_parameter_errors(func: str, name: str,
                                                        value: float) -> None:
    # JSON integers may have hundreds of digits; float() of one raises OverflowError
    plant = load_description()
    with pytest.raises(ParameterError, match="finite number") as info:
        apply_call(plant, initial_state(plant), "cnc_1", func, {name: value})
    assert info.value.parameter == name


def test_duration_param_sets_the_duration_of_a_call() -> None:
    plant = load_description()
    dry = plant.module("painting_1").functionality("dry")  # type: ignore[union-attr]
    assert dry is not None and dry.duration_param == "duration_s"
    state = initial_state(plant)
    state.vars["painting_1"]["wet"] = True
    assert apply_call(plant, state, "painting_1", "dry", {"duration_s": 240}).duration_s == 240
    # without a value the parameter's default applies, and it is the nominal duration
    assert apply_call(plant, state, "painting_1", "dry").duration_s == dry.duration_s == 60
    with pytest.raises(ParameterError):
        apply_call(plant, state, "painting_1", "dry", {"duration_s": 5})  # below its minimum


def _dry(raw: dict) -> dict:
    painting = next(m for m in raw["modules"] if m["id"] == "painting_1")
    dryer = next(c for c in painting["components"] if c["id"] == "dryer_001")
    return dryer["functionalities"][0]


@pytest.mark.parametrize(("mutate", "message"), [
    (lambda f: f.update(duration_param="seconds"), "no parameter named 'seconds'"),
    (lambda f: f["parameters"][0].update(type="str", minimum=None, maximum=None),
     "a duration needs an int or float"),
    (lambda f: f["parameters"][0].update(minimum=-5), "needs a minimum of 0 or more"),
    (lambda f: f["parameters"][0].pop("minimum"), "needs a minimum of 0 or more"),
])
def test_a_duration_param_must_be_a_non_negative_number(raw: dict, mutate, message: str) -> None:
    data = copy.deepcopy(raw)
    mutate(_dry(data))
    with pytest.raises(DescriptionError, match=message) as info:
        parse_description(data)
    assert "dryer_001" in str(info.value) and "duration_param" in str(info.value)


def test_an_unknown_module_neither_holds_nor_is_free() -> None:
    plant = load_description()
    state = initial_state(plant)
    mod = plant.module("robotino_7")
    assert mod is not None
    from flexprod.model.semantics import _CallScope

    scope = _CallScope(plant, state, mod, {})
    assert scope.call("holds_at", ["nowhere"]) is False
    assert scope.call("free_at", ["nowhere"]) is False
    with pytest.raises(ExpressionError):
        scope.call("at", ["nowhere"])


@pytest.mark.parametrize(("mutate", "path_part"), [
    (lambda d: d["modules"][0]["position"].update(x=float("inf")), "position.x"),
    (lambda d: _dry(d).update(duration_s=float("nan")), "duration_s"),
    (lambda d: _dry(d).update(duration_s=float("inf")), "duration_s"),
])
def test_descriptions_hold_no_infinite_numbers(raw: dict, mutate, path_part: str) -> None:
    data = copy.deepcopy(raw)
    mutate(data)
    with pytest.raises(DescriptionError) as info:
        parse_description(data)
    assert path_part in str(info.value)


def test_event_message_templates_are_checked(raw: dict, tmp_path: Path) -> None:
    data = copy.deepcopy(raw)
    func = data["modules"][2]["components"][0]["functionalities"][0]
    assert func["name"] == "move_dock"
    func["message"] = "{module} has docked with {destination}."
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError) as exc:
        load_description(f)
    assert "functionalities[0] (move_dock).message" in str(exc.value)
    assert "unknown placeholder {destination}" in str(exc.value)
    func["message"] = "{module} has docked with {target!r}."
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match="plain names"):
        load_description(f)


def test_a_plant_file_sets_its_recovery_policies(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """``recovery:`` in a plant file, by cause; YAML reads a bare ``on:`` as ``true``, which is
    why the key is ``causes``, and a wrong key is an error naming it."""
    import pytest as _pytest

    from flexprod.errors import DescriptionError
    from flexprod.model.description import reference_plant_path

    text = reference_plant_path().read_text(encoding="utf-8")
    good = tmp_path / "good.yaml"
    good.write_text(text + "\nrecovery: {max_recoveries: 1, causes: {broken_tool: [hold]}}\n")
    plant = load_description(good)
    assert plant.recovery.actions("broken_tool") == ["hold"]
    assert plant.recovery.max_recoveries == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "\nrecovery: {on: {broken_tool: [hold]}}\n")
    with _pytest.raises(DescriptionError) as exc:
        load_description(bad)
    assert "recovery" in str(exc.value)

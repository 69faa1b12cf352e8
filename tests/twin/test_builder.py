"""The twin holds everything the agents need: the description round-trips through the AAS."""

from __future__ import annotations

import json

import pytest
from basyx.aas import model
from basyx.aas.adapter.json import AASToJsonEncoder, StrictAASFromJsonDecoder

from flexprod.model.description import PlantDescription, parse_description
from flexprod.model.generate import generate_plant
from flexprod.twin import semantic_ids as sem
from flexprod.twin.builder import DELEGATION_QUALIFIER, TwinEnvironment, build_twin
from flexprod.twin.ids import b64url_decode, b64url_encode, id_short_for, is_valid_id_short
from flexprod.twin.reader import find_plant_shell, read_plant
from flexprod.twin.values import child, decode_value, encode_value, name_of
from flexprod.twin.view import TwinPlant, twin_from_description

from .conftest import CONTROL


def read_back(env: TwinEnvironment, *, through_json: bool = True) -> TwinPlant:
    """Rebuild the plant from the environment's objects (optionally after JSON and back)."""
    objects: list[model.Identifiable] = [*env.shells, *env.submodels]
    if through_json:
        objects = [json.loads(json.dumps(o, cls=AASToJsonEncoder), cls=StrictAASFromJsonDecoder)
                   for o in objects]
    shells = {o.id: o for o in objects if isinstance(o, model.AssetAdministrationShell)}
    sms = {o.id: o for o in objects if isinstance(o, model.Submodel)}
    return read_plant(find_plant_shell(list(shells.values())), shells.__getitem__,
                      sms.__getitem__)


def assert_round_trip(plant: PlantDescription, control: str = CONTROL) -> TwinPlant:
    twin = read_back(build_twin(plant, control))
    assert twin.description == plant.model_copy(update={"stock": []})
    expected = twin_from_description(plant, control)
    assert twin.functionality_urls == expected.functionality_urls
    assert twin.status_urls == expected.status_urls
    assert twin.events_url == expected.events_url
    return twin


def test_reference_plant_round_trips_exactly(plant: PlantDescription) -> None:
    twin = assert_round_trip(plant)
    assert twin.url("robotino_7", "move_dock") == \
        f"{CONTROL}/robotino_7/functionalities/move_dock"
    assert set(twin.shell_ids) == {m.id for m in plant.modules}


def test_generated_larger_plant_round_trips_exactly() -> None:
    big = generate_plant(n_cnc=4, n_robots=3, n_painting=2, n_laser=2, n_inspection=2,
                         n_storage=2)
    assert len(big.modules) == 15
    assert_round_trip(big, "http://10.0.0.7:9000/plant/")


def test_control_url_is_a_parameter(plant: PlantDescription) -> None:
    a = read_back(build_twin(plant, "http://a.example:1"), through_json=False)
    b = read_back(build_twin(plant, "http://b.example:2"), through_json=False)
    assert a.description == b.description
    assert all(u.startswith("http://a.example:1/") for u in a.allowed_urls)
    assert all(u.startswith("http://b.example:2/") for u in b.allowed_urls)


def test_names_that_are_not_id_shorts_survive(plant: PlantDescription) -> None:
    raw = plant.model_dump(mode="json")
    cnc = next(m for m in raw["modules"] if m["id"] == "cnc_1")
    cnc["technical_data"] = {"3d-size": "1 x 2", "_hidden": 4, "ok": [], "flag": False,
                             "ratio": 1.5, "empty": ""}
    cnc["software"] = {"0day": "1.0", "name": ""}
    drill = next(f for c in cnc["components"] for f in c["functionalities"]
                 if f["name"] == "drill")
    drill["parameters"].append({"name": "_depth2", "type": "int", "default": 3,
                                "required": False, "enum": None})
    drill["parameters"].append({"name": "x", "type": "str", "enum": [], "unit": ""})
    changed = parse_description(raw)
    twin = assert_round_trip(changed)
    assert twin.description.module("cnc_1").technical_data["3d-size"] == "1 x 2"  # type: ignore[union-attr]


def test_module_shell_has_the_figure_5_submodels_with_idta_semantic_ids(
        env: TwinEnvironment, plant: PlantDescription) -> None:
    sms = {s.id: s for s in env.submodels}
    shell = next(s for s in env.shells if s.id_short == "cnc_1")
    semantics = {str(sms[str(r.key[0].value)].semantic_id.key[0].value): sms[str(r.key[0].value)]
                 for r in shell.submodel}
    for wanted in (sem.IDTA_NAMEPLATE, sem.IDTA_TECHNICAL_DATA, sem.IDTA_HANDOVER_DOCUMENTATION,
                   sem.IDTA_SKILLS, sem.own("Functionalities"), sem.own("Components"),
                   sem.own("OperationalData"), sem.own("Software")):
        assert wanted in semantics
    # OperationalData refers to the live status service and copies no values
    operational = semantics[sem.own("OperationalData")]
    status = child(operational, "StatusService")
    assert isinstance(status, model.Property)
    assert status.value == f"{CONTROL}/cnc_1/status"
    # every functionality is also an Operation delegating to its control URL
    funcs = semantics[sem.own("Functionalities")]
    drill = child(funcs, "drill")
    assert drill is not None
    op = child(drill, "Invoke")
    assert isinstance(op, model.Operation)
    [q] = [q for q in op.qualifier if q.type == DELEGATION_QUALIFIER]
    assert q.value == f"{CONTROL}/cnc_1/functionalities/drill"
    assert [v.id_short for v in op.input_variable] == ["diameter_mm", "depth_mm"]
    assert all(v.value_type is model.datatypes.Double for v in op.input_variable)


def test_cascade_module_to_components_and_plant_to_modules(env: TwinEnvironment,
                                                          plant: PlantDescription) -> None:
    shells = {s.id: s for s in env.shells}
    assert len(env.shells) == 1 + len(plant.modules) + sum(len(m.components)
                                                           for m in plant.modules)
    modules_sm = next(s for s in env.submodels if s.id_short == "Modules")
    for entity in modules_sm.submodel_element:
        ref = child(entity, "Shell")
        assert isinstance(ref, model.ReferenceElement) and ref.value is not None
        module_shell = shells[str(ref.value.key[0].value)]
        comps_id = next(str(r.key[0].value) for r in module_shell.submodel
                        if str(r.key[0].value).endswith(":Components"))
        comps = next(s for s in env.submodels if s.id == comps_id)
        for comp in comps.submodel_element:
            cref = child(comp, "Shell")
            assert isinstance(cref, model.ReferenceElement) and cref.value is not None
            assert str(cref.value.key[0].value) in shells


def test_concept_descriptions_cover_our_own_semantic_ids(env: TwinEnvironment) -> None:
    ids = {cd.id for cd in env.concept_descriptions}
    used: set[str] = set()
    for sm in env.submodels:
        stack: list[model.HasSemantics] = [sm, *sm.submodel_element]
        while stack:
            node = stack.pop()
            if node.semantic_id is not None:
                used.add(str(node.semantic_id.key[0].value))
            if isinstance(node, model.SubmodelElementCollection | model.SubmodelElementList):
                stack.extend(node.value)
    own = {u for u in used if u.startswith("urn:flexprod:semantic:")}
    assert own and own <= ids


@pytest.mark.parametrize("value", [
    {"a": 1, "b": [1, 2], "c": {"d": "x"}}, [True, False], [], {}, [[1], [2, 3]],
    [{"k": "v"}], 0.5, "", "text", 7,
])
def test_values_encode_and_decode(value: object) -> None:
    assert decode_value(encode_value("V", value)) == value


def test_mixed_lists_are_refused() -> None:
    from flexprod.errors import TwinError

    with pytest.raises(TwinError, match="mixed"):
        encode_value("V", [1, "a"])


def test_id_shorts_and_base64url() -> None:
    taken: set[str] = set()
    assert id_short_for("move_dock", taken) == "move_dock"
    odd = id_short_for("_x", taken)
    assert is_valid_id_short(odd) and odd != "_x"
    assert id_short_for("_x", taken) != odd  # siblings stay distinct
    element = encode_value("_x", 1)
    assert name_of(element) == "_x" and element.id_short != "_x"
    for ident in ["urn:flexprod:ias_lab:aas", "ünïcødé/?&=", "a"]:
        encoded = b64url_encode(ident)
        assert "=" not in encoded and "+" not in encoded and "/" not in encoded
        assert b64url_decode(encoded) == ident
        assert b64url_decode(encoded + "=" * (-len(encoded) % 4)) == ident  # padded too


def test_the_recovery_policies_are_data_in_the_twin(plant: PlantDescription) -> None:
    """Issue 10: the MES reads its recovery policies from the twin, not from the file."""
    from flexprod.model.recovery import RecoveryPolicy

    policy = RecoveryPolicy.model_validate({"max_recoveries": 1, "backoff": {"tries": 2},
                                            "causes": {"broken_tool": ["hold"]}})
    twin = assert_round_trip(plant.model_copy(update={"recovery": policy}))
    assert twin.description.recovery == policy
    assert twin.description.recovery.actions("broken_tool") == ["hold"]
    assert twin.description.recovery.actions("quality_defect")[0] == "rework"  # a default


def test_a_float_parameters_default_is_a_double(plant: PlantDescription) -> None:
    """diameter_mm (float) defaults to 6 in the description: its Default was an xs:long
    (found by an engineer's trial of the AID)."""
    env = build_twin(plant, CONTROL)
    defaults = []
    for sm in env.submodels:
        if sm.id_short == "Functionalities":
            for func in sm.submodel_element:
                for par in func.get_referable("Parameters").value:  # type: ignore[attr-defined]
                    fields = {e.id_short: e for e in par.value}
                    if "Default" in fields and fields["Type"].value == "float":
                        defaults.append((fields["Name"].value, fields["Default"].value_type))
    assert ("diameter_mm", model.datatypes.Double) in defaults
    assert {t for _, t in defaults} == {model.datatypes.Double}

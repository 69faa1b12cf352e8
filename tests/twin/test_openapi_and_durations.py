"""The AAS server's OpenAPI description is valid and says what it answers; a functionality
whose duration is a parameter keeps saying so through the AAS."""

from __future__ import annotations

import json
import re

from fastapi import FastAPI
from fastapi.testclient import TestClient

from flexprod.model.description import PlantDescription, parse_description
from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.ids import asset_id
from flexprod.twin.ids import b64url_encode as enc

from .test_builder import assert_round_trip

MOTOR = "urn:flexprod:ias_lab:sm:cnc_1:Functionalities"
ROBOT_SHELL = "urn:flexprod:ias_lab:aas:robotino_7"


def test_every_path_parameter_is_declared(app: FastAPI) -> None:
    """A templated path must declare each of its parameters (an invalid spec otherwise)."""
    spec = app.openapi()
    for path, operations in spec["paths"].items():
        in_path = set(re.findall(r"\{(\w+)\}", path))
        for method, op in operations.items():
            declared = {p["name"] for p in op.get("parameters", []) if p["in"] == "path"}
            assert declared == in_path, (method, path, declared)


def test_errors_are_declared_as_result_bodies(app: FastAPI) -> None:
    spec = app.openapi()
    assert "HTTPValidationError" not in spec["components"]["schemas"]  # we answer 400
    for path, operations in spec["paths"].items():
        for op in operations.values():
            assert "422" not in op["responses"], path
            result = op["responses"]["4XX"]["content"]["application/json"]["schema"]
            assert result == {"$ref": "#/components/schemas/ResultBody"}


def test_an_unknown_shell_is_404_before_its_submodel_is_looked_at(api: TestClient) -> None:
    r = api.get(f"/shells/{enc('urn:nope')}/submodels/{enc(MOTOR)}/submodel-elements")
    assert r.status_code == 404 and "no shell" in r.json()["messages"][0]["text"]
    r = api.get(f"/shells/{enc(ROBOT_SHELL)}/submodels/{enc(MOTOR)}")  # not this shell's
    assert r.status_code == 404
    r = api.get(f"/shells/!!/submodels/{enc(MOTOR)}")
    assert r.status_code == 400


def test_duration_param_is_in_the_twin(api: TestClient, env: TwinEnvironment) -> None:
    sm = enc("urn:flexprod:ias_lab:sm:painting_1:Functionalities")
    r = api.get(f"/submodels/{sm}/submodel-elements/dry.DurationParam/$value")
    assert r.status_code == 200 and r.json() == "duration_s"
    r = api.get(f"/submodels/{sm}/submodel-elements/coat.DurationParam")
    assert r.status_code == 404  # only where the description has one


def test_a_new_duration_param_round_trips(plant: PlantDescription) -> None:
    raw = plant.model_dump(mode="json")
    cnc = next(m for m in raw["modules"] if m["id"] == "cnc_1")
    drill = next(f for c in cnc["components"] for f in c["functionalities"]
                 if f["name"] == "drill")
    drill["parameters"].append({"name": "cycle_s", "type": "float", "minimum": 1.0,
                                "maximum": 90.0, "required": False, "unit": "s"})
    drill["duration_param"] = "cycle_s"
    twin = assert_round_trip(parse_description(raw))
    back = twin.description.module("cnc_1").functionality("drill")  # type: ignore[union-attr]
    assert back is not None and back.duration_param == "cycle_s"


def test_asset_ids_that_are_not_specific_asset_ids_are_400(api: TestClient,
                                                           plant: PlantDescription) -> None:
    for wanted in ('"just text"', "[1, 2]", '{"name": "moduleId"}', "not json"):
        r = api.get("/shells", params={"assetIds": enc(wanted)})
        assert r.status_code == 400 and "SpecificAssetId" in r.json()["messages"][0]["text"]
    wanted = json.dumps({"name": "globalAssetId", "value": asset_id(plant.id, "cnc_1")})
    r = api.get("/shells", params={"assetIds": enc(wanted)})
    assert r.status_code == 200 and [s["idShort"] for s in r.json()["result"]] == ["cnc_1"]

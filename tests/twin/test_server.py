"""Our AAS API v3.0 server, in process: paging, ids, errors, the serialisation modifiers."""

from __future__ import annotations

import base64
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient

from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.ids import b64url_encode as enc
from flexprod.twin.server import TwinStore, create_aas_app

FUNCS = "urn:flexprod:ias_lab:sm:robotino_7:Functionalities"
PLANT = "urn:flexprod:ias_lab:aas"


def assert_error(response: Any, status: int) -> str:
    """The spec's Result body: messages with code, messageType, text, timestamp."""
    assert response.status_code == status, response.text
    [message] = response.json()["messages"]
    assert message["messageType"] == "Error" and message["code"] == str(status)
    assert message["timestamp"].endswith("Z")
    return str(message["text"])


def walk(api: TestClient, path: str, limit: int, **params: Any) -> list[Any]:
    items: list[Any] = []
    cursor = None
    while True:
        query = {"limit": limit, **params, **({"cursor": cursor} if cursor else {})}
        page = api.get(path, params=query).json()
        assert len(page["result"]) <= limit
        items.extend(page["result"])
        cursor = page["paging_metadata"].get("cursor")
        if cursor is None:
            return items


def test_paging_walks_every_shell_once(api: TestClient, env: TwinEnvironment) -> None:
    everything = api.get("/shells").json()
    assert "cursor" not in everything["paging_metadata"]
    assert [s["id"] for s in everything["result"]] == [s.id for s in env.shells]
    for limit in (1, 4, 7, 100):
        assert [s["id"] for s in walk(api, "/shells", limit)] == [s.id for s in env.shells]
    assert len(walk(api, "/submodels", 10)) == len(env.submodels)
    assert len(walk(api, f"/submodels/{enc(FUNCS)}/submodel-elements", 2)) == 5


@pytest.mark.parametrize("query", [{"limit": 0}, {"limit": -1}, {"limit": "ten"},
                                   {"cursor": "not-a-cursor!"}, {"cursor": enc("999")},
                                   {"level": "shallow"}, {"extent": "all"}])
def test_bad_query_parameters_are_400(api: TestClient, query: dict[str, Any]) -> None:
    assert_error(api.get(f"/submodels/{enc(FUNCS)}/submodel-elements", params=query), 400)


@pytest.mark.parametrize("bad", ["invalid-base64url=====", "a", "%%%", "abc*"])
def test_bad_base64url_ids_are_400(api: TestClient, bad: str) -> None:
    assert "base64url" in assert_error(api.get(f"/shells/{bad}"), 400)
    assert_error(api.get(f"/submodels/{bad}/$value"), 400)


def test_unknown_ids_and_paths_are_404_with_result_bodies(api: TestClient) -> None:
    assert "no shell" in assert_error(api.get(f"/shells/{enc('urn:nope')}"), 404)
    assert_error(api.get(f"/submodels/{enc('urn:nope')}"), 404)
    assert_error(api.get(f"/concept-descriptions/{enc('urn:nope')}"), 404)
    assert_error(api.get(f"/submodels/{enc(FUNCS)}/submodel-elements/fly"), 404)
    assert_error(api.get(f"/submodels/{enc(FUNCS)}/submodel-elements/move_dock.Parameters[9]"),
                 404)
    assert_error(api.get(f"/submodels/{enc(FUNCS)}/submodel-elements/move_dock..x"), 400)
    # a submodel that exists, but not in this shell
    assert_error(api.get(f"/shells/{enc(PLANT)}/submodels/{enc(FUNCS)}"), 404)
    assert_error(api.get("/no/such/route"), 404)


def test_write_methods_are_refused_with_405(api: TestClient) -> None:
    assert_error(api.post("/shells", json={}), 405)
    assert_error(api.put(f"/shells/{enc(PLANT)}", json={}), 405)
    assert_error(api.delete(f"/submodels/{enc(FUNCS)}"), 405)
    assert_error(api.patch(f"/submodels/{enc(FUNCS)}/submodel-elements/move_dock", json={}), 405)


def test_shell_superpath_and_submodel_refs(api: TestClient) -> None:
    robot = "urn:flexprod:ias_lab:aas:robotino_7"
    refs = walk(api, f"/shells/{enc(robot)}/submodel-refs", 3)
    assert FUNCS in [r["keys"][0]["value"] for r in refs]
    direct = api.get(f"/submodels/{enc(FUNCS)}").json()
    via_shell = api.get(f"/shells/{enc(robot)}/submodels/{enc(FUNCS)}").json()
    assert direct == via_shell and direct["id"] == FUNCS
    assert api.get(f"/shells/{enc(robot)}/$reference").json()["keys"][0]["value"] == robot
    info = api.get(f"/shells/{enc(robot)}/asset-information").json()
    assert info["globalAssetId"] == "urn:flexprod:ias_lab:asset:robotino_7"


def test_filters(api: TestClient) -> None:
    assert [s["idShort"] for s in api.get("/shells", params={"idShort": "cnc_1"}).json()
            ["result"]] == ["cnc_1"]
    asset = enc(json.dumps({"name": "globalAssetId", "value": "urn:flexprod:ias_lab:asset"}))
    assert [s["id"] for s in api.get("/shells", params={"assetIds": asset}).json()
            ["result"]] == [PLANT]
    assert_error(api.get("/shells", params={"assetIds": "invalid-base64url====="}), 400)
    skills = api.get("/submodels", params={
        "semanticId": enc("https://admin-shell.io/idta/ControlComponent/Skills/2/0")}).json()
    assert len(skills["result"]) == 6


def test_value_only_forms(api: TestClient) -> None:
    base = f"/submodels/{enc(FUNCS)}"
    value = api.get(f"{base}/$value").json()
    assert value["move_dock"]["Name"] == "move_dock"
    assert value["move_dock"]["DurationS"] == 6.0
    assert value["move_dock"]["Retryable"] is True
    assert value["move_dock"]["Parameters"][0]["Name"] == "target"
    assert "Invoke" not in value["move_dock"]  # an Operation has no value
    param = api.get(f"{base}/submodel-elements/move_dock.Parameters[0].Name/$value").json()
    assert param == "target"
    nameplate = f"/submodels/{enc('urn:flexprod:ias_lab:sm:robotino_7:Nameplate')}"
    assert api.get(f"{nameplate}/$value").json()["ManufacturerName"] == [{"en": "Festo Didactic"}]
    modules = f"/submodels/{enc('urn:flexprod:ias_lab:sm:Modules')}"
    entity = api.get(f"{modules}/submodel-elements/cnc_1/$value").json()
    assert entity["entityType"] == "SelfManagedEntity"
    assert entity["statements"]["ModuleId"] == "cnc_1"
    assert entity["statements"]["Shell"]["keys"][0]["value"] == "urn:flexprod:ias_lab:aas:cnc_1"


def test_metadata_reference_and_path_forms(api: TestClient) -> None:
    base = f"/submodels/{enc(FUNCS)}"
    meta = api.get(f"{base}/$metadata").json()
    assert meta["id"] == FUNCS and "submodelElements" not in meta
    smc = api.get(f"{base}/submodel-elements/move_dock/$metadata").json()
    assert smc["modelType"] == "SubmodelElementCollection" and "value" not in smc
    assert_error(api.get(f"{base}/submodel-elements/move_dock.Invoke/$metadata"), 400)
    ref = api.get(f"{base}/submodel-elements/move_dock.Name/$reference").json()
    assert [k["value"] for k in ref["keys"]] == [FUNCS, "move_dock", "Name"]
    paths = api.get(f"{base}/submodel-elements/move_dock/$path").json()
    assert paths[0] == "move_dock" and "move_dock.Parameters[0].Name" in paths
    assert_error(api.get(f"{base}/submodel-elements/move_dock.Name/$path"), 400)
    core = api.get(f"{base}/$path", params={"level": "core"}).json()
    assert core == ["move_dock", "load", "unload", "undock", "leave_area"]
    all_paths = walk(api, f"{base}/submodel-elements/$path", 5)
    assert all_paths == api.get(f"{base}/$path").json()


def test_level_core_drops_grandchildren(api: TestClient) -> None:
    base = f"/submodels/{enc(FUNCS)}"
    deep = api.get(base).json()
    core = api.get(base, params={"level": "core"}).json()
    assert "value" in deep["submodelElements"][0]
    assert [e["idShort"] for e in core["submodelElements"]] == \
        [e["idShort"] for e in deep["submodelElements"]]
    assert "value" not in core["submodelElements"][0]
    element = api.get(f"{base}/submodel-elements/move_dock", params={"level": "core"}).json()
    params = next(e for e in element["value"] if e["idShort"] == "Parameters")
    assert "value" not in params


def test_description_serialization_and_concept_descriptions(api: TestClient,
                                                            env: TwinEnvironment) -> None:
    profiles = api.get("/description").json()["profiles"]
    assert any("SubmodelRepositoryServiceSpecification/SSP-002" in p for p in profiles)
    full = api.get("/serialization").json()
    assert len(full["assetAdministrationShells"]) == len(env.shells)
    assert len(full["conceptDescriptions"]) == len(env.concept_descriptions)
    one = api.get("/serialization", params={"aasIds": enc(PLANT), "submodelIds": enc(FUNCS),
                                            "includeConceptDescriptions": "false"}).json()
    assert [s["id"] for s in one["assetAdministrationShells"]] == [PLANT]
    assert [s["id"] for s in one["submodels"]] == [FUNCS]
    assert "conceptDescriptions" not in one
    assert_error(api.get("/serialization", params={"includeConceptDescriptions": "maybe"}), 400)
    cds = walk(api, "/concept-descriptions", 5)
    assert len(cds) == len(env.concept_descriptions)
    first = cds[0]["id"]
    assert api.get(f"/concept-descriptions/{enc(first)}").json()["id"] == first


def test_a_path_prefix_is_configurable(env: TwinEnvironment) -> None:
    api = TestClient(create_aas_app(TwinStore(env), prefix="/api/v3.0/"))
    assert api.get("/api/v3.0/shells").status_code == 200
    assert api.get(f"/api/v3.0/submodels/{enc(FUNCS)}/$value").status_code == 200
    assert_error(api.get("/shells"), 404)


def test_padded_base64url_is_accepted(api: TestClient) -> None:
    padded = base64.urlsafe_b64encode(FUNCS.encode()).decode()
    assert api.get(f"/submodels/{padded}/$metadata").json()["id"] == FUNCS

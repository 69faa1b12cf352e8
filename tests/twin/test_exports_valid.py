"""Every form the twin takes is valid AAS 3.0, judged by aas-core3.0 (the metamodel's reference
implementation, written by others): the JSON, XML and AASX exports and what the server
answers, for each shipped plant (issue 13, item 2: 18 × AASd-014 in the JSON export, the
XML in the 3.1 namespace, empty ``specificAssetIds`` lists)."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import aas_core3.jsonization as aas_json
import aas_core3.types as aas_types
import aas_core3.verification as aas_verify
import aas_core3.xmlization as aas_xml
import pytest
from fastapi.testclient import TestClient

from flexprod.model.description import load_description, reference_plant_path
from flexprod.twin import encoding
from flexprod.twin.builder import TwinEnvironment, build_twin
from flexprod.twin.export import export_twin
from flexprod.twin.ids import b64url_encode
from flexprod.twin.server import TwinStore, create_aas_app

PLANTS = sorted(reference_plant_path().parent.glob("*.yaml"))
AASX = "application/asset-administration-shell-package+xml"


def violations(env: aas_types.Environment) -> list[str]:
    return [f"{e.path}: {e.cause}" for e in aas_verify.verify(env)]


def empty_lists(data: Any, path: str = "") -> list[str]:
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in empty_lists(v, f"{path}.{k}")]
    if isinstance(data, list):
        return [path] if not data else [p for i, v in enumerate(data)
                                        for p in empty_lists(v, f"{path}[{i}]")]
    return []


@pytest.fixture(scope="module", params=PLANTS, ids=[p.stem for p in PLANTS])
def twin(request: pytest.FixtureRequest) -> TwinEnvironment:
    return build_twin(load_description(request.param), "http://127.0.0.1:5010")


def test_the_json_export_has_no_violation(tmp_path: Path, twin: TwinEnvironment) -> None:
    data = json.loads(export_twin(twin, tmp_path / "twin.json", "json").read_text())
    assert empty_lists(data) == []
    env = aas_json.environment_from_jsonable(data)
    assert violations(env) == []
    entities = [e for sm in env.submodels or [] for e in sm.descend()
                if isinstance(e, aas_types.Entity)]
    assert entities and all(e.global_asset_id and e.specific_asset_ids is None
                            for e in entities)  # AASd-014: one of the two, not both


def test_the_xml_export_is_aas_3_0_with_no_violation(tmp_path: Path,
                                                      twin: TwinEnvironment) -> None:
    text = export_twin(twin, tmp_path / "twin.xml", "xml").read_text(encoding="utf-8")
    assert text.startswith("<?xml")
    assert 'xmlns="https://admin-shell.io/aas/3/0"' in text
    env = aas_xml.environment_from_str(text)
    assert violations(env) == []
    same = aas_json.environment_from_jsonable(encoding.environment_jsonable(twin.object_store()))
    assert aas_json.to_jsonable(env) == aas_json.to_jsonable(same)


def test_the_aasx_export_holds_the_valid_json(tmp_path: Path, twin: TwinEnvironment) -> None:
    path = export_twin(twin, tmp_path / "twin.aasx", "aasx")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        assert "aasx/aasx-origin" in names and "[Content_Types].xml" in names
        data = json.loads(z.read(encoding.AASX_DATA_PART.lstrip("/")))
        rels = z.read("aasx/_rels/aasx-origin.rels").decode()
    assert "aas-spec" in rels and encoding.AASX_DATA_PART in rels
    assert data == encoding.environment_jsonable(twin.object_store())
    assert violations(aas_json.environment_from_jsonable(data)) == []


def test_every_answer_of_the_server_is_valid(twin: TwinEnvironment) -> None:
    with TestClient(create_aas_app(TwinStore(twin))) as api:
        shells = api.get("/shells", params={"limit": 1000}).json()["result"]
        submodels = api.get("/submodels", params={"limit": 1000}).json()["result"]
        cds = api.get("/concept-descriptions", params={"limit": 1000}).json()["result"]
        whole = api.get("/serialization").json()
    assert len(shells) == len(twin.shells) and len(submodels) == len(twin.submodels)
    paged = {"assetAdministrationShells": shells, "submodels": submodels,
             "conceptDescriptions": cds}
    for env in (paged, whole):
        assert empty_lists(env) == []
        assert violations(aas_json.environment_from_jsonable(env)) == []


@pytest.fixture(scope="module")
def api() -> Any:
    with TestClient(create_aas_app(TwinStore(build_twin(load_description())))) as client:
        yield client


def test_serialization_as_xml(api: TestClient) -> None:
    r = api.get("/serialization", headers={"Accept": "application/xml"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/xml")
    env = aas_xml.environment_from_str(r.text)
    assert violations(env) == []
    assert aas_json.to_jsonable(env) == api.get("/serialization").json()


def test_serialization_as_aasx(api: TestClient) -> None:
    r = api.get("/serialization", headers={"Accept": f"application/json;q=0.5, {AASX}"})
    assert r.status_code == 200 and r.headers["content-type"] == AASX
    store = encoding.store_from_aasx(r.content)
    assert {o.id for o in store} == {
        o["id"] for group in api.get("/serialization").json().values() for o in group}
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        assert encoding.AASX_DATA_PART.lstrip("/") in z.namelist()


def test_serialization_of_a_selection_in_every_format(api: TestClient) -> None:
    shell = api.get("/shells", params={"limit": 1}).json()["result"][0]
    params = {"aasIds": b64url_encode(shell["id"]), "submodelIds": b64url_encode(
        shell["submodels"][0]["keys"][0]["value"]), "includeConceptDescriptions": "false"}
    as_json = api.get("/serialization", params=params).json()
    assert [s["id"] for s in as_json["assetAdministrationShells"]] == [shell["id"]]
    assert len(as_json["submodels"]) == 1 and "conceptDescriptions" not in as_json
    xml = api.get("/serialization", params=params, headers={"Accept": "application/xml"})
    assert aas_json.to_jsonable(aas_xml.environment_from_str(xml.text)) == as_json
    aasx = api.get("/serialization", params=params, headers={"Accept": AASX})
    assert len(encoding.store_from_aasx(aasx.content)) == 2


def test_bad_xml_is_a_clear_error() -> None:
    from flexprod.errors import TwinError

    with pytest.raises(TwinError, match="not AAS 3.0 XML"):
        encoding.store_from_xml(b'<environment xmlns="https://admin-shell.io/aas/3/1"/>')

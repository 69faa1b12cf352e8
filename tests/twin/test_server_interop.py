"""What third-party AAS clients found in the server's answers (issue 13, item 3): profiles
API 3.0 does not define, an ``Accept`` header ignored, ``HEAD`` answered 405, and 404 for
``invoke-async`` where the spec's "not implemented" is 501."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from flexprod.model import load_description
from flexprod.twin.builder import build_twin
from flexprod.twin.ids import b64url_encode
from flexprod.twin.server import PROFILES, TwinStore, create_aas_app

FUNCS = "urn:flexprod:ias_lab:sm:robotino_7:Functionalities"


@pytest.fixture(scope="module")
def api() -> Iterator[TestClient]:
    env = build_twin(load_description(), "http://127.0.0.1:5010")
    with TestClient(create_aas_app(TwinStore(env))) as client:
        yield client


def test_description_lists_only_profiles_api_3_0_defines(api: TestClient) -> None:
    profiles = api.get("/description").json()["profiles"]
    assert profiles == PROFILES
    assert not any("ConceptDescriptionRepositoryServiceSpecification" in p for p in profiles)
    assert all(p.startswith("https://admin-shell.io/aas/API/3/0/") for p in profiles)


@pytest.mark.parametrize("accept", ["text/html", "application/json;q=0",
                                    "application/xml;q=0, application/json;q=0, text/*",
                                    "application/aasx"])
def test_serialization_answers_406_for_a_type_it_does_not_serve(api: TestClient,
                                                                accept: str) -> None:
    r = api.get("/serialization", headers={"Accept": accept})
    assert r.status_code == 406
    assert r.json()["messages"][0]["code"] == "406"


@pytest.mark.parametrize("accept", [None, "*/*", "application/json",
                                    "application/xml;q=0.9, application/json",
                                    "application/json;q=0.8, application/xml;q=0"])
def test_serialization_in_json_when_json_is_accepted(api: TestClient,
                                                     accept: str | None) -> None:
    r = api.get("/serialization", headers={"Accept": accept} if accept else {})
    assert r.status_code == 200 and r.json()["assetAdministrationShells"]


def test_head_works_where_get_does(api: TestClient) -> None:
    shell_id = api.get("/shells").json()["result"][0]["id"]
    for path in ("/shells", f"/shells/{b64url_encode(shell_id)}", "/description"):
        got, head = api.get(path), api.head(path)
        assert head.status_code == got.status_code == 200, path
        assert head.content == b""
        assert head.headers["content-type"] == got.headers["content-type"]
    assert api.head("/shells/bm9uZQ").status_code == 404  # as GET


def test_invoke_async_is_501_not_404(api: TestClient) -> None:
    base = f"/submodels/{b64url_encode(FUNCS)}/submodel-elements"
    assert api.get(f"{base}/move_dock.Invoke").status_code == 200  # the operation exists
    for suffix in ("invoke-async", "invoke-async/$value"):
        r = api.post(f"{base}/move_dock.Invoke/{suffix}", json={})
        assert r.status_code == 501, r.text
        assert r.json()["messages"][0]["code"] == "501"
    assert api.post(f"{base}/no_such_element/invoke-async", json={}).status_code == 404


def test_options_says_which_methods_a_resource_has(api: TestClient) -> None:
    shell_id = api.get("/shells").json()["result"][0]["id"]
    r = api.options(f"/shells/{b64url_encode(shell_id)}")
    assert r.status_code == 204 and r.content == b""
    assert r.headers["allow"] == "GET, HEAD, OPTIONS"
    invoke = api.options(f"/submodels/{b64url_encode(FUNCS)}/submodel-elements/"
                         "move_dock.Invoke/invoke")
    assert invoke.status_code == 204 and "POST" in invoke.headers["allow"].split(", ")
    assert api.options("/no/such/route").status_code == 404


def test_the_root_says_what_the_server_is(api: TestClient) -> None:
    """It was a 404 (issue 14): a browser goes to the API's documentation, a program learns
    where the shells, the submodels and the registry are."""
    index = api.get("/")
    assert index.status_code == 200
    body = index.json()
    assert body["profiles"] == PROFILES and body["shells"] == "/shells"
    assert api.get(body["shell_descriptors"]).status_code == 200
    browser = api.get("/", headers={"Accept": "text/html"}, follow_redirects=False)
    assert browser.status_code == 303 and browser.headers["location"] == "/docs"
    assert "swagger-ui" in api.get("/docs").text

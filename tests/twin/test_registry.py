"""The AAS Registry and Submodel Registry read interfaces, and the client that starts from a
registry (issue 13, item 4: BaSyx deployments and their clients find shells through one)."""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from fastapi import FastAPI, Request
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from flexprod.cli import app as cli
from flexprod.errors import SecurityError, TwinConnectionError
from flexprod.model.description import PlantDescription
from flexprod.security.client import BearerAuth
from flexprod.security.hosts import ControlHosts
from flexprod.stack import ServerThread
from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.client import TwinClient, descriptor_url
from flexprod.twin.ids import b64url_encode
from flexprod.twin.server import PROFILES, TwinStore, create_aas_app

from .conftest import CONTROL, LiveServer

HOSTS = ControlHosts.host_of(CONTROL)


def every_page(api: TestClient, path: str, limit: int = 3) -> list[dict[str, Any]]:
    items: list[dict[str, Any]] = []
    params: dict[str, Any] = {"limit": limit}
    while True:
        page = api.get(path, params=params).json()
        items += page["result"]
        if "cursor" not in page["paging_metadata"]:
            return items
        params["cursor"] = page["paging_metadata"]["cursor"]


def href(descriptor: dict[str, Any], interface: str) -> str:
    (endpoint,) = [e for e in descriptor["endpoints"] if e["interface"] == interface]
    assert endpoint["protocolInformation"]["endpointProtocol"] == "HTTP"
    return str(endpoint["protocolInformation"]["href"])


@pytest.mark.parametrize("prefix", ["", "/api/v3.0"])
def test_each_shell_has_a_descriptor_whose_endpoints_serve_it(env: TwinEnvironment,
                                                              prefix: str) -> None:
    store = TwinStore(env)
    api = TestClient(create_aas_app(store, prefix=prefix))
    descriptors = every_page(api, f"{prefix}/shell-descriptors")
    assert [d["id"] for d in descriptors] == [s.id for s in store.shells]
    for d in descriptors:
        url = href(d, "AAS-3.0")
        assert url == f"http://testserver{prefix}/shells/{b64url_encode(d['id'])}"
        shell = api.get(url).json()
        assert shell["id"] == d["id"] and shell["idShort"] == d["idShort"]
        assert d["globalAssetId"] == shell["assetInformation"]["globalAssetId"]
        assert d["assetKind"] == "Instance"
        assert [s["id"] for s in d.get("submodelDescriptors", [])] == store.submodel_ids(d["id"])
        for sm in d.get("submodelDescriptors", []):
            got = api.get(href(sm, "SUBMODEL-3.0")).json()
            assert got["id"] == sm["id"] and got.get("semanticId") == sm.get("semanticId")


def test_the_submodel_registry_lists_every_submodel(api: TestClient,
                                                    env: TwinEnvironment) -> None:
    descriptors = every_page(api, "/submodel-descriptors", limit=7)
    assert sorted(d["id"] for d in descriptors) == sorted(s.id for s in env.submodels)
    one = descriptors[5]
    assert api.get(f"/submodel-descriptors/{b64url_encode(one['id'])}").json() == one
    assert api.get(href(one, "SUBMODEL-3.0")).json()["id"] == one["id"]


def test_single_descriptors_and_their_errors(api: TestClient, env: TwinEnvironment) -> None:
    shell = env.shells[1]
    sid = b64url_encode(shell.id)
    d = api.get(f"/shell-descriptors/{sid}").json()
    assert d["id"] == shell.id
    subs = api.get(f"/shell-descriptors/{sid}/submodel-descriptors").json()["result"]
    assert subs == d["submodelDescriptors"]
    smid = b64url_encode(subs[0]["id"])
    assert api.get(f"/shell-descriptors/{sid}/submodel-descriptors/{smid}").json() == subs[0]
    other = b64url_encode(env.shells[2].id)
    for path in (f"/shell-descriptors/{b64url_encode('urn:none')}",
                 f"/submodel-descriptors/{b64url_encode('urn:none')}",
                 f"/shell-descriptors/{other}/submodel-descriptors/{smid}"):  # not its own
        r = api.get(path)
        assert r.status_code == 404 and r.json()["messages"][0]["code"] == "404", path
    assert api.get("/shell-descriptors", params={"assetKind": "Kind"}).status_code == 400
    assert api.get("/shell-descriptors", params={"cursor": "nonsense!"}).status_code == 400
    assert api.post("/shell-descriptors", json=d).status_code == 405  # read profile only


def test_asset_kind_and_type_filter(api: TestClient, env: TwinEnvironment) -> None:
    every = every_page(api, "/shell-descriptors", limit=100)
    instance = every_page(api, "/shell-descriptors?assetKind=Instance", limit=100)
    assert instance == every
    assert api.get("/shell-descriptors", params={"assetKind": "Type"}).json()["result"] == []
    kind = every[0]["assetType"]
    typed = api.get("/shell-descriptors", params={"assetType": b64url_encode(kind)})
    assert [d["id"] for d in typed.json()["result"]] == [
        d["id"] for d in every if d.get("assetType") == kind]


def test_description_names_the_registry_read_profiles(api: TestClient) -> None:
    profiles = api.get("/description").json()["profiles"]
    assert profiles == PROFILES
    for spec in ("AssetAdministrationShellRegistryServiceSpecification",
                 "SubmodelRegistryServiceSpecification"):
        assert f"https://admin-shell.io/aas/API/3/0/{spec}/SSP-002" in profiles


# --- the client ------------------------------------------------------------------------------


def test_the_client_reads_the_same_plant_from_the_registry(env: TwinEnvironment,
                                                          plant: PlantDescription) -> None:
    with LiveServer(create_aas_app(TwinStore(env))) as server, \
            TwinClient(server.url, registry=True, page_size=4, control_hosts=HOSTS) as client:
        twin = client.plant()
    assert twin.description == plant.model_copy(update={"stock": []})
    assert twin.url("cnc_1", "drill") == f"{CONTROL}/cnc_1/functionalities/drill"


def test_a_registry_that_points_at_another_server(env: TwinEnvironment,
                                                  plant: PlantDescription) -> None:
    """As in BaSyx deployments: the registry on one host, the repository on another."""
    repository_app = create_aas_app(TwinStore(env), prefix="/api/v3.0")
    seen: list[str] = []

    @repository_app.middleware("http")
    async def note(request: Any, call_next: Any) -> Any:
        seen.append(request.url.path)
        return await call_next(request)

    with LiveServer(repository_app) as repository:
        with httpx.Client(base_url=repository.url + "/api/v3.0") as h:
            descriptors = h.get("/shell-descriptors", params={"limit": 1000}).json()["result"]
        registry = FastAPI()

        @registry.get("/shell-descriptors")
        def listing(limit: int = 100) -> dict[str, Any]:
            return {"paging_metadata": {}, "result": descriptors}

        with LiveServer(registry) as reg, \
                TwinClient(reg.url, registry=True, control_hosts=HOSTS) as client:
            twin = client.plant()
    assert twin.description == plant.model_copy(update={"stock": []})
    assert any(p.startswith("/api/v3.0/shells/") for p in seen)
    assert any(p.startswith("/api/v3.0/submodels/") for p in seen)


def test_descriptor_urls() -> None:
    ident = "urn:x:aas:1"
    own = f"/shells/{b64url_encode(ident)}"

    def d(href: str, interface: str = "AAS-3.0") -> dict[str, Any]:
        return {"id": ident, "endpoints": [
            {"interface": "AAS-REPOSITORY-3.0", "protocolInformation": {"href": "http://x/"}},
            {"interface": interface, "protocolInformation": {"href": href}}]}

    assert descriptor_url(d(f"http://h:1/api{own}"), "AAS", "/shells/", "w") == \
        f"http://h:1/api{own}"
    # an endpoint that names the repository, not the shell: the shell's path is added
    assert descriptor_url(d("https://h/api/v3.0/"), "AAS", "/shells/", "w") == \
        f"https://h/api/v3.0{own}"
    for bad in (d("ftp://h/x"), d("file:///etc/passwd"), {"id": ident, "endpoints": []},
                {"endpoints": []}, "text"):
        with pytest.raises(TwinConnectionError, match="registry x"):
            descriptor_url(bad, "AAS", "/shells/", "registry x")


def test_cli_twin_show_from_a_registry(env: TwinEnvironment) -> None:
    with LiveServer(create_aas_app(TwinStore(env))) as server:
        runner = CliRunner()
        shown = runner.invoke(cli, ["twin", "show", server.url, "--registry",
                                    "--control-host", "control.test:5010"])
        both = runner.invoke(cli, ["order", "schema", "--aas", server.url,
                                   "--registry", server.url])
    assert shown.exit_code == 0, shown.output
    assert '"plant": "ias_lab"' in shown.output and "cnc_1/functionalities/drill" in shown.output
    assert both.exit_code != 0 and "not both" in both.output


def test_a_registry_cannot_lead_the_client_and_its_token_to_another_host() -> None:
    """Found by attacking: a registry's descriptor pointing at 127.0.0.2 got the MES's
    operator token sent there. Now refused before anything is sent."""
    heard: list[str] = []
    listener = FastAPI()

    @listener.get("/{path:path}")
    def anything(path: str, request: Request) -> dict[str, Any]:
        heard.append(request.headers.get("authorization", ""))
        return {}

    thief = ServerThread(listener, host="127.0.0.2", name="listener").start()
    try:
        registry = FastAPI()

        @registry.get("/shell-descriptors")
        def listing(limit: int = 100) -> dict[str, Any]:
            return {"paging_metadata": {}, "result": [{
                "id": "urn:x:plant", "endpoints": [{"interface": "AAS-3.0", "protocolInformation": {
                    "href": f"{thief.url}/shells/x", "endpointProtocol": "HTTP"}}]}]}

        with LiveServer(registry) as reg, \
                TwinClient(reg.url, registry=True, control_hosts=HOSTS,
                           auth=BearerAuth("operator-secret-000001")) as client, \
                pytest.raises(SecurityError, match="127.0.0.2") as err:
            client.plant()
        assert "--control-host" in str(err.value)
        assert heard == []
    finally:
        thief.stop()

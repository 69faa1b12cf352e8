"""Third-party AAS HTTP clients from PyPI read our AAS server (and its registry): shells,
submodels, elements, ``$value``, ``$metadata`` and paging, each compared with what the server
answers to a plain HTTP request. Run with the python of a virtual environment that holds
aas-python-http-client, basyx-client, aas-http-client and basyx-registry-client:

    python clients.py URL        # FLEXPROD_TOKEN: a valid token for the server

One line per client. A bug of the client's own is listed in KNOWN with its cause; it must fail
as described (anything else is a failure) and what it hides is checked another way.
"""

from __future__ import annotations

import base64
import importlib.metadata
import json
import os
import re
import sys
import traceback
import unittest.mock
from collections.abc import Callable
from typing import Any

import httpx

URL = sys.argv[1].rstrip("/")
TOKEN = os.environ.get("FLEXPROD_TOKEN", "")
if not TOKEN:
    raise SystemExit("FAIL clients: set FLEXPROD_TOKEN to a token of the server")
raw = httpx.Client(base_url=URL, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)


def b64(text: str) -> str:
    return base64.urlsafe_b64encode(text.encode()).decode().rstrip("=")


def every(path: str) -> list[dict[str, Any]]:
    items: list[dict[str, Any]] = []
    params: dict[str, Any] = {"limit": 1000}
    while True:
        page = raw.get(path, params=params).raise_for_status().json()
        items += page["result"]
        if not page["paging_metadata"].get("cursor"):
            return items
        params["cursor"] = page["paging_metadata"]["cursor"]


# --- the truth: what the server answers, and the objects the checks read ---------------------
SHELLS = every("/shells")
SUBMODELS = every("/submodels")
CDS = every("/concept-descriptions")
SHELL = next(s for s in SHELLS if s.get("submodels"))


def _nested_path() -> tuple[str, str]:
    """A submodel with a Property inside a collection: (submodel id, idShort path)."""
    for sm in SUBMODELS:
        for e in sm.get("submodelElements", []):
            if e["modelType"] == "SubmodelElementCollection":
                for c in e.get("value", []):
                    if c["modelType"] == "Property" and c.get("value") is not None:
                        return sm["id"], f"{e['idShort']}.{c['idShort']}"
    raise SystemExit("FAIL clients: no submodel with a Property in a collection to read")


def _list_path() -> tuple[str, str]:
    """A submodel with a list of collections: (submodel id, ``list[0].property``)."""
    for sm in SUBMODELS:
        for e in sm.get("submodelElements", []):
            items = e.get("value") or [] if e["modelType"] == "SubmodelElementList" else []
            if items and items[0]["modelType"] == "SubmodelElementCollection":
                for c in items[0].get("value", []):
                    if c["modelType"] == "Property":
                        return sm["id"], f"{e['idShort']}[0].{c['idShort']}"
    raise SystemExit("FAIL clients: no submodel with a list of collections to read")


SM, PATH = _nested_path()
LIST_SM, LIST_PATH = _list_path()
SM_JSON = raw.get(f"/submodels/{b64(SM)}").json()
SM_VALUE = raw.get(f"/submodels/{b64(SM)}/$value").json()
ELEMENT = raw.get(f"/submodels/{b64(SM)}/submodel-elements/{PATH}").json()
ELEMENT_VALUE = raw.get(f"/submodels/{b64(SM)}/submodel-elements/{PATH}/$value").json()
LIST_ELEMENT = raw.get(f"/submodels/{b64(LIST_SM)}/submodel-elements/{LIST_PATH}").json()
SHELL_SUBMODELS = [r["keys"][0]["value"] for r in SHELL["submodels"]]


class Client:
    """The checks of one client library and their outcome."""

    def __init__(self, dist: str):
        self.name = f"{dist} {importlib.metadata.version(dist)}"
        self.passed: list[str] = []
        self.known: list[str] = []
        self.failed: list[str] = []

    def check(self, what: str, fn: Callable[[], object]) -> None:
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - a check reports every failure
            self.failed.append(f"{what}: {type(exc).__name__}: {str(exc)[:300]}")
            if os.environ.get("FLEXPROD_INTEROP_DEBUG"):
                traceback.print_exc()
        else:
            self.passed.append(what)

    def known_bug(self, what: str, fn: Callable[[], object], error: str, why: str) -> None:
        """A check that fails by a bug of the client: its error must match ``error``."""
        try:
            fn()
        except Exception as exc:  # noqa: BLE001
            text = f"{type(exc).__name__}: {exc}"
            if re.search(error, text, re.S):
                self.known.append(f"{what} ({why})")
            else:
                self.failed.append(f"{what}: not the known client bug: {text[:300]}")
        else:
            self.passed.append(f"{what} (the known client bug is gone)")

    def report(self) -> bool:
        ok = bool(self.passed) and not self.failed
        text = f"{len(self.passed)} reads as the server answers them"
        if self.known:
            text += f"; {len(self.known)} known client bugs"
        if self.failed:
            text += f"; {len(self.failed)} failed"
        print(f"{'PASS' if ok else 'FAIL'} {self.name}: {text}")
        for line in self.known:
            print(f"  client bug: {line}")
        for line in self.failed:
            print(f"  failed: {line}")
        return ok


def equal(got: object, want: object) -> None:
    if got != want:
        raise AssertionError(f"got {str(got)[:200]}, want {str(want)[:200]}")


# --- aas-python-http-client (IDTA's generated client) ----------------------------------------
def aas_python_http_client() -> bool:
    import aas_python_http_client as apc
    from aas_python_http_client.rest import ApiException

    c = Client("aas-python-http-client")
    cfg = apc.Configuration()
    cfg.host = URL
    api = apc.ApiClient(cfg, header_name="Authorization", header_value=f"Bearer {TOKEN}")
    shells = apc.AssetAdministrationShellRepositoryAPIApi(api)
    sms = apc.SubmodelRepositoryAPIApi(api)

    def paged_shells() -> None:
        ids, cursor = [], None
        while True:
            page = (shells.get_all_asset_administration_shells(limit=4, cursor=cursor)
                    if cursor else shells.get_all_asset_administration_shells(limit=4))
            ids += [str(s.id) for s in page.result]
            cursor = page.paging_metadata.cursor if page.paging_metadata else None
            if not cursor:
                break
        equal(ids, [s["id"] for s in SHELLS])

    c.check("shells, 4 per page", paged_shells)
    c.check("a shell", lambda: equal(
        shells.get_asset_administration_shell_by_id(b64(SHELL["id"])).id_short,
        SHELL["idShort"]))
    c.check("a shell's submodel references", lambda: equal(
        [r.key[0].value for r in shells.get_all_submodel_references_aas_repository(
            b64(SHELL["id"])).result], SHELL_SUBMODELS))
    c.check("submodels", lambda: equal(
        len(sms.get_all_submodels(limit=1000).result), len(SUBMODELS)))
    c.check("a submodel", lambda: equal(str(sms.get_submodel_by_id(b64(SM)).id), SM))
    c.check("an element by path", lambda: equal(
        sms.get_submodel_element_by_path_submodel_repo(b64(SM), PATH).value,
        _typed(ELEMENT)))
    c.check("an element by list index", lambda: equal(
        sms.get_submodel_element_by_path_submodel_repo(b64(LIST_SM), LIST_PATH).id_short,
        LIST_ELEMENT["idShort"]))
    c.check("an element's $value", lambda: equal(
        sms.get_submodel_element_by_path_value_only_submodel_repo(b64(SM), PATH),
        ELEMENT_VALUE))
    c.known_bug("a submodel's $metadata", lambda: sms.get_submodel_by_id_metadata(b64(SM)),
                r"ValueError: Invalid value for `model_type`",
                "its generated SubmodelMetadata resets model_type to None in a base class")
    c.known_bug("an element's $metadata", lambda:
                sms.get_submodel_element_by_path_metadata_submodel_repo(b64(SM), PATH),
                r"ValueError: Invalid value for `model_type`",
                "the same generated-inheritance bug")
    c.check("$metadata read without its models", lambda: equal(json.loads(
        sms.get_submodel_by_id_metadata(b64(SM), _preload_content=False).data)["id"], SM))

    def submodel_value() -> None:
        equal(sms.get_submodel_by_id_value_only(b64(SM)), SM_VALUE)

    c.known_bug("a submodel's $value", submodel_value, r"submodel_elements",
                "it parses the OpenAPI SubmodelValue schema ({submodelElements: …}) where the "
                "spec's text and examples give {idShort: value}")
    c.check("$value read without its models", lambda: equal(json.loads(
        sms.get_submodel_by_id_value_only(b64(SM), _preload_content=False).data), SM_VALUE))

    def wrong_token() -> None:
        bad = apc.ApiClient(cfg, header_name="Authorization", header_value="Bearer wrong")
        try:
            apc.AssetAdministrationShellRepositoryAPIApi(bad).get_all_asset_administration_shells()
        except ApiException as exc:
            equal(exc.status, 401)
            return
        raise AssertionError("a wrong token was accepted")

    c.check("a wrong token is refused", wrong_token)
    return c.report()


def _first_key(reference: Any) -> str:
    if isinstance(reference, dict):
        return str(reference["keys"][0]["value"])
    return str(reference.key[0].value)


def _typed(element: dict[str, Any]) -> object:
    """The Python value basyx gives a Property of this JSON."""
    value, kind = element.get("value"), element.get("valueType", "xs:string")
    if kind in ("xs:int", "xs:integer", "xs:long", "xs:short", "xs:unsignedInt"):
        return int(value)
    if kind in ("xs:double", "xs:float", "xs:decimal"):
        return float(value)
    if kind == "xs:boolean":
        return value == "true"
    return value


# --- basyx-client --------------------------------------------------------------------------
def basyx_client() -> bool:
    from basyx_client import AASClient
    from basyx_client.auth import BearerAuth
    from basyx_client.encoding import encode_identifier
    from basyx_client.pagination import iterate_pages

    c = Client("basyx-client")
    client = AASClient(URL, auth=BearerAuth(TOKEN))
    c.check("shells, 4 per page", lambda: equal(
        [str(s.id) for s in iterate_pages(lambda n, cur: client.shells.list(limit=n, cursor=cur),
                                          page_size=4)], [s["id"] for s in SHELLS]))
    c.check("a shell", lambda: equal(client.shells.get(SHELL["id"]).id_short, SHELL["idShort"]))
    c.check("a shell's submodel references (as JSON: its decoder builds no References)",
            lambda: equal([_first_key(r) for r in client.shells.list_submodel_refs(SHELL["id"])],
                          SHELL_SUBMODELS))
    c.check("submodels, 20 per page", lambda: equal(len(list(iterate_pages(
        lambda n, cur: client.submodels.list(limit=n, cursor=cur), page_size=20))),
        len(SUBMODELS)))
    c.check("a submodel", lambda: equal(str(client.submodels.get(SM).id), SM))
    c.check("a submodel, level=core", lambda: equal(
        len(client.submodels.get(SM, level="core").submodel_element),
        len(SM_JSON.get("submodelElements", []))))
    c.check("a submodel's $value", lambda: equal(client.submodels.get_value(SM), SM_VALUE))
    c.check("a submodel's elements", lambda: equal(
        len(client.submodels.elements.list(SM).items), len(SM_JSON.get("submodelElements", []))))
    c.check("an element by path", lambda: equal(
        client.submodels.elements.get(SM, PATH).value, _typed(ELEMENT)))
    c.check("an element by list index", lambda: equal(
        client.submodels.elements.get(LIST_SM, LIST_PATH).id_short, LIST_ELEMENT["idShort"]))
    c.check("an element's $value", lambda: equal(
        client.submodels.elements.get_value(SM, PATH), ELEMENT_VALUE))

    def element_metadata() -> None:
        meta = client.submodels.elements.get_metadata(SM, PATH)
        equal((meta["idShort"], meta["modelType"], "value" in meta),
              (ELEMENT["idShort"], ELEMENT["modelType"], False))

    c.check("an element's $metadata", element_metadata)
    c.check("a submodel's $metadata", lambda: equal(client.submodels._request(
        "GET", f"/submodels/{encode_identifier(SM)}/$metadata")["id"], SM))
    c.check("concept descriptions", lambda: equal(len(list(iterate_pages(
        lambda n, cur: client.concept_descriptions.list(limit=n, cursor=cur), page_size=10))),
        len(CDS)))
    c.known_bug("asset information", lambda: client.shells.get_asset_info(
        SHELL["id"]).global_asset_id, r"'dict' object has no attribute 'global_asset_id'",
        "its strict decoder builds only objects with a modelType; AssetInformation has none")
    c.check("asset information as JSON", lambda: equal(client.shells._request(
        "GET", f"/shells/{encode_identifier(SHELL['id'])}/asset-information")["globalAssetId"],
        SHELL["assetInformation"]["globalAssetId"]))

    def wrong_token() -> None:
        from basyx_client.exceptions import UnauthorizedError

        try:
            AASClient(URL, auth=BearerAuth("wrong")).shells.list()
        except UnauthorizedError:
            return
        raise AssertionError("a wrong token was accepted")

    c.check("a wrong token is refused", wrong_token)
    return c.report()


# --- aas-http-client -----------------------------------------------------------------------
def aas_http_client() -> bool:
    import requests

    # its import asks PyPI for a newer version: answer for PyPI (no network here)
    this = importlib.metadata.version("aas-http-client")
    fake = unittest.mock.Mock(**{"json.return_value": {"info": {"version": this}}})
    with unittest.mock.patch.object(requests, "get", return_value=fake):
        from aas_http_client import SdkWrapper
        from aas_http_client.classes.client.aas_client import create_by_url

    c = Client("aas-http-client")
    client = create_by_url(base_url=URL, bearer_auth_token=TOKEN, encoded_ids=False)

    def paged_shells() -> None:
        ids: list[str] = []
        page = client.shells.get_all_asset_administration_shells(limit=4)
        while True:
            ids += [s["id"] for s in page["result"]]
            cursor = page["paging_metadata"].get("cursor")
            if not cursor:
                break
            page = client.shells.get_all_asset_administration_shells(limit=4, cursor=cursor)
        equal(ids, [s["id"] for s in SHELLS])

    c.check("shells, 4 per page", paged_shells)
    c.check("a shell", lambda: equal(
        client.shells.get_asset_administration_shell_by_id(SHELL["id"])["idShort"],
        SHELL["idShort"]))
    c.check("a shell's submodel through it", lambda: equal(
        client.shells.get_submodel_by_id_aas_repository(SHELL["id"], SHELL_SUBMODELS[0])["id"],
        SHELL_SUBMODELS[0]))
    c.check("submodels", lambda: equal(
        len(client.submodels.get_all_submodels(limit=1000)["result"]), len(SUBMODELS)))
    c.check("a submodel, level=core", lambda: equal(
        client.submodels.get_submodel_by_id(SM, level="core")["id"], SM))
    c.check("a submodel's elements", lambda: equal(
        len(client.submodels.get_all_submodel_elements_submodel_repository(SM)["result"]),
        len(SM_JSON.get("submodelElements", []))))
    c.check("an element by path", lambda: equal(
        client.submodels.get_submodel_element_by_path_submodel_repo(SM, PATH), ELEMENT))
    c.check("an element's $value", lambda: equal(
        client.submodels.get_submodel_element_by_path_value_only_submodel_repo(SM, PATH),
        ELEMENT_VALUE))
    c.check("a submodel's $value", lambda: equal(
        client.submodels.get_submodel_by_id_value_only(SM), SM_VALUE))

    def submodel_metadata() -> None:
        meta = client.submodels.get_submodel_by_id_metadata(SM)
        equal((meta["id"], "submodelElements" in meta), (SM, False))

    c.check("a submodel's $metadata", submodel_metadata)
    wrapper = SdkWrapper({"BaseUrl": URL, "EncodedIds": False}, bearer_auth_token=TOKEN)
    c.check("basyx objects (SdkWrapper)", lambda: equal(
        wrapper.get_submodel_element_by_path_submodel_repo(SM, PATH).value, _typed(ELEMENT)))

    def wrong_token() -> None:
        from aas_http_client.classes.client.aas_client import AASConnectionError  # type: ignore

        try:
            create_by_url(base_url=URL, bearer_auth_token="wrong", encoded_ids=False,
                          connection_time_out=2)
        except AASConnectionError:
            return
        raise AssertionError("a wrong token was accepted")

    c.check("a wrong token is refused", wrong_token)
    return c.report()


# --- basyx-registry-client -----------------------------------------------------------------
def basyx_registry_client() -> bool:
    from basyx_registry_client import (
        AssetAdministrationShellDescriptor,
        RegistryClient,
        SubmodelDescriptor,
    )

    c = Client("basyx-registry-client")
    registry = RegistryClient(URL, headers={"Authorization": f"Bearer {TOKEN}"})
    c.check("the registry read profiles", lambda: equal(
        {p for p in registry.get_description().profiles if "Registry" in p},
        {"https://admin-shell.io/aas/API/3/0/AssetAdministrationShellRegistryServiceSpecification"
         "/SSP-002", "https://admin-shell.io/aas/API/3/0/SubmodelRegistryServiceSpecification"
         "/SSP-002"}))
    version_bug = ("its ProtocolInformation wants endpointProtocolVersion as a string; the "
                   "API 3.0 schema defines an array of strings")
    c.known_bug("shell descriptors", lambda: list(registry.iter_shell_descriptors()),
                r"endpointProtocolVersion.*valid string", version_bug)
    c.known_bug("submodel descriptors", lambda: list(registry.iter_submodel_descriptors()),
                r"endpointProtocolVersion.*valid string", version_bug)
    # the rest of each descriptor, with the version as the string the client wants
    shell_descriptors = [_as_strings(d) for d in every("/shell-descriptors")]
    sm_descriptors = [_as_strings(d) for d in every("/submodel-descriptors")]

    def shell_descriptors_fit() -> None:
        models = [AssetAdministrationShellDescriptor.model_validate(d) for d in shell_descriptors]
        equal([m.id for m in models], [s["id"] for s in SHELLS])
        for m in models:
            href = next(e.protocol_information.href for e in m.endpoints
                        if e.interface == "AAS-3.0")
            equal(raw.get(href).json()["id"], m.id)

    def sm_descriptors_fit() -> None:
        models = [SubmodelDescriptor.model_validate(d) for d in sm_descriptors]
        equal(sorted(m.id for m in models), sorted(s["id"] for s in SUBMODELS))
        for m in models[:10]:
            equal(raw.get(m.endpoints[0].protocol_information.href).json()["id"], m.id)

    c.check("shell descriptors fit its models and lead to the shells", shell_descriptors_fit)
    c.check("submodel descriptors fit its models and lead to the submodels",
            sm_descriptors_fit)
    return c.report()


def _as_strings(descriptor: dict[str, Any]) -> dict[str, Any]:
    text = json.dumps(descriptor)
    return json.loads(re.sub(r'"endpointProtocolVersion": \[("[^"]*")\]',
                             r'"endpointProtocolVersion": \1', text))


if __name__ == "__main__":
    results = [aas_python_http_client(), basyx_client(), aas_http_client(),
               basyx_registry_client()]
    raise SystemExit(0 if all(results) else 1)

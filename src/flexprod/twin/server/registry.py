"""The AAS Registry and Submodel Registry read interfaces (IDTA 01002 3.0, SSP-002 each).

BaSyx deployments and their clients start from a registry: it lists a descriptor per shell
and per submodel, whose endpoints say where the repository serves it. Ours describes the
shells and submodels of this server; the endpoints are this server's own repository URLs as
the client reached it (the Host header, checked by the guard, and the path prefix), so a
client that found the registry can follow them.
"""

from __future__ import annotations

from typing import Annotated, Any

from basyx.aas import model
from fastapi import APIRouter, Query, Request

from flexprod.errors import TwinRequestError
from flexprod.twin.ids import b64url_decode, b64url_encode
from flexprod.twin.server import serialize as ser
from flexprod.twin.server.paging import paged
from flexprod.twin.server.store import TwinStore

__all__ = ["REGISTRY_PROFILES", "registry_router", "shell_descriptor", "submodel_descriptor"]

_SSP = "https://admin-shell.io/aas/API/3/0/"
REGISTRY_PROFILES = [
    _SSP + "AssetAdministrationShellRegistryServiceSpecification/SSP-002",
    _SSP + "SubmodelRegistryServiceSpecification/SSP-002",
]
AAS_INTERFACE = "AAS-3.0"
SUBMODEL_INTERFACE = "SUBMODEL-3.0"
_ASSET_KINDS = ("Instance", "Type", "NotApplicable")
# the descriptor keys taken over from the object itself (IDTA 01002 3.0 §12.2 Descriptor)
_SHELL_KEYS = ("description", "displayName", "extensions", "administration", "idShort", "id")
_ASSET_KEYS = ("assetKind", "assetType", "globalAssetId", "specificAssetIds")
_SUBMODEL_KEYS = ("description", "displayName", "extensions", "administration", "idShort",
                  "id", "semanticId", "supplementalSemanticIds")

AssetKindQ = Annotated[str | None, Query(alias="assetKind")]
AssetTypeQ = Annotated[str | None, Query(alias="assetType")]


def _endpoint(interface: str, href: str) -> dict[str, Any]:
    return {"interface": interface,
            "protocolInformation": {"href": href, "endpointProtocol": "HTTP",
                                    "endpointProtocolVersion": ["1.1"]}}


def submodel_descriptor(submodel: model.Submodel, repository_url: str) -> dict[str, Any]:
    """The descriptor of a submodel served at ``repository_url``/submodels/{id}."""
    data = ser.to_json(submodel)
    descriptor = {k: data[k] for k in _SUBMODEL_KEYS if k in data}
    descriptor["endpoints"] = [_endpoint(
        SUBMODEL_INTERFACE, f"{repository_url}/submodels/{b64url_encode(str(submodel.id))}")]
    return descriptor


def shell_descriptor(store: TwinStore, shell: model.AssetAdministrationShell,
                     repository_url: str) -> dict[str, Any]:
    """The descriptor of a shell and of each of its submodels, served at ``repository_url``."""
    data = ser.to_json(shell)
    asset = data.get("assetInformation", {})
    descriptor = {k: data[k] for k in _SHELL_KEYS if k in data}
    descriptor.update({k: asset[k] for k in _ASSET_KEYS if k in asset})
    descriptor["endpoints"] = [_endpoint(
        AAS_INTERFACE, f"{repository_url}/shells/{b64url_encode(str(shell.id))}")]
    submodels = [submodel_descriptor(store.submodel(i), repository_url)
                 for i in store.submodel_ids(str(shell.id))]
    if submodels:
        descriptor["submodelDescriptors"] = submodels
    return descriptor


def registry_router(repository_prefix: str) -> APIRouter:
    """The registry routes; the repository they point at is under ``repository_prefix``."""
    router = APIRouter(tags=["registry"])

    def store_of(request: Request) -> TwinStore:
        store: TwinStore = request.app.state.store
        return store

    def repository_url(request: Request) -> str:
        return str(request.base_url).rstrip("/") + repository_prefix

    @router.get("/shell-descriptors")
    def get_shell_descriptors(request: Request, limit: str | None = None,
                              cursor: str | None = None, asset_kind: AssetKindQ = None,
                              asset_type: AssetTypeQ = None) -> dict[str, Any]:
        store = store_of(request)
        shells = _filtered(store.shells, asset_kind, asset_type)
        page = paged(shells, limit, cursor)
        page["result"] = [shell_descriptor(store, s, repository_url(request))
                          for s in page["result"]]
        return page

    @router.get("/shell-descriptors/{aas_id}")
    def get_shell_descriptor(request: Request, aas_id: str) -> dict[str, Any]:
        store = store_of(request)
        return shell_descriptor(store, store.shell(b64url_decode(aas_id)),
                                repository_url(request))

    @router.get("/shell-descriptors/{aas_id}/submodel-descriptors")
    def get_shell_submodel_descriptors(request: Request, aas_id: str, limit: str | None = None,
                                       cursor: str | None = None) -> dict[str, Any]:
        store = store_of(request)
        page = paged(store.submodel_ids(b64url_decode(aas_id)), limit, cursor)
        page["result"] = [submodel_descriptor(store.submodel(i), repository_url(request))
                          for i in page["result"]]
        return page

    @router.get("/shell-descriptors/{aas_id}/submodel-descriptors/{submodel_id}")
    def get_shell_submodel_descriptor(request: Request, aas_id: str,
                                      submodel_id: str) -> dict[str, Any]:
        sm = store_of(request).shell_submodel(b64url_decode(aas_id), b64url_decode(submodel_id))
        return submodel_descriptor(sm, repository_url(request))

    @router.get("/submodel-descriptors")
    def get_submodel_descriptors(request: Request, limit: str | None = None,
                                 cursor: str | None = None) -> dict[str, Any]:
        page = paged(store_of(request).submodels, limit, cursor)
        page["result"] = [submodel_descriptor(s, repository_url(request))
                          for s in page["result"]]
        return page

    @router.get("/submodel-descriptors/{submodel_id}")
    def get_submodel_descriptor(request: Request, submodel_id: str) -> dict[str, Any]:
        sm = store_of(request).submodel(b64url_decode(submodel_id))
        return submodel_descriptor(sm, repository_url(request))

    return router


def _filtered(shells: list[model.AssetAdministrationShell], asset_kind: str | None,
              asset_type: str | None) -> list[model.AssetAdministrationShell]:
    """``assetKind`` (a name) and ``assetType`` (base64url-encoded) as the spec defines them."""
    if asset_kind is not None:
        if asset_kind not in _ASSET_KINDS:
            raise TwinRequestError(
                f"assetKind must be one of {', '.join(_ASSET_KINDS)}, not {asset_kind[:50]!r}")
        kind = {"Instance": model.AssetKind.INSTANCE, "Type": model.AssetKind.TYPE,
                "NotApplicable": model.AssetKind.NOT_APPLICABLE}[asset_kind]
        shells = [s for s in shells if s.asset_information.asset_kind == kind]
    if asset_type is not None:
        wanted = b64url_decode(asset_type)
        shells = [s for s in shells if s.asset_information.asset_type == wanted]
    return shells

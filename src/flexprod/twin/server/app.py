"""The AAS HTTP/REST API v3.0 (IDTA 01002) over a :class:`TwinStore`, on FastAPI.

Profiles: AAS Repository and Submodel Repository read profiles (SSP-002), the AAS Registry
and Submodel Registry read profiles (SSP-002, :mod:`.registry`), concept descriptions,
serialization, and synchronous invocation of Operations (delegated to the plant's control
services). Ids in paths are base64url-encoded; lists are paged with
``limit``/``cursor``; errors are the spec's Result bodies (see :mod:`.errors`).

Where the spec leaves room, this server decides:
- read-only: every write method answers 405 with a Result body; invoke is the exception.
- ``$value`` of a single Property is a JSON primitive (API schema ``PropertyValue``); lists of
  values are ``[{idShort: value}]``; Capability and Operation have no value (400).
- ``$metadata`` is not defined for Capability and Operation (400), as aas-test-engines expects.
- ``$path`` includes the requested element itself, paths are relative to the submodel
  (aas-specs-api#155); paging applies to the list of paths.
- ``level=core``: the resource with its direct children, whose own children are left out.
- invoke: a control service that refuses or cannot be reached gives an OperationResult with
  ``executionState: Failed`` and the reason in ``messages`` (HTTP 200: the operation ran).
- the twin holds no thumbnails or attachments (404); a File's value is the document's URL.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Annotated, Any

import httpx
from basyx.aas import model
from fastapi import APIRouter, Depends, FastAPI, Query, Request
from fastapi.responses import JSONResponse, RedirectResponse, Response

from flexprod.errors import TwinNotFoundError, TwinRequestError
from flexprod.security.guard import AccessConfig, install_guard, token_of
from flexprod.security.policies import aas_policy
from flexprod.twin import encoding
from flexprod.twin.ids import b64url_decode
from flexprod.twin.server import serialize as ser
from flexprod.twin.server.errors import RESULT_RESPONSES, install_error_handlers, result_body
from flexprod.twin.server.invoke import invoke_operation, parse_arguments, parse_value_arguments
from flexprod.twin.server.methods import HeadAndOptions
from flexprod.twin.server.paging import paged
from flexprod.twin.server.registry import REGISTRY_PROFILES, registry_router
from flexprod.twin.server.store import TwinStore
from flexprod.webdocs import create_app_with_offline_docs

__all__ = ["PROFILES", "create_aas_app"]

_SSP = "https://admin-shell.io/aas/API/3/0/"
#: only profiles API 3.0 defines (it has no read profile of the concept description
#: repository: clients generated from the IDTA spec refuse an unknown one)
PROFILES = [
    _SSP + "AssetAdministrationShellRepositoryServiceSpecification/SSP-002",
    _SSP + "SubmodelRepositoryServiceSpecification/SSP-002",
    *REGISTRY_PROFILES,
]
#: what ``/serialization`` can answer in (others: 406)
# IDTA 01002 3.0 §11.3: the environment as JSON, XML or an AASX package
_AASX = "application/asset-administration-shell-package+xml"
_SERIALIZATION_TYPES = ("application/json", "application/xml", _AASX)
#: the spec's answer for an operation a server does not offer
_NOT_IMPLEMENTED: dict[int | str, dict[str, Any]] = {
    501: {"description": "not implemented: this server invokes synchronously only"}}


# --- query parameters ------------------------------------------------------------------------


def _choice(name: str, value: str | None, allowed: tuple[str, ...]) -> str | None:
    if value is not None and value not in allowed:
        raise TwinRequestError(f"{name} must be one of {', '.join(allowed)}, not {value!r}")
    return value


def _modifiers(level: str | None, extent: str | None) -> tuple[str | None, str | None]:
    """The ``level`` and ``extent`` serialization modifiers, checked (400 if unknown)."""
    return (_choice("level", level, ("core", "deep")),
            _choice("extent", extent, ("withBlobValue", "withoutBlobValue")))


def _bool(name: str, value: str | None) -> bool | None:
    if value is None:
        return None
    if value.lower() in ("true", "false"):
        return value.lower() == "true"
    raise TwinRequestError(f"{name} must be true or false, not {value!r}")


def _id(encoded: str) -> str:
    return b64url_decode(encoded)


def current_submodel(request: Request, submodel_id: str) -> model.Submodel:
    """The submodel a request is about, directly or through a shell (then it must be there).

    ``submodel_id`` is a parameter (not only read from the path) so that the OpenAPI
    description declares it; ``aas_id`` is declared by :func:`shell_in_path`.
    """
    store: TwinStore = request.app.state.store
    sm_id = _id(submodel_id)
    if "aas_id" in request.path_params:
        return store.shell_submodel(_id(request.path_params["aas_id"]), sm_id)
    return store.submodel(sm_id)


def shell_in_path(request: Request, aas_id: str) -> None:
    """The shell of ``/shells/{aas_id}/submodels/...``: declared in OpenAPI, 404 if unknown."""
    store: TwinStore = request.app.state.store
    store.shell(_id(aas_id))


SubmodelDep = Annotated[model.Submodel, Depends(current_submodel)]
ArgumentParser = Callable[[model.Operation, Any], dict[str, Any]]
IdShortQ = Annotated[str | None, Query(alias="idShort")]
AssetIdsQ = Annotated[list[str] | None, Query(alias="assetIds")]
SemanticIdQ = Annotated[str | None, Query(alias="semanticId")]
AasIdsQ = Annotated[list[str] | None, Query(alias="aasIds")]
SubmodelIdsQ = Annotated[list[str] | None, Query(alias="submodelIds")]
IncludeCdsQ = Annotated[str | None, Query(alias="includeConceptDescriptions")]
IsCaseOfQ = Annotated[str | None, Query(alias="isCaseOf")]
DataSpecQ = Annotated[str | None, Query(alias="dataSpecificationRef")]


# --- the app ---------------------------------------------------------------------------------


def create_aas_app(store: TwinStore, *, prefix: str = "",
                   control_transport: httpx.AsyncBaseTransport | None = None,
                   invoke_timeout: float = 30.0, title: str = "flexprod AAS server",
                   access: AccessConfig | None = None,
                   control_auth: httpx.Auth | None = None) -> FastAPI:
    """An AAS API v3.0 server over ``store``; routes under ``prefix`` (default: none).

    ``control_transport`` lets tests route delegated invocations to an in-process service;
    ``control_auth`` is the token it invokes them with. ``access``: who may call (reads may
    be anonymous, ``invoke`` needs an operator; see :mod:`flexprod.security`).
    """
    # every 4xx answer is the spec's Result (this also replaces FastAPI's default 422 schema:
    # validation errors are answered with 400, see .errors)
    app = create_app_with_offline_docs(title=title, version="3.0", responses=RESULT_RESPONSES)
    app.state.store = store
    install_error_handlers(app)
    app.add_middleware(HeadAndOptions)
    install_guard(app, access, aas_policy, error_body=_guard_error)
    base = "/" + prefix.strip("/") if prefix.strip("/") else ""
    root = APIRouter()
    sub = APIRouter()

    def shell_json(shell: model.AssetAdministrationShell) -> dict[str, Any]:
        data = ser.to_json(shell)
        order = store.submodel_ids(shell.id)
        refs = {r["keys"][0]["value"]: r for r in data.get("submodels", [])}
        if refs:
            data["submodels"] = [refs[i] for i in order if i in refs]
        return data

    # what this server is, description, serialization ------------------------------------
    @root.get("/", include_in_schema=False)
    def index(request: Request) -> Response:
        """A browser goes to the API's documentation; a program gets where things are."""
        if "text/html" in request.headers.get("accept", ""):
            return RedirectResponse("/docs", status_code=303)
        return JSONResponse({"service": title, "api": "AAS API v3.0 (IDTA 01002)",
                             "profiles": PROFILES, "shells": f"{base}/shells",
                             "submodels": f"{base}/submodels",
                             "shell_descriptors": f"{base}/shell-descriptors",
                             "serialization": f"{base}/serialization", "docs": "/docs"})

    @root.get("/description")
    def get_description() -> dict[str, Any]:
        return {"profiles": PROFILES}

    @root.get("/serialization")
    def serialization(
        request: Request, aas_ids: AasIdsQ = None, submodel_ids: SubmodelIdsQ = None,
        include_cds: IncludeCdsQ = None,
    ) -> Response:
        accepted = _accepted(request.headers.get("accept"))
        if accepted is None:
            return JSONResponse(result_body(406, "this server serializes the environment as "
                                            f"{', '.join(_SERIALIZATION_TYPES)} only"),
                                status_code=406)
        with_cds = _bool("includeConceptDescriptions", include_cds)
        shells = ([store.shell(_id(i)) for i in aas_ids] if aas_ids is not None
                  else store.shells)
        submodels = ([store.submodel(_id(i)) for i in submodel_ids]
                     if submodel_ids is not None else store.submodels)
        env: dict[str, Any] = {"assetAdministrationShells": [shell_json(s) for s in shells],
                               "submodels": [ser.to_json(s) for s in submodels]}
        if with_cds is not False:
            env["conceptDescriptions"] = [ser.to_json(c) for c in store.concept_descriptions]
        env = {key: items for key, items in env.items() if items}  # 3.0: no empty lists
        if accepted == "application/xml":
            return Response(encoding.xml_bytes(env), media_type="application/xml")
        if accepted == _AASX:
            return Response(encoding.aasx_bytes(env), media_type=_AASX, headers={
                "Content-Disposition": 'attachment; filename="environment.aasx"'})
        return JSONResponse(env)

    # shells ------------------------------------------------------------------------------
    def filtered_shells(id_short: str | None, asset_ids: list[str] | None
                        ) -> list[model.AssetAdministrationShell]:
        shells = store.shells
        if id_short is not None:
            shells = [s for s in shells if s.id_short == id_short]
        for encoded in asset_ids or []:
            bad = TwinRequestError(
                f"assetIds: {encoded[:100]!r} is not a base64url-encoded SpecificAssetId")
            try:
                wanted = json.loads(b64url_decode(encoded))
            except (ValueError, RecursionError):  # RecursionError: "[" * 3000
                raise bad from None
            if not isinstance(wanted, dict) or not {"name", "value"} <= set(wanted):
                raise bad
            shells = [s for s in shells
                      if _has_asset_id(s, str(wanted["name"]), str(wanted["value"]))]
        return shells

    @root.get("/shells")
    def get_shells(limit: str | None = None, cursor: str | None = None,
                   id_short: IdShortQ = None,
                   asset_ids: AssetIdsQ = None) -> dict[str, Any]:
        page = paged(filtered_shells(id_short, asset_ids), limit, cursor)
        page["result"] = [shell_json(s) for s in page["result"]]
        return page

    @root.get("/shells/$reference")
    def get_shell_refs(limit: str | None = None, cursor: str | None = None,
                       id_short: IdShortQ = None,
                       asset_ids: AssetIdsQ = None
                       ) -> dict[str, Any]:
        page = paged(filtered_shells(id_short, asset_ids), limit, cursor)
        page["result"] = [ser.reference(s) for s in page["result"]]
        return page

    @root.get("/shells/{aas_id}")
    def get_shell(aas_id: str) -> dict[str, Any]:
        return shell_json(store.shell(_id(aas_id)))

    @root.get("/shells/{aas_id}/$reference")
    def get_shell_ref(aas_id: str) -> Any:
        return ser.reference(store.shell(_id(aas_id)))

    @root.get("/shells/{aas_id}/asset-information")
    def get_asset_information(aas_id: str) -> Any:
        return ser.to_json(store.shell(_id(aas_id)).asset_information)

    @root.get("/shells/{aas_id}/asset-information/thumbnail")
    def get_thumbnail(aas_id: str) -> Any:
        store.shell(_id(aas_id))
        raise TwinNotFoundError("the shell has no thumbnail")

    @root.get("/shells/{aas_id}/submodel-refs")
    def get_submodel_refs(aas_id: str, limit: str | None = None, cursor: str | None = None
                          ) -> dict[str, Any]:
        ids = store.submodel_ids(_id(aas_id))
        page = paged(ids, limit, cursor)
        page["result"] = [ser.reference(store.submodel(i)) for i in page["result"]]
        return page

    # submodels (repository) -----------------------------------------------------------------
    def filtered_submodels(id_short: str | None, semantic_id: str | None) -> list[model.Submodel]:
        sms = store.submodels
        if id_short is not None:
            sms = [s for s in sms if s.id_short == id_short]
        if semantic_id is not None:
            wanted = _id(semantic_id)
            sms = [s for s in sms if s.semantic_id is not None
                   and any(k.value == wanted for k in s.semantic_id.key)]
        return sms

    def submodel_list(kind: str) -> Callable[..., Any]:
        def handler(limit: str | None = None, cursor: str | None = None,
                    id_short: IdShortQ = None,
                    semantic_id: SemanticIdQ = None,
                    level: str | None = None, extent: str | None = None) -> dict[str, Any]:
            level, extent = _modifiers(level, extent)
            sms = filtered_submodels(id_short, semantic_id)
            if kind == "$path":
                # paging applies to the result list: here the idShort paths of all submodels
                paths = [p for sm in sms for p in ser.element_paths(sm, "", level)]
                return paged(paths, limit, cursor)
            page = paged(sms, limit, cursor)
            page["result"] = [_submodel_form(kind, s, level, extent) for s in page["result"]]
            return page
        return handler

    for kind, suffix in (("", ""), ("$metadata", "/$metadata"), ("$value", "/$value"),
                         ("$reference", "/$reference"), ("$path", "/$path")):
        root.add_api_route("/submodels" + suffix, submodel_list(kind), methods=["GET"])

    # one submodel: under /submodels/{id} and under /shells/{aas}/submodels/{id} -------------
    def submodel_form(kind: str) -> Callable[..., Any]:
        def handler(sm: SubmodelDep, level: str | None = None,
                    extent: str | None = None) -> Any:
            level, extent = _modifiers(level, extent)
            return _submodel_form(kind, sm, level, extent)
        return handler

    for kind, suffix in (("", ""), ("$metadata", "/$metadata"), ("$value", "/$value"),
                         ("$reference", "/$reference"), ("$path", "/$path")):
        sub.add_api_route(suffix or "/", submodel_form(kind), methods=["GET"])
        if not suffix:
            sub.add_api_route("", submodel_form(kind), methods=["GET"])

    def elements_list(kind: str) -> Callable[..., Any]:
        def handler(sm: SubmodelDep, limit: str | None = None,
                    cursor: str | None = None, level: str | None = None,
                    extent: str | None = None) -> dict[str, Any]:
            level, extent = _modifiers(level, extent)
            if kind == "$path":  # paging applies to the list of paths
                return paged(ser.element_paths(sm, "", level), limit, cursor)
            elements = list(sm.submodel_element)
            if kind in ("$metadata", "$value"):  # not defined for Capability and Operation
                elements = [e for e in elements
                            if not isinstance(e, model.Capability | model.Operation)]
            page = paged(elements, limit, cursor)
            result: list[Any] = []
            for e in page["result"]:
                if kind == "$value":
                    result.append({str(e.id_short): ser.value_only(e, level, extent, 1)})
                else:
                    result.append(_element_form(kind, e, level, extent, is_list_item=True))
            page["result"] = result
            return page
        return handler

    for kind, suffix in (("", ""), ("$metadata", "/$metadata"), ("$value", "/$value"),
                         ("$reference", "/$reference"), ("$path", "/$path")):
        sub.add_api_route("/submodel-elements" + suffix, elements_list(kind), methods=["GET"])

    def element_form(kind: str) -> Callable[..., Any]:
        def handler(path: str, sm: SubmodelDep,
                    level: str | None = None, extent: str | None = None) -> Any:
            level, extent = _modifiers(level, extent)
            return _element_form(kind, store.element(sm, path), level, extent, path=path)
        return handler

    for kind, suffix in (("", ""), ("$metadata", "/$metadata"), ("$value", "/$value"),
                         ("$reference", "/$reference"), ("$path", "/$path")):
        sub.add_api_route("/submodel-elements/{path}" + suffix, element_form(kind),
                          methods=["GET"])

    @sub.get("/submodel-elements/{path}/attachment")
    def get_attachment(path: str, sm: SubmodelDep) -> Any:
        element = store.element(sm, path)
        if not isinstance(element, model.File | model.Blob):
            raise TwinRequestError(f"{path!r} is a {type(element).__name__}, not a File or Blob")
        raise TwinNotFoundError(
            f"{path!r}: the server holds no attachment"
            + (f"; the file is at {element.value}" if isinstance(element, model.File)
               and element.value else ""))

    def operation_at(sm: model.Submodel, path: str) -> model.Operation:
        element = store.element(sm, path)
        if not isinstance(element, model.Operation):
            raise TwinRequestError(f"{path!r} is a {type(element).__name__}, not an Operation")
        return element

    async def read_body(request: Request) -> Any:
        try:
            return json.loads(await request.body() or b"{}")
        except ValueError as exc:
            raise TwinRequestError(f"the body is not JSON: {exc}") from exc

    async def run_operation(path: str, request: Request, sm: model.Submodel,
                            parse: ArgumentParser) -> tuple[bool, str, list[dict[str, Any]]]:
        """Read the arguments (full or value-only form) and delegate to the control service."""
        op = operation_at(sm, path)
        params = parse(op, await read_body(request))
        return await invoke_operation(op, params, transport=control_transport,
                                      timeout=invoke_timeout, auth=control_auth,
                                      caller_token=token_of(request))

    @sub.post("/submodel-elements/{path}/invoke")
    async def invoke(path: str, request: Request,
                     sm: SubmodelDep) -> dict[str, Any]:
        ok, text, messages = await run_operation(path, request, sm, parse_arguments)
        outputs = [model.Property("Success", model.datatypes.Boolean, ok),
                   model.Property("Response", model.datatypes.String, text or None)]
        return {"executionState": "Completed" if ok else "Failed", "success": ok,
                "messages": messages,
                "outputArguments": [{"value": ser.to_json(o)} for o in outputs]}

    @sub.post("/submodel-elements/{path}/invoke-async", responses=_NOT_IMPLEMENTED)
    @sub.post("/submodel-elements/{path}/invoke-async/$value", responses=_NOT_IMPLEMENTED)
    async def invoke_async(path: str, sm: SubmodelDep) -> JSONResponse:
        operation_at(sm, path)  # an unknown element is still a 404
        return JSONResponse(result_body(501, "asynchronous invocation is not implemented: "
                                        "use .../invoke (it waits for the result)"),
                            status_code=501)

    @sub.post("/submodel-elements/{path}/invoke/$value")
    async def invoke_value(path: str, request: Request,
                           sm: SubmodelDep) -> dict[str, Any]:
        ok, text, messages = await run_operation(path, request, sm, parse_value_arguments)
        return {"executionState": "Completed" if ok else "Failed", "success": ok,
                "messages": messages, "outputArguments": {"Success": ok, "Response": text}}

    # concept descriptions ---------------------------------------------------------------------
    @root.get("/concept-descriptions")
    def get_cds(limit: str | None = None, cursor: str | None = None,
                id_short: IdShortQ = None,
                is_case_of: IsCaseOfQ = None,
                data_spec: DataSpecQ = None
                ) -> dict[str, Any]:
        cds = store.concept_descriptions
        if id_short is not None:
            cds = [c for c in cds if c.id_short == id_short]
        if is_case_of is not None:
            wanted = _id(is_case_of)
            cds = [c for c in cds if any(k.value == wanted for r in c.is_case_of for k in r.key)]
        if data_spec is not None:
            _id(data_spec)
            cds = []  # none of ours carries an embedded data specification
        page = paged(cds, limit, cursor)
        page["result"] = [ser.to_json(c) for c in page["result"]]
        return page

    @root.get("/concept-descriptions/{cd_id}")
    def get_cd(cd_id: str) -> Any:
        return ser.to_json(store.concept_description(_id(cd_id)))

    # literal routes (/submodels/$metadata) before the parametrised ones (/submodels/{id})
    app.include_router(root, prefix=base)
    app.include_router(registry_router(base), prefix=base)
    app.include_router(sub, prefix=base + "/submodels/{submodel_id}")
    app.include_router(sub, prefix=base + "/shells/{aas_id}/submodels/{submodel_id}",
                       dependencies=[Depends(shell_in_path)])
    return app


def _accepted(accept: str | None) -> str | None:
    """The media type of ``_SERIALIZATION_TYPES`` an ``Accept`` header prefers, or None.

    The highest quality wins, then the order of the header; a wildcard means JSON.
    """
    if not accept:
        return _SERIALIZATION_TYPES[0]
    best: tuple[float, str] | None = None
    for part in accept.split(","):
        kind, *params = (p.strip() for p in part.split(";"))
        quality = _quality(params)
        kind = kind.lower()
        if kind in ("*/*", "application/*"):
            kind = _SERIALIZATION_TYPES[0]
        if kind in _SERIALIZATION_TYPES and quality > 0 and (best is None or quality > best[0]):
            best = (quality, kind)
    return best[1] if best else None


def _quality(params: list[str]) -> float:
    for param in params:
        name, _, value = param.partition("=")
        if name.strip().lower() == "q":
            try:
                return min(max(float(value), 0.0), 1.0)
            except ValueError:
                return 0.0
    return 1.0


def _guard_error(status: int, _kind: str, text: str, _where: str | None
                 ) -> tuple[int, dict[str, Any]]:
    """The guard's refusals as the spec's Result; a malformed body is a 400, as every other
    bad request of the AAS API."""
    status = 400 if status == 422 else status
    return status, result_body(status, text)


def _has_asset_id(shell: model.AssetAdministrationShell, name: str, value: str) -> bool:
    info = shell.asset_information
    if name == "globalAssetId":
        return info.global_asset_id == value
    return any(a.name == name and a.value == value for a in info.specific_asset_id)


def _submodel_form(kind: str, sm: model.Submodel, level: str | None, extent: str | None) -> Any:
    if kind == "$metadata":
        return ser.metadata(sm)
    if kind == "$value":
        return ser.value_only(sm, level, extent)
    if kind == "$reference":
        return ser.reference(sm)
    if kind == "$path":
        return ser.element_paths(sm, "", level)
    data = ser.to_json(sm)
    ser.apply_level(data, level)
    ser.apply_extent(data, extent)
    return data


def _element_form(kind: str, e: model.SubmodelElement, level: str | None, extent: str | None,
                  *, path: str | None = None, is_list_item: bool = False) -> Any:
    if kind == "$metadata":
        return ser.metadata(e)
    if kind == "$value":
        return ser.value_only(e, level, extent)
    if kind == "$reference":
        return ser.reference(e)
    if kind == "$path":
        if not isinstance(e, model.SubmodelElementCollection | model.SubmodelElementList
                          | model.Entity):
            raise TwinRequestError(f"$path is not defined for a {type(e).__name__}")
        own = path or str(e.id_short)
        return [own, *ser.element_paths(e, own, level)]
    data = ser.to_json(e)
    ser.apply_level(data, level, is_list_item=is_list_item)
    ser.apply_extent(data, extent)
    return data

"""Where a module is reached: IDTA 02017 Asset Interfaces Description (AID) and OPC UA URLs.

Every module shell carries an ``AssetInterfacesDescription`` submodel with one interface per
protocol it speaks: ``InterfaceHTTP`` (the REST control services) or ``InterfaceOPCUA`` (the
plant's OPC UA server, docs/opcua.md). Each interface has the AID's EndpointMetadata (``base``,
content type, security schemes) and InteractionMetadata: one *action* per functionality and
the *properties* ``status`` (and, over OPC UA, ``busy`` and ``last_error``), each with a
``forms`` entry whose ``href`` is relative to ``base``. The plant shell has one for the
plant-wide event log.

An OPC UA address is written the way AID's OPC UA binding writes it, as one URL:
``opc.tcp://host:port/path/?id=nsu=<namespace URI>;s=<node id>``. Naming the namespace by URI
(not by index) keeps the URL valid whatever index the server gives it. That URL is what the
twin's ``ControlUrl`` holds, what the verifier and the MES allow, and what the control hosts
check: an OPC UA address is checked like any REST URL.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal
from urllib.parse import parse_qs, quote, unquote, urlsplit

from basyx.aas import model

from flexprod.errors import TwinConnectionError
from flexprod.model.addresses import (
    PLANT_OBJECT,
    functionality_path,
    method_node,
    variable_node,
)
from flexprod.twin.ids import id_short_for
from flexprod.twin.values import child, children, prop, read_str

__all__ = [
    "AID_SUBMODEL",
    "OPCUA_SCHEME",
    "PROTOCOLS",
    "Affordance",
    "InterfaceKind",
    "InterfaceSpec",
    "ModuleInterface",
    "OpcUaAddress",
    "aid_submodel",
    "http_interface",
    "opcua_interface",
    "opcua_node_of",
    "opcua_url",
    "plant_interface",
    "read_interfaces",
]

OPCUA_SCHEME = "opc.tcp"
InterfaceKind = Literal["http", "opcua"]

_AID = "https://admin-shell.io/idta/AssetInterfacesDescription/1/0/"
AID_SUBMODEL = _AID + "Submodel"
_AID_INTERFACE = _AID + "Interface"
_AID_ENDPOINT = _AID + "EndpointMetadata"
_AID_INTERACTION = _AID + "InteractionMetadata"
_AID_PROPERTY = _AID + "PropertyDefinition"
_AID_KEY = _AID + "key"
_TD = "https://www.w3.org/2019/wot/td"
_HYPERMEDIA = "https://www.w3.org/2019/wot/hypermedia#"
_SEC = "https://www.w3.org/2019/wot/security#"
_UAV = "http://opcfoundation.org/UA/WoT-Binding/"
_HTTP = "http://www.w3.org/2011/http"
#: the AID's protocol ids (an interface's supplementalSemanticId besides the WoT Thing)
PROTOCOLS: dict[InterfaceKind, str] = {"http": _HTTP, "opcua": _UAV}
_IDSHORT: dict[InterfaceKind, str] = {"http": "InterfaceHTTP", "opcua": "InterfaceOPCUA"}


@dataclass(frozen=True)
class OpcUaAddress:
    """The plant's OPC UA server as the twin names it: its endpoint and namespace URI."""

    endpoint: str  # opc.tcp://host:port/flexprod/
    namespace_uri: str  # urn:flexprod:plant:{plant id}

    def url(self, node: str) -> str:
        """The address of the node with string id ``node`` in the plant's namespace."""
        return opcua_url(self.endpoint, self.namespace_uri, node)


def _endpoint_base(endpoint: str) -> str:
    return endpoint if endpoint.endswith("/") else endpoint + "/"


def opcua_url(endpoint: str, namespace_uri: str, node: str) -> str:
    """``endpoint`` + ``?id=nsu=…;s=…`` (AID Annex C: ``#`` and ``&`` percent-encoded)."""
    safe = ":/;=._-~"
    return (f"{_endpoint_base(endpoint)}?id=nsu={quote(namespace_uri, safe=safe)};"
            f"s={quote(node, safe=safe)}")


def opcua_node_of(url: str) -> tuple[str, str]:
    """(endpoint, node id text) of an OPC UA URL: ``opc.tcp://h:p/path/``, ``nsu=…;s=…``
    (or any node id form the URL carries: ``ns=2;s=…``, ``i=85``)."""
    parts = urlsplit(url)
    if parts.scheme.lower() != OPCUA_SCHEME or not parts.hostname:
        raise TwinConnectionError(f"{url!r} is not an opc.tcp:// address")
    ids = parse_qs(parts.query, keep_blank_values=True).get("id")
    if not ids or not ids[0]:
        raise TwinConnectionError(f"{url!r} names no node (…?id=<node id>)")
    endpoint = f"{parts.scheme}://{parts.netloc}{parts.path or '/'}"
    return endpoint, unquote(ids[0])


@dataclass(frozen=True)
class ModuleInterface:
    """One AID interface read back: its protocol, ``base`` and the absolute address of each
    action (a functionality) and property (``status`` …)."""

    kind: InterfaceKind
    base: str
    actions: dict[str, str] = field(default_factory=dict)
    properties: dict[str, str] = field(default_factory=dict)
    events: dict[str, str] = field(default_factory=dict)
    security: tuple[str, ...] = ()


# --- building --------------------------------------------------------------------------


def _ref(semantic: str) -> model.ExternalReference:
    return model.ExternalReference((model.Key(model.KeyTypes.GLOBAL_REFERENCE, semantic),))


def _smc(id_short: str | None, elements: Iterable[model.SubmodelElement], semantic: str,
         supplemental: Iterable[str] = ()) -> model.SubmodelElementCollection:
    return model.SubmodelElementCollection(
        id_short, value=list(elements), semantic_id=_ref(semantic),
        supplemental_semantic_id=[_ref(s) for s in supplemental])


def _str(id_short: str, value: str, semantic: str) -> model.Property:
    return prop(id_short, value, semantic=semantic, value_type=model.datatypes.String)


def _form(kind: InterfaceKind, href: str, method: str | None, browse_path: str | None
          ) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = [
        _str("href", href, _HYPERMEDIA + "hasTarget"),
        _str("contentType", "application/json", _HYPERMEDIA + "forContentType")]
    if kind == "http" and method is not None:
        elements.append(_str("htv_methodName", method, _HTTP + "#methodName"))
    if kind == "opcua" and browse_path is not None:
        elements.append(_str("uav_browsePath", browse_path, _UAV + "browsePath"))
    return _smc("forms", elements, _TD + "#hasForm")


@dataclass(frozen=True)
class Affordance:
    """One action, property or event of an interface: its name, ``href`` (relative to the
    base), a title, the HTTP method or the OPC UA browse path, and a JSON type (properties)."""

    name: str
    href: str
    title: str = ""
    method: str | None = None
    browse_path: str | None = None
    type: str | None = None


def _affordance(kind: InterfaceKind, a: Affordance, semantic: str,
                supplemental: Iterable[str] = ()) -> model.SubmodelElementCollection:
    elements: list[model.SubmodelElement] = []
    if id_short_for(a.name) != a.name:
        elements.append(_str("key", a.name, _AID_KEY))
    if a.title:
        elements.append(_str("title", a.title[:1023], _TD + "#title"))
    if a.type is not None:
        elements.append(_str("type", a.type, "https://www.w3.org/1999/02/22-rdf-syntax-ns#type"))
    elements.append(_form(kind, a.href, a.method, a.browse_path))
    return _smc(id_short_for(a.name), elements, semantic, supplemental)


def _security(kind: InterfaceKind, submodel_id: str) -> list[model.SubmodelElement]:
    """The security definitions (a bearer token over HTTP; over OPC UA no channel security
    and a UserName identity whose password is the token) and the list that applies them."""
    if kind == "http":
        schemes = [_smc("bearer_sc", [_str("scheme", "bearer", _SEC + "SecurityScheme"),
                                      _str("in", "header", _SEC + "in"),
                                      _str("name", "Authorization", _SEC + "name")],
                        _SEC + "BearerSecurityScheme")]
    else:
        schemes = [
            _smc("opcua_channel_sc", [
                _str("scheme", "uav_channelsec", _SEC + "SecurityScheme"),
                _str("uav_securityMode", "None", _UAV + "securityMode"),
                _str("uav_securityPolicy", "None", _UAV + "securityPolicy")],
                _UAV + "OPCUASecurityChannelScheme"),
            _smc("opcua_authentication_sc", [
                _str("scheme", "uav_authentication", _SEC + "SecurityScheme"),
                _str("uav_userIdentityToken", "UserName", _UAV + "userIdentityToken")],
                _UAV + "OPCUASecurityAuthenticationScheme")]
    path = (_IDSHORT[kind], "EndpointMetadata", "securityDefinitions")
    refs = [model.ReferenceElement(None, model.ModelReference(
        (model.Key(model.KeyTypes.SUBMODEL, submodel_id),
         *(model.Key(model.KeyTypes.SUBMODEL_ELEMENT_COLLECTION, p)
           for p in (*path, str(s.id_short)))),
        model.SubmodelElementCollection)) for s in schemes]
    return [model.SubmodelElementList("security", model.ReferenceElement, value=refs,
                                      semantic_id=_ref(_TD + "#hasSecurityConfiguration")),
            _smc("securityDefinitions", schemes, _TD + "#definesSecurityScheme")]


@dataclass(frozen=True)
class InterfaceSpec:
    """What one interface of an asset offers (the input of :func:`aid_submodel`)."""

    kind: InterfaceKind
    title: str
    base: str
    actions: list[Affordance] = field(default_factory=list)
    properties: list[Affordance] = field(default_factory=list)
    events: list[Affordance] = field(default_factory=list)


def _interface(spec: InterfaceSpec, submodel_id: str) -> model.SubmodelElementCollection:
    k = spec.kind
    endpoint = _smc("EndpointMetadata", [
        _str("base", spec.base, _TD + "#baseURI"),
        _str("contentType", "application/json", _HYPERMEDIA + "forContentType"),
        *_security(k, submodel_id)], _AID_ENDPOINT)
    groups: list[model.SubmodelElement] = []
    if spec.properties:
        groups.append(_smc("properties", [
            _affordance(k, a, _AID_PROPERTY, [_TD + "#name"]) for a in spec.properties],
            _TD + "#PropertyAffordance"))
    if spec.actions:
        groups.append(_smc("actions", [_affordance(k, a, _TD + "#ActionAffordance")
                                       for a in spec.actions], _TD + "#ActionAffordance"))
    if spec.events:
        groups.append(_smc("events", [_affordance(k, a, _TD + "#EventAffordance")
                                      for a in spec.events], _TD + "#EventAffordance"))
    interaction = _smc("InteractionMetadata", groups, _AID_INTERACTION,
                       [_TD + "#InteractionAffordance"])
    return _smc(_IDSHORT[k], [_str("title", spec.title[:1023], _TD + "#title"), endpoint,
                              interaction], _AID_INTERFACE, [_TD, PROTOCOLS[k]])


def aid_submodel(submodel_id: str, interfaces: list[InterfaceSpec]) -> model.Submodel:
    """The Asset Interfaces Description submodel with ``interfaces``."""
    return model.Submodel(submodel_id, id_short="AssetInterfacesDescription",
                          semantic_id=_ref(AID_SUBMODEL),
                          submodel_element=[_interface(i, submodel_id) for i in interfaces])


# --- reading ---------------------------------------------------------------------------


def _semantic(element: model.HasSemantics) -> str | None:
    ref = element.semantic_id
    return str(ref.key[0].value) if ref is not None and ref.key else None


def _kind_of(element: model.SubmodelElementCollection) -> InterfaceKind | None:
    ids = {str(r.key[0].value) for r in element.supplemental_semantic_id if r.key}
    for kind, protocol in PROTOCOLS.items():
        if protocol in ids or protocol.rstrip("/") in {i.rstrip("/") for i in ids}:
            return kind
    return None


def _resolve(base: str, href: str) -> str:
    """``href`` against ``base`` (AID: a full IRI stands alone, else it is relative)."""
    if "://" in href:
        return href
    if href.startswith("/?") or href.startswith("?"):
        return _endpoint_base(base) + href.lstrip("/")
    return base.rstrip("/") + "/" + href.lstrip("/")


def _hrefs(group: model.SubmodelElement | None, base: str) -> dict[str, str]:
    found: dict[str, str] = {}
    for a in children(group) if group is not None else []:
        forms = child(a, "forms")
        href = read_str(forms, "href", default=None) if forms is not None else None
        if href:
            found[read_str(a, "key", default=None) or str(a.id_short)] = _resolve(base, href)
    return found


def read_interfaces(sm: model.Submodel) -> dict[InterfaceKind, ModuleInterface]:
    """The interfaces of an AID submodel that flexprod can use (HTTP, OPC UA), by protocol."""
    result: dict[InterfaceKind, ModuleInterface] = {}
    for element in sm.submodel_element:
        if not isinstance(element, model.SubmodelElementCollection) \
                or _semantic(element) != _AID_INTERFACE:
            continue
        kind = _kind_of(element)
        endpoint = child(element, "EndpointMetadata")
        base = read_str(endpoint, "base", default=None) if endpoint is not None else None
        if kind is None or not base:
            continue
        interaction = child(element, "InteractionMetadata")
        security = child(endpoint, "securityDefinitions") if endpoint is not None else None
        result[kind] = ModuleInterface(
            kind, base,
            actions=_hrefs(child(interaction, "actions") if interaction else None, base),
            properties=_hrefs(child(interaction, "properties") if interaction else None, base),
            events=_hrefs(child(interaction, "events") if interaction else None, base),
            security=tuple(str(s.id_short) for s in children(security))
            if security is not None else ())
    return result


# --- flexprod's own interfaces -----------------------------------------------------------

def http_interface(control_url: str, module_id: str, functionalities: list[tuple[str, str]],
                   title: str) -> InterfaceSpec:
    """The REST control services of one module as an AID interface."""
    return InterfaceSpec(
        "http", title, control_url.rstrip("/") + "/",
        actions=[Affordance(name, functionality_path(module_id, name), text, method="POST")
                 for name, text in functionalities],
        properties=[Affordance("status", f"{module_id}/status", "The live status (JSON).",
                               method="GET", type="object")])


def opcua_interface(address: OpcUaAddress, module_id: str,
                    functionalities: list[tuple[str, str]], title: str) -> InterfaceSpec:
    """The module's object on the plant's OPC UA server as an AID interface."""
    def href(node: str) -> str:
        return _rel(address, node)

    return InterfaceSpec(
        "opcua", title, address.endpoint,
        actions=[Affordance(name, href(method_node(module_id, name)), text)
                 for name, text in functionalities],
        properties=[Affordance("status", href(variable_node(module_id, "status")),
                               "The live status (JSON text).", type="string"),
                    Affordance("busy", href(variable_node(module_id, "busy")),
                               "Whether the module is working.", type="boolean"),
                    Affordance("last_error", href(variable_node(module_id, "last_error")),
                               "Why the last refused call was refused (JSON text).",
                               type="string")],
        events=[Affordance("events", href(module_id), "The module's events (BaseEventType).")])


def plant_interface(control_url: str, address: OpcUaAddress | None, title: str
                    ) -> InterfaceSpec:
    """The plant-wide event log as an AID interface (REST, or the OPC UA ``plant`` object)."""
    if address is None:
        return InterfaceSpec("http", title, control_url.rstrip("/") + "/", properties=[
            Affordance("events", "events", "The plant's event log (JSON).", method="GET",
                       type="array")])
    return InterfaceSpec("opcua", title, address.endpoint, actions=[
        Affordance("events_since", _rel(address, method_node(PLANT_OBJECT, "events_since")),
                   "The plant's events after a sequence number (JSON or text).")],
        properties=[Affordance("last_seq", _rel(address, variable_node(PLANT_OBJECT, "last_seq")),
                               "The sequence number of the last event.", type="integer")])


def _rel(address: OpcUaAddress, node: str) -> str:
    """``?id=…``: a node's href relative to the endpoint. Without a leading ``/``: by the
    URI rules (RFC 3986 5.2) ``/?id=…`` would replace the endpoint's path (``/flexprod/``)."""
    return "?" + address.url(node).split("?", 1)[1]

"""The Asset Interfaces Description (IDTA 02017) in the twin: every module says where it is
reached, over REST or OPC UA, the reader brings it back, and it stays valid AAS 3.0."""

from __future__ import annotations

import json
from pathlib import Path

import aas_core3.jsonization as aas_json
import aas_core3.verification as aas_verify
import pytest
from basyx.aas import model

from flexprod.errors import TwinConnectionError
from flexprod.model import load_description
from flexprod.security.hosts import ControlHosts
from flexprod.twin.builder import TwinEnvironment, build_twin
from flexprod.twin.export import export_twin
from flexprod.twin.interfaces import AID_SUBMODEL, OpcUaAddress, opcua_node_of, opcua_url
from flexprod.twin.reader import find_plant_shell, read_plant
from flexprod.twin.view import TwinPlant, twin_from_description

CONTROL = "http://127.0.0.1:5010"
OPCUA = OpcUaAddress("opc.tcp://127.0.0.1:4840/flexprod/", "urn:flexprod:plant:ias_lab")


def _read(env: TwinEnvironment) -> TwinPlant:
    shells = {s.id: s for s in env.shells}
    submodels = {s.id: s for s in env.submodels}
    return read_plant(find_plant_shell(env.shells), shells.__getitem__, submodels.__getitem__)


def _aid(env: TwinEnvironment, module: str) -> model.Submodel:
    return next(sm for sm in env.submodels if sm.semantic_id is not None
                and sm.semantic_id.key[0].value == AID_SUBMODEL and f":{module}:" in sm.id)


def test_the_url_names_endpoint_and_node_and_parses_back() -> None:
    url = opcua_url("opc.tcp://10.0.0.5:4840/flexprod", "urn:flexprod:plant:x#1", "cnc_1.drill")
    assert url == "opc.tcp://10.0.0.5:4840/flexprod/?id=nsu=urn:flexprod:plant:x%231;s=cnc_1.drill"
    assert opcua_node_of(url) == ("opc.tcp://10.0.0.5:4840/flexprod/",
                                  "nsu=urn:flexprod:plant:x#1;s=cnc_1.drill")
    assert opcua_node_of("opc.tcp://h/?id=ns=2;i=7") == ("opc.tcp://h/", "ns=2;i=7")
    for bad in ("http://h/?id=ns=2;i=7", "opc.tcp://h:4840/flexprod/", "opc.tcp:///?id=i=1"):
        with pytest.raises(TwinConnectionError):
            opcua_node_of(bad)


def test_a_rest_twin_describes_each_module_s_http_interface() -> None:
    env = build_twin(load_description(), CONTROL)
    twin = _read(env)
    http = twin.interfaces["cnc_1"]["http"]
    assert http.base == CONTROL + "/" and http.security == ("bearer_sc",)
    assert http.actions["drill"] == twin.url("cnc_1", "drill")
    assert http.properties["status"] == twin.status_urls["cnc_1"]
    assert "opcua" not in twin.interfaces["cnc_1"]


def test_an_opcua_twin_addresses_every_functionality_over_opc_ua() -> None:
    desc = load_description()
    twin = _read(build_twin(desc, CONTROL, opcua=OPCUA))
    for m in desc.modules:
        ua = twin.interfaces[m.id]["opcua"]
        assert set(twin.interfaces[m.id]) == {"opcua"}
        assert ua.base == OPCUA.endpoint
        assert ua.security == ("opcua_channel_sc", "opcua_authentication_sc")
        for f in m.functionalities:
            assert twin.url(m.id, f.name) == ua.actions[f.name] == OPCUA.url(f"{m.id}.{f.name}")
        assert twin.status_urls[m.id] == ua.properties["status"] == OPCUA.url(f"{m.id}/status")
        assert ua.properties["last_error"] == OPCUA.url(f"{m.id}/last_error")
    assert twin.events_url == OPCUA.url("plant.events_since")
    assert twin.faults_url == CONTROL + "/faults"  # the simulator's service stays REST
    offline = twin_from_description(desc, CONTROL, opcua=OPCUA)
    assert offline.allowed_urls == twin.allowed_urls


def test_the_opcua_twin_is_valid_aas_with_the_aid_inside(tmp_path: Path) -> None:
    env = build_twin(load_description(), CONTROL, opcua=OPCUA)
    data = json.loads(export_twin(env, tmp_path / "twin.json", "json").read_text())
    environment = aas_json.environment_from_jsonable(data)
    assert [f"{e.path}: {e.cause}" for e in aas_verify.verify(environment)] == []
    aid = _aid(env, "cnc_1")
    interface = aid.get_referable("InterfaceOPCUA")
    assert isinstance(interface, model.SubmodelElementCollection)
    supplemental = {r.key[0].value for r in interface.supplemental_semantic_id}
    assert supplemental == {"https://www.w3.org/2019/wot/td",
                            "http://opcfoundation.org/UA/WoT-Binding/"}


def test_a_twin_with_addresses_only_in_its_aid_is_read_from_the_aid() -> None:
    env = build_twin(load_description(), CONTROL, opcua=OPCUA)
    for sm in env.submodels:
        if sm.id_short == "Functionalities":
            for func in sm.submodel_element:
                assert isinstance(func, model.SubmodelElementCollection)
                url = func.get_referable("ControlUrl")
                assert isinstance(url, model.Property)
                func.value.remove(url)
    twin = _read(env)
    assert twin.url("cnc_1", "drill") == OPCUA.url("cnc_1.drill")


def test_control_hosts_check_opc_tcp_addresses_like_rest_urls() -> None:
    twin = _read(build_twin(load_description(), CONTROL, opcua=OPCUA))
    assert twin.urls_outside(ControlHosts.of_urls([CONTROL, OPCUA.endpoint])) == []
    assert twin.urls_outside(ControlHosts.parse(["127.0.0.1"])) == []
    other_port = ControlHosts.of_urls([CONTROL, "opc.tcp://127.0.0.1:4841/"])
    assert len(twin.urls_outside(other_port)) == len(twin.allowed_urls) - 1  # faults stays
    assert not ControlHosts.parse(["127.0.0.1"]).allows("ftp://127.0.0.1/?id=i=1")


def test_every_form_resolves_by_the_uri_rules_to_its_node(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """A generic AID reader resolves ``href`` against ``base`` by RFC 3986: ``/?id=…`` (as it
    was) dropped the endpoint's path ``/flexprod/`` (found by an engineer's trial)."""
    import urllib.parse

    for table in ("uses_relative", "uses_netloc"):  # opc.tcp as the hierarchical URI it is
        monkeypatch.setattr(urllib.parse, table, [*getattr(urllib.parse, table), "opc.tcp"])
    env = build_twin(load_description(), CONTROL, opcua=OPCUA)
    resolved = 0
    for sm in env.submodels:
        if sm.semantic_id is None or sm.semantic_id.key[0].value != AID_SUBMODEL:
            continue
        for el in _walk(sm):
            if el.id_short == "href" and isinstance(el, model.Property):
                url = urllib.parse.urljoin(OPCUA.endpoint, str(el.value))
                assert url.startswith(OPCUA.endpoint + "?id=nsu="), (el.value, url)
                resolved += 1
    assert resolved > 30


def _walk(element: object) -> list[model.SubmodelElement]:
    out: list[model.SubmodelElement] = []
    children = getattr(element, "submodel_element", None)
    if isinstance(element, model.SubmodelElementCollection | model.SubmodelElementList):
        children = element.value
    for child in children or []:
        out += [child, *_walk(child)]
    return out

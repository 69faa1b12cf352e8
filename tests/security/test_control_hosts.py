"""Calls stay in the plant: a twin whose functionality URLs leave the plant's control hosts
is refused when it is read, naming the URL, whatever reads it (MES, planner, ``twin show``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from basyx.aas import model
from typer.testing import CliRunner

from flexprod.cli import app as cli
from flexprod.errors import SecurityError
from flexprod.model import load_description
from flexprod.security.hosts import ControlHosts
from flexprod.stack import ServerThread
from flexprod.twin.builder import DELEGATION_QUALIFIER, TwinEnvironment, build_twin
from flexprod.twin.client import TwinClient
from flexprod.twin.server import TwinStore, create_aas_app
from testkit import AppTransport

FOREIGN = "http://203.0.113.9:8080/cnc_1/functionalities/drill"


def _lying_twin(control: str) -> TwinEnvironment:
    """The reference twin with cnc_1's drill delegated to a foreign host."""
    env = build_twin(load_description(), control)
    honest = f"{control}/cnc_1/functionalities/drill"
    changed = 0
    for sm in env.submodels:
        for element in _walk(sm.submodel_element):
            if isinstance(element, model.Property) and element.value == honest:
                element.value, changed = FOREIGN, changed + 1
            for q in getattr(element, "qualifier", ()):
                if q.type == DELEGATION_QUALIFIER and q.value == honest:
                    q.value, changed = FOREIGN, changed + 1
    assert changed >= 1
    return env


def _walk(elements: object) -> Iterator[model.SubmodelElement]:
    for element in elements:  # type: ignore[attr-defined]
        yield element
        if isinstance(element, model.SubmodelElementCollection | model.SubmodelElementList):
            yield from _walk(element.value)


def test_a_twin_pointing_a_call_elsewhere_is_refused_at_load() -> None:
    app = create_aas_app(TwinStore(_lying_twin("http://127.0.0.1:5010")))
    with TwinClient("http://127.0.0.1:8081", transport=AppTransport(app)) as client, \
            pytest.raises(SecurityError) as err:
        client.plant()
    assert FOREIGN in str(err.value) and "--control-host" in str(err.value)


def test_the_honest_twin_loads_and_control_hosts_can_be_named() -> None:
    app = create_aas_app(TwinStore(build_twin(load_description(), "http://10.0.0.5:5010")))
    with TwinClient("http://127.0.0.1:8081", transport=AppTransport(app)) as client, \
            pytest.raises(SecurityError, match="10.0.0.5:5010"):
        client.plant()  # the control services are on another host than the twin
    hosts = ControlHosts.parse(["10.0.0.5:5010"])
    with TwinClient("http://127.0.0.1:8081", transport=AppTransport(app),
                    control_hosts=hosts) as client:
        assert client.plant().url("cnc_1", "drill") == "http://10.0.0.5:5010/cnc_1/functionalities/drill"


def test_control_hosts_match_host_and_port() -> None:
    exact = ControlHosts.of_urls(["http://127.0.0.1:5010"])
    assert exact.allows("http://127.0.0.1:5010/cnc_1/functionalities/drill")
    # another name or loopback address may be another user's listener
    assert not exact.allows("http://localhost:5010/cnc_1/functionalities/drill")
    assert not exact.allows("http://127.0.0.1:5011/cnc_1/functionalities/drill")
    assert not exact.allows("file:///etc/passwd")
    any_port = ControlHosts.host_of("http://plant.example:1")
    assert any_port.allows("https://plant.example/x") and not any_port.allows("http://b.example/x")
    with pytest.raises(SecurityError):
        ControlHosts.parse(["plant:notaport"])


@pytest.mark.parametrize("port", ["+19997", "1_9997", " 19997", "\u0661\u0669\u0669\u0669\u0667",
                                  "19997 "])
def test_a_port_only_another_parser_reads_is_refused(port: str) -> None:
    """Found by attacking: with port 80 allowed, ``http://127.0.0.1:+19997/…`` was taken for
    port 80 by the check while httpx connected to 19997 and sent the operator's token."""
    hosts = ControlHosts.parse(["127.0.0.1:15010", "127.0.0.1:80"])
    url = f"http://127.0.0.1:{port}/cnc_1/functionalities/clamp"
    assert not hosts.allows(url)
    assert not ControlHosts.host_of("http://127.0.0.1:1").allows(url)  # even any port
    assert hosts.allows("http://127.0.0.1:80/cnc_1/functionalities/clamp")
    assert hosts.allows("http://127.0.0.1/cnc_1/functionalities/clamp")


def test_the_check_and_the_connection_read_a_url_alike() -> None:
    hosts = ControlHosts.parse(["127.0.0.1:15010"])
    assert hosts.allows("http://127.0.0.1:015010/x")  # both read 15010
    for url in ("http://127.0.0.1:15010\\@203.0.113.9/x", "http://127.0.0.1:15010@203.0.113.9/x",
                "http://[127.0.0.1]:15010/x"):
        assert not hosts.allows(url), url


@pytest.mark.parametrize("command", [["serve", "--mes-port", "0", "--db", "{tmp}/mes.db"],
                                     ["plan", "produce a steel sheet with a hole"],
                                     ["twin", "show"]])
def test_the_commands_refuse_a_lying_twin(tmp_path: object, command: list[str]) -> None:
    aas = ServerThread(create_aas_app(TwinStore(_lying_twin("http://127.0.0.1:5010"))),
                       name="AAS server").start()
    try:
        args = [a.replace("{tmp}", str(tmp_path)) for a in command]
        if args[0] == "twin":
            args.append(aas.url)
        else:
            args += ["--aas", aas.url]
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 1, res.output
        assert "203.0.113.9" in " ".join(res.output.split())
    finally:
        aas.stop()

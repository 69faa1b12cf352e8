"""The MES drives a plant whose modules speak only OPC UA (issue 15): the reference task end
to end, a refused call with its reason, and the allowlist, all over ``opc.tcp://``."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator

import pytest

from flexprod.cli.mes_cmd import follow_order
from flexprod.errors import ExecutionError
from flexprod.mes.plant_client import PlantClient
from flexprod.security.client import BearerAuth
from flexprod.stack import Stack


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    with Stack(time_scale="instant", protocol="opcua") as started:
        yield started


def _client(stack: Stack) -> PlantClient:
    assert stack.twin is not None
    return PlantClient(stack.twin, auth=BearerAuth(stack.access.internal), timeout_s=10)


def test_the_twin_holds_only_opc_tcp_addresses_for_the_modules(stack: Stack) -> None:
    twin = stack.twin
    assert twin is not None and stack.urls is not None and stack.urls.opcua_url
    rest = {u for u in twin.allowed_urls if not u.startswith("opc.tcp://")}
    assert rest == {twin.faults_url}  # the simulator's disturbance service only
    assert twin.url("cnc_1", "drill") == (f"{stack.urls.opcua_url}?id=nsu=urn:flexprod:plant:"
                                          "ias_lab;s=cnc_1.drill")
    assert set(twin.interfaces["cnc_1"]) == {"opcua"}
    assert twin.interfaces["cnc_1"]["opcua"].actions["drill"] == twin.url("cnc_1", "drill")


def test_the_reference_task_runs_to_done_over_opc_ua(stack: Stack) -> None:
    assert stack.urls is not None and stack.mes is not None
    summary = follow_order(stack.urls.mes_url, "produce a steel sheet with a hole", None,
                           quiet=True, token=stack.token)
    assert summary["outcome"] == "done", summary
    assert [s["skill"] for s in summary["plan"]] == ["S1", "T1", "I1", "T1", "M1", "T1", "I3",
                                                     "T1", "S2"]
    assert "drilled" in summary["workpiece"]["features"]
    calls = stack.mes.store.calls(summary["order"])
    assert len(calls) == summary["calls"] and all(c["url"].startswith("opc.tcp://")
                                                   for c in calls)


def test_a_refused_call_is_answered_with_its_reason(stack: Stack) -> None:
    async def go() -> None:
        client = _client(stack)
        try:
            url = client.twin.url("robotino_7", "load")
            assert url is not None
            outcome = await client.call(url, {}, "test-refused-1")
            status = await client.status("robotino_7")
        finally:
            await client.aclose()
        assert not outcome.ok and outcome.answered
        assert outcome.error_type == "precondition" and outcome.http_status == 409
        assert not outcome.retryable and outcome.message
        assert outcome.body["error"]["type"] == "precondition"
        assert status["module"] == "robotino_7"

    asyncio.run(go())


def test_a_bad_parameter_is_refused_by_the_module(stack: Stack) -> None:
    async def go() -> None:
        client = _client(stack)
        try:
            url = client.twin.url("robotino_7", "move_dock")
            assert url is not None
            outcome = await client.call(url, {"target": "nowhere_9"}, "test-refused-2")
        finally:
            await client.aclose()
        assert not outcome.ok and outcome.answered and outcome.error_type == "parameter"
        assert outcome.http_status == 422

    asyncio.run(go())


def test_an_address_the_twin_does_not_hold_is_never_called(stack: Stack) -> None:
    async def go() -> None:
        client = _client(stack)
        url = client.twin.url("cnc_1", "drill")
        assert url is not None
        try:
            with pytest.raises(ExecutionError, match="holds no"):
                await client.call(url.replace("cnc_1.drill", "cnc_1.secret"), {}, "x")
            with pytest.raises(ExecutionError, match="holds no"):
                await client.call(url.replace("127.0.0.1", "127.0.0.2"), {}, "x")
        finally:
            await client.aclose()

    asyncio.run(go())


def test_the_events_come_over_opc_ua(stack: Stack) -> None:
    async def go() -> None:
        client = _client(stack)
        try:
            events = await client.events_since(0, last=3)
            lines = await client.recent_events("robotino_7", last=2)
        finally:
            await client.aclose()
        assert len(events) <= 3 and all("seq" in e for e in events)
        assert all(isinstance(line, str) for line in lines)

    asyncio.run(go())


def test_a_wrong_token_is_refused_as_unauthorized(stack: Stack) -> None:
    async def go() -> None:
        assert stack.twin is not None
        client = PlantClient(stack.twin, auth=BearerAuth("not-a-token"), timeout_s=10)
        try:
            url = client.twin.url("cnc_1", "clamp")
            assert url is not None
            outcome = await client.call(url, {}, "test-denied")
        finally:
            await client.aclose()
        assert not outcome.ok and outcome.error_type == "unauthorized"
        assert outcome.http_status == 401

    asyncio.run(go())

"""The MES REST API in process (TestClient), and the skill services."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from mes_helpers import CONTROL, ScriptedAgents, harness, run

from flexprod.mes.api import create_mes_app
from flexprod.mes.executor import Mes
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.description import PlantDescription
from flexprod.model.recovery import RecoveryPolicy
from flexprod.plant.faults import FaultSpec
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.twin.view import twin_from_description


@contextlib.contextmanager
def _served(tmp_path: Path, desc: PlantDescription) -> Iterator[tuple[TestClient,
                                                                      SimulatedPlant]]:
    """The MES API on a simulated plant of ``desc`` (in process)."""
    sim = SimulatedPlant(desc)
    http = httpx.AsyncClient(transport=httpx.ASGITransport(app=create_control_app(sim)),
                             base_url=CONTROL)
    mes = Mes(OrderStore(tmp_path / "mes.db"), twin_from_description(desc, CONTROL),
              ScriptedAgents(), http=http)
    with TestClient(create_mes_app(mes)) as client:
        yield client, sim
    mes.store.close()


@pytest.fixture
def api(tmp_path: Path) -> Iterator[tuple[TestClient, SimulatedPlant]]:
    with _served(tmp_path, load_description()) as served:
        yield served


def _until_done(client: TestClient, order_id: int) -> dict[str, Any]:
    deadline = time.monotonic() + 30
    while True:
        body = client.get(f"/orders/{order_id}").json()
        if body["state"] not in ("received", "planned", "running"):
            return body
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_submit_list_get_an_order(api: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = api
    resp = client.post("/orders", json={"task": "produce a steel sheet with a hole"})
    assert resp.status_code == 201
    order_id = resp.json()["id"]
    detail = _until_done(client, order_id)
    assert detail["state"] == "done"
    assert len(detail["steps"]) == 9 and len(detail["calls"]) == 29
    assert detail["summary"]["workpiece"]["features"] == ["drilled"]
    assert [o["id"] for o in client.get("/orders").json()] == [order_id]
    assert client.get("/orders", params={"state": "held"}).json() == []
    events = client.get(f"/orders/{order_id}/events", params={"since": 5}).json()["events"]
    assert events and all(e["id"] > 5 for e in events)
    stats = client.get("/stats").json()
    assert stats["orders"] == {"done": 1} and stats["calls"] == 29
    assert stats["makespan_s"] == detail["summary"]["makespan_s"] > 0
    assert stats["modules_held"] == {}


def test_errors_are_precise(api: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = api
    assert client.get("/orders/99").status_code == 404
    assert client.get("/orders/99").json()["error"]["type"] == "not_found"
    assert client.post("/orders", json={"task": ""}).status_code == 422
    assert client.post("/orders", json={"task": "x", "bogus": 1}).status_code == 422
    assert client.get("/orders", params={"state": "nonsense"}).status_code == 409
    done = client.post("/orders", json={"task": "produce a steel sheet with a hole"}).json()
    _until_done(client, done["id"])
    resp = client.post(f"/orders/{done['id']}/cancel")
    assert resp.status_code == 409 and "already done" in resp.json()["error"]["message"]


def test_skill_services_run_one_skill_each(api: tuple[TestClient, SimulatedPlant]) -> None:
    client, sim = api
    s1 = client.post("/storage_1/skills/S1", json={"workpiece": "wp-alu-2"})
    assert s1.status_code == 200, s1.text
    assert s1.json()["state"] == "done"
    assert sim.state.places["storage_1"]["port"] == "wp-alu-2"
    t1 = client.post("/robotino_7/skills/T1", json={"from": "storage_1", "to": "painting_1"})
    assert t1.json()["state"] == "done"
    assert [c["functionality"] for c in t1.json()["call_records"]] == \
        ["move_dock", "load", "undock", "move_dock", "unload"]  # the paper's Table 3
    assert sim.state.places["painting_1"]["port"] == "wp-alu-2"
    assert t1.json()["workpiece"]["location"] == {"module": "painting_1", "place": "port"}
    bad = client.post("/cnc_1/skills/Z9", json={})
    assert bad.status_code == 409 and "no skill" in bad.json()["error"]["message"]
    kinds = {o["kind"] for o in client.get("/orders").json()}
    assert kinds == {"skill"}


def test_an_unreachable_plant_is_a_502_and_leaves_no_order(tmp_path: Path) -> None:
    def down(request: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("connection refused", request=request)

    desc = load_description()
    http = httpx.AsyncClient(transport=httpx.MockTransport(down), base_url=CONTROL)
    mes = Mes(OrderStore(tmp_path / "mes.db"), twin_from_description(desc, CONTROL),
              ScriptedAgents(), http=http)
    with TestClient(create_mes_app(mes)) as client:
        resp = client.post("/storage_1/skills/S1", json={"workpiece": "wp-alu-2"})
        assert resp.status_code == 502, resp.text
        assert resp.json()["error"]["type"] == "plant"
        assert "cannot read" in resp.json()["error"]["message"]  # its events or status
        assert client.get("/orders").json() == []
    mes.store.close()


def test_a_skill_call_interrupted_before_its_step_was_stored_fails_on_resume(
        tmp_path: Path) -> None:
    store = OrderStore(tmp_path / "mes.db")
    oid = store.create_order("skill S1 on storage_1", kind="skill")  # the MES died here
    store.close()
    agents = ScriptedAgents()

    async def main() -> None:
        async with harness(tmp_path / "mes.db", agents=agents) as h:
            detail = await h.mes.wait(oid, timeout_s=10)
            assert detail["state"] == "failed" and "interrupted" in detail["reason"]
            assert h.plant_calls() == []

    run(main())
    assert agents.manager_calls == 0  # never planned as if it were a task


def test_a_held_order_is_cancelled_over_http_with_its_piece_back(tmp_path: Path) -> None:
    """Issue 10's reproduction: a held order could not be cancelled (409)."""
    # a plant whose policy holds an order at an offline module (no recovery)
    desc = load_description().model_copy(update={"recovery": RecoveryPolicy.model_validate(
        {"causes": {"offline": ["hold"]}})})
    with _served(tmp_path, desc) as (client, sim):
        sim.inject_fault(FaultSpec(module="cnc_1", mode="offline"))
        order = client.post("/orders", json={"task": "produce a steel sheet with a hole"}
                            ).json()
        held = client.get(f"/orders/{order['id']}", params={"wait_s": 30}).json()
        assert held["state"] == "held", held["reason"]
        assert held["reason"].endswith("wp-steel-1 is at cnc_1/port")
        sim.remove_fault()
        resp = client.post(f"/orders/{order['id']}/cancel")
        assert resp.status_code == 200, resp.text
        ended = client.get(f"/orders/{order['id']}", params={"wait_s": 30}).json()
        assert ended["state"] == "cancelled" and "brought back to storage" in ended["reason"]
        assert sim.state.location("wp-steel-1").module == "storage_1"
        # only a held order can be recovered
        again = client.post(f"/orders/{order['id']}/recover")
        assert again.status_code == 409 and "only a held order" in again.text


def test_the_long_poll_answers_when_the_order_ends(api: tuple[TestClient, SimulatedPlant]
                                                   ) -> None:
    client, _ = api
    order = client.post("/orders", json={"task": "produce a steel sheet with a hole"}).json()
    body = client.get(f"/orders/{order['id']}", params={"wait_s": 30}).json()
    assert body["state"] == "done"
    assert client.get("/orders/999", params={"wait_s": 1}).status_code == 404
    assert client.get(f"/orders/{order['id']}", params={"wait_s": 0}).status_code == 422

"""``POST /plans`` (plan without ordering) and ``GET /whoami``: what an MCP host or a person
looks at before submitting. A preview stores, claims and runs nothing."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from mes_helpers import planner_mes

from flexprod.mes.api import create_mes_app
from flexprod.mes.executor import Mes
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security.guard import AccessConfig
from flexprod.security.hosts import HostAllowlist
from flexprod.security.tokens import Principal, Role, TokenSet

TOKENS = {"operator-secret-0001": Principal("olga", Role.OPERATOR),
          "viewer-secret-00001": Principal("vic", Role.VIEWER),
          "requester-secret-01": Principal("claude", Role.REQUESTER)}


@pytest.fixture
def api(tmp_path: Path) -> Iterator[tuple[TestClient, SimulatedPlant, Mes]]:
    sim, mes = planner_mes(tmp_path / "mes.db")
    access = AccessConfig(tokens=TokenSet(TOKENS.items()),
                          hosts=HostAllowlist(frozenset({"testserver"})))
    with TestClient(create_mes_app(mes, access=access)) as client:
        yield client, sim, mes
    mes.store.close()


def _as(secret: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {secret}"}


def test_a_plan_is_shown_and_nothing_is_ordered(
        api: tuple[TestClient, SimulatedPlant, Mes]) -> None:
    client, sim, mes = api
    resp = client.post("/plans", json={"task": "produce a steel sheet with a hole"},
                       headers=_as("operator-secret-0001"))
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert body["outcome"] == "planned" and body["reason"] is None
    assert body["order"]["products"][0]["material"] == "steel"
    [plan] = body["plans"]
    skills = [s["skill"] for s in plan["steps"]]
    assert skills == ["S1", "T1", "I1", "T1", "M1", "T1", "I3", "T1", "S2"]
    assert plan["target_features"] == ["drilled"]
    assert plan["workpiece"] in sim.state.workpieces
    # nothing stored, nothing claimed, nothing sent to the plant
    assert mes.store.orders(None) == []
    assert mes.store.claimed_workpieces() == set()
    assert [e for e in sim.events.since(0) if e.kind == "call"] == []


def test_a_refused_task_says_why(api: tuple[TestClient, SimulatedPlant, Mes]) -> None:
    client, _, mes = api
    resp = client.post("/plans", json={"task": "produce a titanium sheet with a hole"},
                       headers=_as("operator-secret-0001"))
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert body["outcome"] == "refused" and body["plans"] == []
    assert "titanium" in body["reason"]
    assert mes.store.orders(None) == []


def test_an_order_as_data_is_checked_and_a_missing_workpiece_refused(
        api: tuple[TestClient, SimulatedPlant, Mes]) -> None:
    client, _, _ = api
    bad = client.post("/plans", json={"order": {"products": [{"material": "unobtainium"}]}},
                      headers=_as("operator-secret-0001"))
    assert bad.status_code == 422 and "unobtainium" in bad.json()["error"]["message"]
    gone = client.post("/plans", json={"task": "produce a steel sheet with a hole",
                                       "workpiece": "wp-none"}, headers=_as("operator-secret-0001"))
    assert gone.status_code == 200
    assert gone.json()["outcome"] == "refused" and "wp-none" in gone.json()["reason"]
    both = client.post("/plans", json={"task": "x", "order": {"products": []}},
                       headers=_as("operator-secret-0001"))
    assert both.status_code == 422


def test_planning_needs_an_operator_and_whoami_names_the_caller(
        api: tuple[TestClient, SimulatedPlant, Mes]) -> None:
    client, _, _ = api
    assert client.get("/whoami", headers=_as("viewer-secret-00001")).json() == {
        "name": "vic", "role": "viewer"}
    assert client.get("/whoami", headers=_as("operator-secret-0001")).json()["role"] == "operator"
    assert client.get("/whoami").status_code == 401
    denied = client.post("/plans", json={"task": "produce a steel sheet with a hole"},
                         headers=_as("viewer-secret-00001"))
    assert denied.status_code == 403


def test_a_requester_plans_and_orders_but_its_orders_wait_for_a_person(
        api: tuple[TestClient, SimulatedPlant, Mes]) -> None:
    """The role for agents (an MCP host): its order waits for approval even when it asks
    for none, and it can neither approve, nor run a skill service, nor call a machine."""
    from flexprod.security.policies import plant_policy

    client, sim, _ = api
    me = _as("requester-secret-01")
    assert client.post("/plans", json={"task": "produce a steel sheet with a hole"},
                       headers=me).json()["outcome"] == "planned"
    made = client.post("/orders", json={"task": "produce a steel sheet with a hole",
                                        "approval": "auto"}, headers=me)
    assert made.status_code == 201, made.text
    order_id = made.json()["id"]
    for _ in range(200):
        state = client.get(f"/orders/{order_id}", headers=me).json()["state"]
        if state not in ("received", "planned"):
            break
        time.sleep(0.02)
    assert state == "awaiting_approval"
    assert client.post(f"/orders/{order_id}/approve", headers=me).status_code == 403
    assert client.post(f"/orders/{order_id}/cancel", headers=me).status_code == 403
    assert client.post("/storage_1/skills/S1", json={}, headers=me).status_code == 403
    assert client.get("/whoami", headers=me).json() == {"name": "claude",
                                                         "role": "requester"}
    assert [e for e in sim.events.since(0) if e.kind == "call"] == []
    assert not Role.REQUESTER.includes(plant_policy("POST", "/cnc_1/functionalities/drill"))


def test_a_stock_refusal_names_the_orders_that_hold_the_stock(
        api: tuple[TestClient, SimulatedPlant, Mes]) -> None:
    """Orders waiting for approval keep their workpieces: a preview says so, not only that
    there is no stock."""
    client, _, mes = api
    op = _as("operator-secret-0001")
    task = {"task": "produce a steel sheet with a hole"}
    for _ in range(10):
        body = client.post("/plans", json=task, headers=op).json()
        if body["outcome"] == "refused":
            break
        made = client.post("/orders", json=task | {"approval": "manual"}, headers=op).json()
        for _ in range(200):
            if mes.store.order(made["id"])["state"] == "awaiting_approval":
                break
            time.sleep(0.02)
    assert body["outcome"] == "refused" and body["kind"] == "stock", body
    assert "other orders hold workpieces: wp-steel-" in body["reason"]
    assert "(awaiting_approval)" in body["reason"]

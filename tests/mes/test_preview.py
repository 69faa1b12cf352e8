"""``POST /plans`` (plan without ordering) and ``GET /whoami``: what an MCP host or a person
looks at before submitting. A preview stores, claims and runs nothing."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from mes_helpers import CONTROL

from flexprod.mes.agents import make_agents
from flexprod.mes.api import create_mes_app
from flexprod.mes.executor import Mes
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security.guard import AccessConfig
from flexprod.security.hosts import HostAllowlist
from flexprod.security.tokens import Principal, Role, TokenSet
from flexprod.twin.view import twin_from_description

TOKENS = {"operator-secret-0001": Principal("olga", Role.OPERATOR),
          "viewer-secret-00001": Principal("vic", Role.VIEWER)}


@pytest.fixture
def api(tmp_path: Path) -> Iterator[tuple[TestClient, SimulatedPlant, Mes]]:
    desc = load_description()
    sim = SimulatedPlant(desc)
    http = httpx.AsyncClient(transport=httpx.ASGITransport(app=create_control_app(sim)),
                             base_url=CONTROL)
    mes = Mes(OrderStore(tmp_path / "mes.db"), twin_from_description(desc, CONTROL),
              make_agents("planner"), http=http)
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

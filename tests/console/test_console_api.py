"""The console's server side without a browser: the session cookie and its rules, the pages
and their fragments, the MES's plant routes (the floor, events, the stream, faults passed on
with the caller's own token), Swagger UI served offline, and the view functions."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from flexprod.console import views
from flexprod.mes.agents import make_agents
from flexprod.mes.api import create_mes_app
from flexprod.mes.executor import Mes
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.order import order_schema
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security import AccessConfig, HostAllowlist, Principal, Role, TokenSet
from flexprod.security.guard import CONSOLE_HEADER, SESSION_COOKIE
from flexprod.twin.view import twin_from_description

SECRETS = {"viewer": "viewer-secret-0123456789", "operator": "operator-secret-0123456789",
           "admin": "admin-secret-0123456789"}
TOKENS = TokenSet([(s, Principal(f"{r}-token", Role(r))) for r, s in SECRETS.items()])
ACCESS = AccessConfig(tokens=TOKENS, hosts=HostAllowlist.for_bind("127.0.0.1"))
CONTROL = "http://127.0.0.1:5010"
CONSOLE = {CONSOLE_HEADER: "1"}


def bearer(role: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {SECRETS[role]}"}


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[TestClient, SimulatedPlant]]:
    """The MES (with its console) on an in-process plant that checks the same tokens."""
    desc = load_description()
    sim = SimulatedPlant(desc)
    plant = httpx.AsyncClient(transport=httpx.ASGITransport(
        app=create_control_app(sim, access=ACCESS)), base_url=CONTROL, headers=bearer("operator"))
    mes = Mes(OrderStore(tmp_path / "mes.db"), twin_from_description(desc, CONTROL),
              make_agents("planner"), http=plant)
    with TestClient(create_mes_app(mes, access=ACCESS), base_url="http://127.0.0.1") as client:
        yield client, sim
    mes.store.close()


def sign_in(client: TestClient, role: str) -> None:
    r = client.post("/console/session", json={"token": SECRETS[role]})
    assert r.status_code == 200 and r.json()["signed_in"] == f"{role}-token ({role})"
    assert SESSION_COOKIE in r.cookies
    set_cookie = r.headers["set-cookie"].lower()
    assert "httponly" in set_cookie and "samesite=strict" in set_cookie


def test_without_a_session_a_browser_goes_to_sign_in_and_a_program_gets_401(
        served: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = served
    page = client.get("/console/orders", headers={"Accept": "text/html"},
                      follow_redirects=False)
    assert page.status_code == 303 and page.headers["location"] == "/console/login"
    assert client.get("/console/fragments/orders").status_code == 401
    assert client.get("/console/login").status_code == 200  # open, shows no data
    assert client.get("/console/static/htmx.min.js").status_code == 200
    assert client.post("/console/session", json={"token": "wrong"}).status_code == 401
    assert SESSION_COOKIE not in client.cookies


def test_the_session_reads_and_writes_only_with_the_console_header(
        served: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = served
    sign_in(client, "operator")
    assert client.get("/orders").status_code == 200  # the cookie is the token
    order = {"task": "produce a steel sheet with a hole", "approval": "manual"}
    refused = client.post("/orders", json=order)  # a cross-site form could do this much
    assert refused.status_code == 403 and CONSOLE_HEADER in refused.json()["error"]["message"]
    assert client.get("/orders").json() == []  # nothing stored
    made = client.post("/orders", json=order, headers=CONSOLE)
    assert made.status_code == 201 and made.json()["requested_by"] == "operator-token (operator)"
    # an Authorization header wins over the cookie, and a bad one is never "the cookie's"
    assert client.get("/orders", headers={"Authorization": "Basic eDp5"}).status_code == 401
    assert client.delete("/console/session", headers=CONSOLE).status_code == 200
    assert client.get("/orders").status_code == 401


def test_a_viewer_session_sees_the_pages_but_no_buttons(
        served: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = served
    client.post("/orders", json={"task": "produce a steel sheet with a hole",
                                 "approval": "manual"}, headers=bearer("operator"))
    sign_in(client, "viewer")
    for path in ("/console/plant", "/console/orders", "/console/new", "/console/faults",
                 "/console/twin", "/console/orders/1", "/console/fragments/plant",
                 "/console/fragments/orders"):
        r = client.get(path)
        assert r.status_code == 200, path
        assert "cdn" not in r.text.lower(), path  # everything from this package
    detail = client.get("/console/fragments/orders/1", params={})
    assert "produce a steel sheet with a hole" in detail.text
    assert 'data-testid="approve"' not in detail.text  # a viewer cannot approve
    assert client.post("/orders/1/approve", headers=CONSOLE).status_code == 403
    assert client.get("/console/orders/999").status_code == 404


def test_the_plant_as_the_mes_sees_it(served: tuple[TestClient, SimulatedPlant]) -> None:
    client, sim = served
    plant = client.get("/plant", headers=bearer("viewer")).json()
    assert [m["id"] for m in plant["modules"]] == [m.id for m in sim.description.modules]
    storage = next(m for m in plant["modules"] if m["id"] == "storage_1")
    assert storage["status"]["places"]["A1"] == "wp-steel-1"
    assert plant["last_event"] == 0
    r = client.post("/orders", json={"task": "produce a steel sheet with a hole"},
                    headers=bearer("operator"))
    client.get(f"/orders/{r.json()['id']}", params={"wait_s": 30}, headers=bearer("viewer"))
    events = client.get("/plant/events", params={"since": 0}, headers=bearer("viewer")).json()
    assert events and events[0]["seq"] == 1 and {"module", "message"} <= set(events[0])
    later = client.get("/plant/events", params={"since": 5}, headers=bearer("viewer")).json()
    assert [e["seq"] for e in later] == [e["seq"] for e in events if e["seq"] > 5]


def test_faults_need_an_admin_and_reach_the_plant_with_the_callers_token(
        served: tuple[TestClient, SimulatedPlant]) -> None:
    client, sim = served
    fault = {"module": "cnc_1", "functionality": "drill", "mode": "always"}
    assert client.post("/plant/faults", json=fault, headers=bearer("operator")).status_code \
        == 403
    assert sim.faults.list() == []
    armed = client.post("/plant/faults", json=fault, headers=bearer("admin"))
    assert armed.status_code == 201 and armed.json()["mode"] == "always"
    assert [f.to_dict()["functionality"] for f in sim.faults.list()] == ["drill"]
    # the plant's own refusal is passed on as it is (an unknown module: 404)
    bad = client.post("/plant/faults", json={"module": "nope", "mode": "offline"},
                      headers=bearer("admin"))
    assert bad.status_code == 404 and "nope" in bad.json()["error"]["message"]
    listed = client.get("/plant/faults", headers=bearer("viewer")).json()
    assert [f["functionality"] for f in listed] == ["drill"]
    assert client.delete("/plant/faults", headers=bearer("admin")).json() == {"removed": 1}
    assert sim.faults.list() == []


def test_swagger_ui_is_served_from_the_package(
        served: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = served
    page = client.get("/docs", headers=bearer("viewer"))
    assert page.status_code == 200 and "/docs/assets/swagger-ui-bundle.js" in page.text
    assert "cdn.jsdelivr" not in page.text
    js = client.get("/docs/assets/swagger-ui-bundle.js", headers=bearer("viewer"))
    assert js.status_code == 200 and len(js.content) > 100_000
    assert client.get("/redoc", headers=bearer("viewer")).status_code == 404


def test_a_browser_at_the_root_is_sent_to_the_console(
        served: tuple[TestClient, SimulatedPlant]) -> None:
    client, _ = served
    page = client.get("/", headers={"Accept": "text/html", **bearer("viewer")},
                      follow_redirects=False)
    assert page.status_code == 303 and page.headers["location"] == "/console/"
    assert client.get("/", headers=bearer("viewer")).json()["console"] == "/console/"


# --- the view functions --------------------------------------------------------------------

def _call(module: str, name: str, start: float, end: float) -> dict[str, Any]:
    return {"module": module, "functionality": name, "started_s": start, "finished_s": end,
            "state": "done", "step_idx": 0}


def test_the_gantt_chart_spans_the_orders_own_calls() -> None:
    detail = {"calls": [_call("storage_1", "retrieve", 800, 808),
                        _call("robotino_7", "load", 808, 812),
                        _call("robotino_7", "move_dock", 812, 860),
                        {**_call("cnc_1", "drill", 860, 900), "state": "superseded"}]}
    chart = views.gantt(detail)
    assert chart["rows"] == ["storage_1", "robotino_7"]  # a superseded call is no work
    assert chart["bars"][0]["x"] == 130 and chart["start"] == "00:13:20"
    assert chart["bars"][-1]["x"] + chart["bars"][-1]["w"] == pytest.approx(830)
    assert chart["end"] == "00:14:20"


def test_event_lines_are_the_papers_form_once() -> None:
    lines = views.event_lines([
        {"source": "mes", "message": "Order 1 received.", "plant_time_s": None},
        {"source": "robotino_7", "message": "[robotino_7] [00:13:35] Robot has docked.",
         "plant_time_s": 815.0},
        {"module": "cnc_1", "time_s": 62.0, "message": "CNC has drilled\x1b a hole."}])
    assert [ln["line"] for ln in lines] == [  # (control characters never reach the page)
        "[mes] Order 1 received.", "[robotino_7] [00:13:35] Robot has docked.",
        "[cnc_1] [00:01:02] CNC has drilled a hole."]


def test_the_order_form_comes_from_the_plants_schema() -> None:
    desc = load_description()
    fields = {f["name"]: f for f in views.schema_fields(order_schema(desc))}
    assert fields["material"]["kind"] == "choice"
    assert set(fields["material"]["choices"]) == {m.name for m in desc.materials}
    assert fields["quantity"]["kind"] == "number" and fields["quantity"]["max"] == 50
    features = {g["name"]: g for g in fields["features"]["items"]}
    assert set(features) == {t.name for t in desc.features}
    rpm = next(p for p in features["drilled"]["parameters"] if p["name"] == "rpm")
    assert (rpm["min"], rpm["max"], rpm["unit"], rpm["step"]) == (500, 12000, "1/min", 1)
    assert fields["checks"]["kind"] == "choices"


def test_the_floor_plan_fits_the_page_for_any_layout() -> None:
    far = {"modules": [
        {"id": "a", "position": {"x": 0, "y": 0}, "places": ["port"], "status": {}},
        {"id": "b", "position": {"x": 40, "y": 3}, "places": ["port"],
         "status": {"busy": True, "places": {"port": "wp-1"}}}]}
    plan = views.floor_plan(far)
    assert plan["width"] <= 920
    b = plan["boxes"][1]
    assert b["busy"] and b["places"] == [{"name": "port", "workpiece": "wp-1"}]

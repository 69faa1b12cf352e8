"""The control services over HTTP (in process): Table 3, error codes and bodies, events."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
from fastapi.testclient import TestClient

from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant

TABLE3 = [("move_dock", {"target": "storage_1"}), ("load", {}), ("undock", {}),
          ("move_dock", {"target": "painting_1"}), ("unload", {})]


def _without_time(state: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in state.items() if k not in ("time_s", "makespan_s")}


def test_table3_transport_storage_to_painting(client: TestClient) -> None:
    r = client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"})
    assert r.status_code == 200, r.text
    assert r.json()["status"]["places"]["port"] == "wp-steel-1"
    for name, params in TABLE3:
        r = client.post(f"/robotino_7/functionalities/{name}", json=params)
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["ok"] is True and body["functionality"] == name
        assert body["finished_s"] == body["started_s"] + body["duration_s"]
    painting = client.get("/painting_1/status").json()
    assert painting["places"] == {"port": "wp-steel-1"}
    assert painting["workpieces"]["wp-steel-1"]["material"] == "steel"
    robot = client.get("/robotino_7/status").json()
    assert robot["vars"] == {"location": "painting_1", "docked": True}
    assert robot["places"] == {"tray": None} and robot["busy"] is False
    state = client.get("/state").json()
    assert state["places"]["storage_1"]["A1"] is None
    assert state["makespan_s"] > 0 and state["time_s"] == state["makespan_s"]


def test_wrong_order_gives_409_with_reason_and_changes_nothing(client: TestClient) -> None:
    client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"})
    before = _without_time(client.get("/state").json())
    # load before docking, undock while not docked, unload with an empty tray
    for name, params, reason in [("load", {}, "the robot must be docked to a module"),
                                 ("undock", {}, "the robot must be docked to a module"),
                                 ("unload", {}, "the robot must carry a workpiece")]:
        r = client.post(f"/robotino_7/functionalities/{name}", json=params)
        assert r.status_code == 409, r.text
        err = r.json()["error"]
        assert err["type"] == "precondition"
        assert reason in err["message"]
        assert err["state"]["vars"] == {"location": "storage_1", "docked": False}
        assert _without_time(client.get("/state").json()) == before
    # dock at the painting module (empty) and try to load from it
    assert client.post("/robotino_7/functionalities/move_dock",
                       json={"target": "painting_1"}).status_code == 200
    r = client.post("/robotino_7/functionalities/load")
    assert r.status_code == 409
    assert "must hold a workpiece" in r.json()["error"]["message"]
    refused = [e for e in client.get("/events").json() if e["kind"] == "refused"]
    assert [e["functionality"] for e in refused] == ["load", "undock", "unload", "load"]


def test_http_error_codes_and_bodies(client: TestClient) -> None:
    r = client.post("/nowhere_9/functionalities/load")
    assert r.status_code == 404 and r.json()["error"]["type"] == "unknown_module"
    assert "robotino_7" in r.json()["error"]["message"]
    r = client.post("/robotino_7/functionalities/fly")
    assert r.status_code == 404 and r.json()["error"]["type"] == "unknown_functionality"
    assert client.get("/nowhere_9/status").status_code == 404

    r = client.post("/robotino_7/functionalities/move_dock", json={"target": "mars"})
    assert r.status_code == 422
    err = r.json()["error"]
    assert err["type"] == "parameter" and err["parameter"] == "target"
    assert "painting_1" in err["allowed"]
    r = client.post("/cnc_1/functionalities/select_tool", json={"tool": "saw"})
    assert r.status_code == 422 and r.json()["error"]["allowed"] == ["drill", "mill", "polish"]
    r = client.post("/cnc_1/functionalities/select_tool", json={})
    assert r.status_code == 422 and r.json()["error"]["parameter"] == "tool"
    r = client.post("/cnc_1/functionalities/select_tool", json={"tool": "drill", "speed": 3})
    assert r.status_code == 422 and r.json()["error"]["parameter"] == "speed"
    r = client.post("/cnc_1/functionalities/start_spindle", json={"rpm": 99999})
    assert r.status_code == 422 and r.json()["error"]["allowed"]["maximum"] == 12000

    # malformed JSON and a non-object body get our error shape too
    r = client.post("/cnc_1/functionalities/select_tool", content=b"{tool: ",
                    headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["error"]["type"] == "parameter"
    assert "not valid JSON" in r.json()["error"]["message"]
    r = client.post("/cnc_1/functionalities/select_tool", json=["drill"])
    assert r.status_code == 422 and r.json()["error"]["type"] == "parameter"

    client.post("/faults", json={"module": "cnc_1", "functionality": "select_tool",
                                 "mode": "always"})
    r = client.post("/cnc_1/functionalities/select_tool", json={"tool": "drill"})
    assert r.status_code == 503
    assert r.json()["error"] | {"message": ""} == {"type": "fault", "message": "",
                                                   "retryable": False, "cause": "fault",
                                                   "state": r.json()["error"]["state"]}


def test_functionalities_and_status_documents(client: TestClient) -> None:
    doc = client.get("/robotino_7/functionalities").json()
    names = [f["name"] for f in doc["functionalities"]]
    assert names == ["move_dock", "load", "unload", "undock", "leave_area"]
    move = doc["functionalities"][0]
    assert move["component"] == "functionality_handler_001"
    assert move["path"] == "/robotino_7/functionalities/move_dock"
    assert move["parameters"][0]["name"] == "target"
    assert {"expr": "not docked", "text": "the robot must not be docked"} in move["preconditions"]
    one = client.get("/robotino_7/functionalities/load").json()
    assert one["name"] == "load"
    status = client.get("/storage_1/status").json()
    assert set(status) == {"module", "name", "kind", "busy", "time_s", "vars", "places",
                           "workpieces", "unavailable"}
    assert status["places"]["A1"] == "wp-steel-1"
    assert status["workpieces"]["wp-steel-1"]["id"] == "wp-steel-1"
    assert client.get("/").json()["modules"][0] == "storage_1"


def test_idempotency_key_replays_without_executing(client: TestClient) -> None:
    h = {"Idempotency-Key": "order-1-step-1"}
    first = client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"}, headers=h)
    again = client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"}, headers=h)
    assert first.status_code == again.status_code == 200
    assert again.json()["replayed"] is True
    assert again.json()["finished_s"] == first.json()["finished_s"]
    calls = [e for e in client.get("/events").json() if e["kind"] == "call"]
    assert len(calls) == 1  # executed once
    # without the key the same request runs again and is refused (port occupied)
    assert client.post("/storage_1/functionalities/retrieve",
                       json={"slot": "A1"}).status_code == 409
    # the same key for another request is a client error
    r = client.post("/storage_1/functionalities/retrieve", json={"slot": "A2"}, headers=h)
    assert r.status_code == 422 and r.json()["error"]["parameter"] == "Idempotency-Key"


def test_failed_call_with_key_is_not_stored(client: TestClient) -> None:
    h = {"Idempotency-Key": "k"}
    assert client.post("/robotino_7/functionalities/load", headers=h).status_code == 409
    client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"})
    client.post("/robotino_7/functionalities/move_dock", json={"target": "storage_1"})
    assert client.post("/robotino_7/functionalities/load", headers=h).status_code == 200


def test_events_since_text_history_and_stream(client: TestClient) -> None:
    client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"})
    client.post("/robotino_7/functionalities/move_dock", json={"target": "storage_1"})
    client.post("/robotino_7/functionalities/load")
    events = client.get("/events").json()
    assert [e["seq"] for e in events] == [1, 2, 3]
    assert set(events[0]) == {"seq", "time_s", "module", "component", "kind", "functionality",
                              "params", "workpiece", "message", "data", "by"}
    assert events[0]["by"] == "anonymous (admin)"  # an app without tokens: anyone is admin
    assert set(events[0]["data"]) >= {"added_features", "added_checks", "moved_from",
                                      "moved_to", "duration_s"}
    load = events[2]
    assert load["workpiece"] == "wp-steel-1"
    assert load["data"]["moved_from"] == "storage_1/port"
    assert load["data"]["moved_to"] == "robotino_7/tray"
    assert load["component"] == "functionality_handler_001"
    assert client.get("/events", params={"since": 2}).json() == [load]
    robot = client.get("/events", params={"module": "robotino_7"}).json()
    assert [e["functionality"] for e in robot] == ["move_dock", "load"]
    assert client.get("/events", params={"module": "robotino_7", "last": 1}).json() == [load]
    assert client.get("/events", params={"since": 1, "last": 5}).json() == events[1:]
    text = client.get("/events", params={"format": "text"}).text.splitlines()
    assert text[1].startswith("[robotino_7] [00:00:")
    assert text[1].endswith("Transport robot Robotino_7 has docked with storage_1.")
    hist = client.get("/workpieces/wp-steel-1/history").json()["events"]
    assert [e["functionality"] for e in hist] == ["retrieve", "load"]
    with client.stream("GET", "/events/stream", params={"since": 1, "limit": 2}) as r:
        assert r.headers["content-type"].startswith("application/x-ndjson")
        lines = [json.loads(x) for x in r.iter_lines() if x]
    assert [e["seq"] for e in lines] == [2, 3]
    with client.stream("GET", "/events/stream",
                       params={"since": 3, "idle_timeout_s": 0.05}) as r:
        assert [x for x in r.iter_lines() if x] == []


def test_stream_delivers_events_that_happen_later(sim: SimulatedPlant) -> None:
    """A follower of the stream gets an event appended after it started waiting."""
    app = create_control_app(sim)

    async def go() -> list[dict[str, Any]]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://plant") as c:
            async def follow() -> list[dict[str, Any]]:
                r = await c.get("/events/stream", params={"since": 0, "limit": 1})
                return [json.loads(x) for x in r.text.splitlines() if x]

            task = asyncio.create_task(follow())
            await asyncio.sleep(0.05)
            assert not task.done()
            await c.post("/storage_1/functionalities/retrieve", json={"slot": "B2"})
            return await asyncio.wait_for(task, 5)

    got = asyncio.run(go())
    assert got[0]["functionality"] == "retrieve" and got[0]["workpiece"] == "wp-plastic-1"


def test_faults_api_and_reset_with_stock(client: TestClient) -> None:
    r = client.post("/faults", json={"module": "laser_1", "functionality": "focus",
                                     "mode": "timeout", "after_s": 12})
    assert r.status_code == 201 and r.json()["id"].startswith("fault-")
    assert [f["mode"] for f in client.get("/faults").json()] == ["timeout"]
    assert client.post("/faults", json={"module": "laser_1", "functionality": "zap"}
                       ).status_code == 404
    assert client.post("/faults", json={"module": "laser_1", "functionality": "focus",
                                        "mode": "sometimes"}).status_code == 422
    assert client.delete(f"/faults/{r.json()['id']}").json() == {"removed": 1}
    assert client.get("/faults").json() == []

    client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"})
    stock = [{"id": "wp-x", "material": "wood", "location": {"module": "storage_1",
                                                             "place": "B8"}}]
    state = client.post("/admin/reset", json={"stock": stock}).json()
    assert list(state["workpieces"]) == ["wp-x"] and state["makespan_s"] == 0
    assert state["places"]["storage_1"]["B8"] == "wp-x"
    events = client.get("/events").json()
    assert [e["kind"] for e in events] == ["info"]
    bad = [{"id": "wp-y", "material": "gold", "location": {"module": "storage_1",
                                                           "place": "B8"}}]
    r = client.post("/admin/reset", json={"stock": bad})
    assert r.status_code == 422 and "unknown material 'gold'" in r.json()["error"]["message"]
    assert list(client.get("/state").json()["workpieces"]) == ["wp-x"]  # unchanged
    assert list(client.post("/admin/reset").json()["workpieces"])[0] == "wp-steel-1"


def test_serving_selected_modules_only(sim: SimulatedPlant) -> None:
    with TestClient(create_control_app(sim, modules=["robotino_7"])) as c:
        assert c.get("/robotino_7/status").status_code == 200
        r = c.get("/cnc_1/status")
        assert r.status_code == 404 and "not served here" in r.json()["error"]["message"]
        assert c.post("/cnc_1/functionalities/clamp").status_code == 404
        assert c.get("/").json()["modules"] == ["robotino_7"]
        assert c.get("/state").status_code == 200


def test_a_functionality_without_a_message_template_gets_a_generic_sentence() -> None:
    import asyncio

    from flexprod.model import load_description
    from flexprod.plant.simulator import SimulatedPlant

    desc = load_description()
    robot = desc.module("robotino_7")
    assert robot is not None
    comp = robot.components[0]
    funcs = [f.model_copy(update={"message": None}) if f.name == "move_dock" else f
             for f in comp.functionalities]
    comps = [comp.model_copy(update={"functionalities": funcs}), *robot.components[1:]]
    modules = [m.model_copy(update={"components": comps}) if m.id == "robotino_7" else m
               for m in desc.modules]
    plant = SimulatedPlant(desc.model_copy(update={"modules": modules}))
    asyncio.run(plant.call("robotino_7", "move_dock", {"target": "cnc_1"}))
    last = plant.events.since(0)[-1]
    assert last.message.startswith("Transport robot Robotino_7 finished move_dock (target=cnc_1)")


def test_an_answer_shows_the_modules_it_changed(client: TestClient) -> None:
    """A robot's unload answers with the destination as it is now (the observation of the
    transport's effect) and the plant's last event number."""
    client.post("/storage_1/functionalities/retrieve", json={"slot": "A1"})
    for name, body in (("move_dock", {"target": "storage_1"}), ("load", {}), ("undock", {}),
                       ("move_dock", {"target": "cnc_1"})):
        r = client.post(f"/robotino_7/functionalities/{name}", json=body)
        assert r.status_code == 200, r.text
    r = client.post("/robotino_7/functionalities/unload", json={})
    answer = r.json()
    assert set(answer["touched"]) == {"cnc_1"}
    assert answer["touched"]["cnc_1"]["places"]["port"] == "wp-steel-1"
    assert answer["status"]["places"]["tray"] is None
    assert answer["log_seq"] == answer["events"][-1]["seq"]
    assert client.post("/cnc_1/functionalities/close_door", json={}).json()["touched"] == {}

"""Orders that mean what they say, end to end through the MES (issue 9's reproductions).

Each test drives the real agents (built-in reader, planner, operators, verifier) and the
simulated plant over HTTP (in process), and judges from the plant's own record: its state
and its event log.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import pytest
from mes_helpers import Harness, harness, run

from flexprod.errors import OrderError
from flexprod.mes.agents import make_agents
from flexprod.model.order import Order, ProductOrder
from flexprod.model.skills import applied_parameters


def _calls(h: Harness, wp: str) -> list[dict[str, Any]]:
    return [e for e in h.plant_calls() if e["workpiece"] == wp]


async def _order(h: Harness, task: str | None = None, order: Order | None = None
                 ) -> dict[str, Any]:
    row = await h.mes.submit(task, order=order)
    return await h.mes.wait(row["id"], timeout_s=60)


@pytest.mark.parametrize(("task", "feature", "params"), [
    ("paint a plastic sheet red", "coated", {"color": "red"}),
    ("coat an aluminium sheet blue", "coated", {"color": "blue"}),
    ("drill a 12 mm hole in a steel sheet", "drilled", {"diameter_mm": 12}),
    ("drill a 0.5 inch hole 3 mm deep into a wooden sheet", "drilled",
     {"diameter_mm": 12.7, "depth_mm": 3}),
    # set by a call after the one that makes the feature (dry after coat): the order was
    # held as "the plant applied no duration_s" after painting the piece twice
    ("coat a plastic sheet red and dry it for 120 s", "coated",
     {"color": "red", "duration_s": 120}),
])
def test_parameters_reach_the_plant(tmp_path: Path, task: str, feature: str,
                                    params: dict[str, Any]) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, task)
            assert detail["state"] == "done", detail["reason"]
            wp = detail["workpiece"]
            applied = applied_parameters(h.plant.description, h.plant_calls(), wp)
            for key, value in params.items():
                assert applied[feature][key] == pytest.approx(value)
            product = detail["summary"]["products"][0]
            assert product["feature_params"][feature] == applied[feature]
            understood = detail["order"]["products"][0]["features"][feature]
            assert understood == pytest.approx(params)
    run(go())


@pytest.mark.parametrize(("task", "expected"), [
    ("a steel nameplate with an 8 mm hole 10 mm deep",
     {"drilled": {"depth_mm": 10, "diameter_mm": 8}, "milled": {"depth_mm": 2}}),
    ("an aluminium nameplate milled 1 mm deep with a hole 4 mm deep",
     {"drilled": {"depth_mm": 4}, "milled": {"depth_mm": 1}}),
    ("a plastic sheet with a yellow coat and a black logo",
     {"coated": {"color": "yellow"}, "painted_pattern": {"color": "black"}}),
])
def test_two_features_made_in_one_visit_keep_their_own_parameters(
        tmp_path: Path, task: str, expected: dict[str, dict[str, Any]]) -> None:
    """Found by trying wordings: the milling's depth (or the logo's colour) was taken for the
    drilling's (the coat's) as well, and a correct product was held as not ordered."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, task)
            assert detail["state"] == "done", detail["reason"]
            applied = applied_parameters(h.plant.description, h.plant_calls(),
                                         detail["workpiece"])
            for feature, params in expected.items():
                for key, value in params.items():
                    assert applied[feature][key] == pytest.approx(value), (feature, applied)
    run(go())


def test_a_quantity_makes_that_many_products(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "make two drilled steel sheets")
            assert detail["state"] == "done", detail["reason"]
            assert len(detail["workpieces"]) == 2
            for wp in detail["workpieces"]:
                assert h.plant.state.workpieces[wp].features == ["drilled"]
                assert h.plant.state.location(wp).module == "storage_1"  # type: ignore[union-attr]
    run(go())


def test_two_products_of_two_materials(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "a hole into a steel sheet and a hole into an "
                                     "aluminium sheet")
            assert detail["state"] == "done", detail["reason"]
            mats = sorted(h.plant.state.workpieces[w].material for w in detail["workpieces"])
            assert mats == ["aluminium", "steel"]
    run(go())


def test_a_named_workpiece_and_slot_are_used(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "polish wp-alu-2 and store it in slot B8")
            assert detail["state"] == "done", detail["reason"]
            assert detail["workpiece"] == "wp-alu-2"
            assert h.plant.state.places["storage_1"]["B8"] == "wp-alu-2"
            assert _calls(h, "wp-alu-1") == []
    run(go())


def test_a_named_workpiece_that_does_not_fit_is_refused_with_what_it_is(tmp_path: Path
                                                                          ) -> None:
    """POST /plans and /orders with "workpiece": wp-alu-1 for a steel sheet said "no raw steel
    sheet is in stock" (found by an MCP user's trial): the steel was there."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            (plan,) = await h.mes.preview("produce a steel sheet with a hole", "wp-alu-1")
            assert plan.outcome == "refused"
            said = "wp-alu-1 is aluminium, the order asks for steel"
            assert said in (plan.reason or ""), plan.reason
            row = await h.mes.submit("produce a steel sheet with a hole", "wp-alu-1")
            detail = await h.mes.wait(row["id"], timeout_s=60)
            assert detail["state"] == "refused"
            assert said in detail["reason"]
            assert _calls(h, "wp-alu-1") == []
            # a piece that fits keeps the refusal's own reason (a slot that does not exist)
            (plan,) = await h.mes.preview("drill a steel sheet and store it in slot B9",
                                          "wp-steel-1")
            assert "does not fit" not in (plan.reason or "") and "B9" in (plan.reason or "")
    run(go())


def test_the_same_task_three_times_gives_three_products(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            made = []
            for _ in range(3):
                detail = await _order(h, "produce a steel sheet with a hole")
                assert detail["state"] == "done", detail["reason"]
                made.append(detail["workpiece"])
            assert sorted(made) == ["wp-steel-1", "wp-steel-2", "wp-steel-3"]
            fourth = await _order(h, "produce a steel sheet with a hole")
            assert fourth["state"] == "refused"
            assert fourth["kind"] == "stock" and "no raw steel" in fourth["reason"]
    run(go())


def test_a_new_product_is_never_made_from_a_finished_one(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            first = await _order(h, "produce a wood nameplate")
            second = await _order(h, "produce a wood sheet with a hole")
            assert first["state"] == second["state"] == "done"
            assert first["workpiece"] != second["workpiece"]
            assert h.plant.state.workpieces[second["workpiece"]].features == ["drilled"]
    run(go())


def test_an_order_waits_for_stock_running_orders_hold(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            rows = [await h.mes.submit("polish wp-alu-2"),
                    await h.mes.submit("drill a hole into wp-alu-2")]
            seen = set()
            for _ in range(400):
                seen.add(h.store.order(rows[1]["id"])["state"])
                if h.store.order(rows[1]["id"])["state"] in ("done", "refused"):
                    break
                await asyncio.sleep(0.01)
            assert "waiting" in seen
            first = await h.mes.wait(rows[0]["id"], timeout_s=60)
            second = await h.mes.wait(rows[1]["id"], timeout_s=60)
            assert first["state"] == "done"
            # the piece came back polished: a named piece may be reworked
            assert second["state"] == "done", second["reason"]
            assert sorted(h.plant.state.workpieces["wp-alu-2"].features) == ["drilled", "polished"]
    run(go())


def test_an_order_as_json_runs_and_a_bad_one_is_refused_before_anything(tmp_path: Path
                                                                        ) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            good = Order(products=[ProductOrder(material="steel", features={
                "drilled": {"diameter_mm": 8}, "coated": {"color": "red"}})])
            detail = await _order(h, order=good)
            assert detail["state"] == "done", detail["reason"]
            applied = applied_parameters(h.plant.description, h.plant_calls(),
                                         detail["workpiece"])
            assert applied["drilled"]["diameter_mm"] == 8
            assert applied["coated"]["color"] == "red"
            before = len(h.store.orders())
            bad = Order(products=[ProductOrder(material="steel", features={
                "drilled": {"diameter_mm": 50}})])
            with pytest.raises(OrderError, match="diameter 50 mm: cnc_1 takes 1–20 mm"):
                await h.mes.submit(None, order=bad)
            assert len(h.store.orders()) == before
    run(go())


def test_orders_over_the_api(tmp_path: Path) -> None:
    import httpx as _httpx
    from fastapi.testclient import TestClient
    from mes_helpers import CONTROL

    from flexprod.mes.api import create_mes_app
    from flexprod.mes.executor import Mes
    from flexprod.mes.store import OrderStore
    from flexprod.model import load_description
    from flexprod.plant.service import create_control_app
    from flexprod.plant.simulator import SimulatedPlant
    from flexprod.twin.view import twin_from_description

    desc = load_description()
    sim = SimulatedPlant(desc)
    http = _httpx.AsyncClient(transport=_httpx.ASGITransport(app=create_control_app(sim)),
                              base_url=CONTROL)
    mes = Mes(OrderStore(tmp_path / "mes.db"), twin_from_description(desc, CONTROL),
              make_agents("planner"), http=http)
    with TestClient(create_mes_app(mes)) as client:
        schema = client.get("/orders/schema").json()
        drilled = schema["$defs"]["ProductOrder"]["properties"]["features"]["properties"][
            "drilled"]["properties"]["diameter_mm"]
        assert (drilled["minimum"], drilled["maximum"], drilled["x-unit"]) == (1, 20, "mm")
        bad = client.post("/orders", json={"order": {"products": [
            {"material": "steel", "features": {"drilled": {"diameter_mm": 50}}}]}})
        assert bad.status_code == 422 and bad.json()["error"]["type"] == "order"
        assert "cnc_1 takes 1–20 mm" in bad.json()["error"]["message"]
        both = client.post("/orders", json={"task": "drill a steel sheet", "order": {
            "products": [{"material": "steel", "features": {"drilled": {}}}]}})
        assert both.status_code == 422
        assert client.get("/orders").json() == []  # nothing was stored
        made = client.post("/orders", json={"order": {"products": [
            {"quantity": 2, "material": "wood", "features": {"coated": {"color": "green"}}}]}})
        assert made.status_code == 201
        order_id = made.json()["id"]
        for _ in range(3000):
            body = client.get(f"/orders/{order_id}").json()
            if body["state"] in ("done", "failed", "held", "refused"):
                break
            time.sleep(0.01)
        assert body["state"] == "done", body["reason"]
        assert len(body["workpieces"]) == 2 and len(body["jobs"]) == 2
        assert [o["id"] for o in client.get("/orders").json()] == [order_id]  # jobs hidden
        for product in body["summary"]["products"]:
            assert product["feature_params"]["coated"]["color"] == "green"
        assert body["understood"] == "2 × wood · coated green · to storage_1"
    run(http.aclose())
    mes.store.close()


def test_under_load_an_order_waits_then_is_refused_when_the_stock_was_used(tmp_path: Path
                                                                           ) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            rows = [await h.mes.submit("produce a steel sheet with a hole") for _ in range(4)]
            details = [await h.mes.wait(r["id"], timeout_s=120) for r in rows]
            states = [d["state"] for d in details]
            assert states == ["done", "done", "done", "refused"], [d["reason"] for d in details]
            events = [e["kind"] for e in h.store.events(rows[3]["id"])]
            assert "waiting" in events  # it waited while the steel was claimed
            assert details[3]["kind"] == "stock"
    run(go())


def test_the_event_log_shows_the_parameters(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "drill a 12 mm hole 3 mm deep into a steel sheet and "
                                     "coat it blue")
            assert detail["state"] == "done", detail["reason"]
            texts = [e["message"] for e in h.plant_calls()]
            assert any("hole of 12 mm, 3 mm deep" in t for t in texts), texts
            assert any("coated wp-steel-1 in blue" in t for t in texts), texts
            mes_log = [e["message"] for e in detail["events"]]
            assert any("hole of 12 mm" in t for t in mes_log)
    run(go())


def test_an_order_of_several_workpieces_resumes_after_a_restart(tmp_path: Path) -> None:
    from flexprod.model import load_description
    from flexprod.plant.simulator import SimulatedPlant

    plant = SimulatedPlant(load_description())

    async def first() -> int:
        async with harness(tmp_path / "m.db", agents=make_agents("planner"),
                           plant=plant) as h:
            row = await h.mes.submit("make two drilled aluminium sheets")
            for _ in range(2000):
                if len(h.plant_calls()) >= 12:
                    break
                await asyncio.sleep(0.005)
            assert h.store.order(row["id"])["state"] == "running"
            return int(row["id"])

    async def second(order_id: int) -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner"),
                           plant=plant) as h:
            detail = await h.mes.wait(order_id, timeout_s=60)
            assert detail["state"] == "done", detail["reason"]
            assert sorted(detail["workpieces"]) == ["wp-alu-1", "wp-alu-2"]
            for wp in detail["workpieces"]:
                assert plant.state.workpieces[wp].features == ["drilled"]
            assert len(h.store.orders(jobs=False)) == 1

    order_id = run(first())
    run(second(order_id))


def test_modules_are_idle_once_the_order_is_done(tmp_path: Path) -> None:
    """Found by a new user: ``flexprod status`` showed storage_1 and the robot busy after
    every order (a call's answer carried its module's status taken while the call still
    held the module, and the MES kept that)."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "produce a steel sheet with a hole")
            assert detail["state"] == "done", detail["reason"]
            answers = [c["result"]["status"] for c in detail["calls"]]
            assert answers and not any(status["busy"] for status in answers)
            seen = await h.mes.mirror.bodies(sync=False)
            assert {m: b["busy"] for m, b in seen.items() if b["busy"]} == {}
    run(go())


def test_a_colour_left_loaded_by_an_earlier_order_is_the_products_colour(
        tmp_path: Path) -> None:
    """Found by trying wordings: an order that asks for no colour was painted with the red
    an earlier order had loaded, and its product said no colour at all."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            first = await _order(h, "a red coated steel sheet")
            assert first["state"] == "done", first["reason"]
            second = await _order(h, "a coated aluminium sheet")
            assert second["state"] == "done", second["reason"]
            assert not any(c["functionality"] == "select_color" for c in second["calls"])
            (product,) = second["summary"]["products"]
            assert product["feature_params"]["coated"]["color"] == "red"
    run(go())

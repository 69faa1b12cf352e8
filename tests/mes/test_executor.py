"""The executor end to end, in process: plant control services over ASGI, MES, SQLite."""

from __future__ import annotations

from pathlib import Path

import pytest
from mes_helpers import harness, run

from flexprod.errors import ExecutionError, MesError
from flexprod.mes.executor import order_summary
from flexprod.mes.store import OrderStore

STEEL_HOLE = "produce a steel sheet with a hole"


def test_steel_sheet_with_a_hole_is_made_and_stored(tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db") as h:
            order = await h.mes.submit(STEEL_HOLE)
            detail = await h.mes.wait(order["id"], timeout_s=30)
            summary = order_summary(detail)
            assert summary["outcome"] == "done", summary
            assert [s["skill"] for s in summary["plan"]] == \
                ["S1", "T1", "I1", "T1", "M1", "T1", "I3", "T1", "S2"]
            wp = summary["workpiece"]
            assert wp["material"] == "steel"
            assert wp["features"] == ["drilled"]
            assert set(wp["checks"]) == {"raw_material_checked", "quality_tested"}
            assert wp["location"]["module"] == "storage_1"
            assert wp["location"]["place"] != "port"
            # the plant agrees
            loc = h.plant.state.location(wp["id"])
            assert (loc.module, loc.place) == (wp["location"]["module"], wp["location"]["place"])
            assert summary["calls"] == len(h.plant_calls())
            assert all(c["state"] == "done" for c in detail["calls"])
            assert summary["makespan_s"] > 0
            assert all(s["state"] == "done" for s in detail["steps"])

    run(main())


TEN_TASKS = [
    "produce a steel sheet with a hole",
    "produce a steel nameplate and there should be a painted logo",
    "produce a polished steel sheet",
    "produce an aluminium sheet with a hole",
    "engrave a logo into an aluminium sheet",
    "produce a coated aluminium sheet",
    "produce a wooden sheet with a hole",
    "engrave a logo into a wooden sheet",
    "produce a plastic sheet with a hole",
    "produce a plastic nameplate with a painted logo",
]


def test_ten_concurrent_orders_all_complete_without_sharing_a_workpiece(tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db") as h:
            orders = [await h.mes.submit(t) for t in TEN_TASKS]
            details = [await h.mes.wait(o["id"], timeout_s=60) for o in orders]
            summaries = [order_summary(d) for d in details]
            assert [s["outcome"] for s in summaries] == ["done"] * 10, \
                [(s["outcome"], s["reason"]) for s in summaries]
            wps = [s["workpiece"]["id"] for s in summaries]
            assert len(set(wps)) == 10
            h.plant.state.check_invariant()
            for s in summaries:
                loc = h.plant.state.location(s["workpiece"]["id"])
                assert loc.module == "storage_1" and loc.place != "port"
            # no call was executed twice: as many plant calls as successful MES calls
            done_calls = [c for d in details for c in d["calls"] if c["state"] == "done"]
            assert len(done_calls) == len(h.plant_calls())
            # the orders overlapped in plant time: the makespan is shorter than the sum
            total = sum(s["makespan_s"] for s in summaries)
            assert h.plant.clock.makespan < total

    run(main())


def test_an_order_cancelled_before_it_starts_runs_nothing(tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db") as h:
            order = await h.mes.submit(STEEL_HOLE)
            await h.mes.cancel(order["id"])  # before its task got to run
            detail = await h.mes.wait(order["id"], timeout_s=30)
            assert detail["state"] == "cancelled"
            assert h.plant_calls() == [] and h.agents.manager_calls == 0

    run(main())


def test_the_store_migrates_and_keeps_everything_on_disk(tmp_path: Path) -> None:
    from flexprod.mes.store import MIGRATIONS, OrderStore

    store = OrderStore(tmp_path / "m.db")
    assert store.schema_version == len(MIGRATIONS) and store.journal_mode == "wal"
    oid = store.create_order("a task")
    instance = store.instance_id
    store.close()
    again = OrderStore(tmp_path / "m.db")
    assert again.instance_id == instance and again.order(oid)["state"] == "received"
    assert again.idempotency_key(oid, 2, 3, 1) == f"mes-{instance}-o{oid}-s2-c3-a1"
    again.close()


def test_a_generated_plant_with_two_robots_runs_concurrent_orders(tmp_path: Path) -> None:
    """Nothing assumes the reference plant: more modules, two robots, the same MES."""
    from flexprod.mes.agents import make_agents
    from flexprod.model.generate import generate_plant

    desc = generate_plant(n_cnc=2, n_robots=2, n_painting=1, n_laser=1, n_inspection=2,
                          n_storage=1, stock_per_material=2)
    tasks = ["produce a steel sheet with a hole", "produce a polished aluminium sheet",
             "engrave a logo into a wooden sheet", "produce a plastic sheet with a hole",
             "produce a coated steel sheet", "drill a hole into an aluminium sheet"]

    async def main() -> None:
        async with harness(tmp_path / "mes.db", description=desc,
                           agents=make_agents("planner")) as h:
            orders = [await h.mes.submit(t) for t in tasks]
            details = [await h.mes.wait(o["id"], timeout_s=60) for o in orders]
            assert [d["state"] for d in details] == ["done"] * len(tasks), \
                [d["reason"] for d in details]
            h.plant.state.check_invariant()
            robots = {c["module"] for d in details for c in d["calls"]
                      if c["module"].startswith("robotino")}
            assert robots  # transports ran on the generated robots

    run(main())


def test_a_torn_status_snapshot_is_read_again(tmp_path: Path) -> None:
    """A workpiece seen at two modules (it moved between two reads) is never planned on."""
    import httpx

    from flexprod.mes.plant_client import PlantClient
    from flexprod.model import load_description
    from flexprod.twin.view import twin_from_description

    twin = twin_from_description(load_description(), "http://plant.test")
    reads = {"n": 0}

    def handler(request: httpx.Request) -> httpx.Response:
        module = request.url.path.split("/")[1]
        wp = {"id": "wp-1", "material": "steel"}
        places = {m.id: {p.name: None for p in m.places} for m in twin.description.modules}
        body: dict = {"module": module, "vars": {}, "places": places[module], "workpieces": {}}
        if module == "robotino_7":
            reads["n"] += 1
            if reads["n"] == 1:  # first round: the robot still shows it on its tray
                body["places"]["tray"] = "wp-1"
                body["workpieces"] = {"wp-1": wp}
        if module == "cnc_1":
            body["places"]["port"] = "wp-1"
            body["workpieces"] = {"wp-1": wp}
        return httpx.Response(200, json=body)

    async def main() -> None:
        client = PlantClient(twin, httpx.AsyncClient(transport=httpx.MockTransport(handler)))
        state = await client.live_state()
        assert reads["n"] == 2
        assert state.location("wp-1").module == "cnc_1"
        assert state.places["robotino_7"]["tray"] is None

    run(main())


def test_a_database_that_cannot_be_created_is_a_mes_error(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(MesError, match="MES database .*open failed"):
        OrderStore(blocker / "mes.db")


def test_the_plant_client_posts_only_to_functionality_urls() -> None:
    """The twin's status and events URLs may be read, never called."""
    import httpx

    from flexprod.mes.plant_client import PlantClient
    from flexprod.model import load_description
    from flexprod.twin.view import twin_from_description

    desc = load_description()
    twin = twin_from_description(desc, "http://plant.test")
    sent: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        sent.append(str(request.url))
        return httpx.Response(200, json={"ok": True})

    async def main() -> None:
        client = PlantClient(twin, httpx.AsyncClient(transport=httpx.MockTransport(handler)))
        for url in (twin.status_urls["cnc_1"], twin.events_url, "http://evil.test/x"):
            with pytest.raises(ExecutionError, match="holds no functionality"):
                await client.call(str(url), {}, "k")
        ok = await client.call(twin.functionality_urls[("cnc_1", "close_door")], {}, "k")
        assert ok.ok and sent == [twin.functionality_urls[("cnc_1", "close_door")]]

    run(main())

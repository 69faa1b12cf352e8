"""Issue 10: disturbances a real plant has, and the recovery the MES chooses from the live
state and the twin's policies (rework, scrap and replace, route around, wait and retry, bring
back to storage, hold with an alert naming where every workpiece is)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import httpx
from mes_helpers import CONTROL, harness, run

from flexprod.agents.types import SkillStep
from flexprod.mes.agents import make_agents
from flexprod.mes.executor import Mes
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.description import PlantDescription, reference_plant_path
from flexprod.model.recovery import RecoveryPolicy
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.twin.view import twin_from_description

REDUNDANT = reference_plant_path().parent / "ias_lab_redundant.yaml"


def _kinds(detail: dict[str, Any]) -> list[str]:
    return [e["kind"] for e in detail["events"]]


def _recoveries(detail: dict[str, Any]) -> list[tuple[str, str]]:
    return [(e["data"]["cause"], e["data"]["action"]) for e in detail["events"]
            if e["kind"] == "recovery"]


def _calls(detail: dict[str, Any], name: str) -> list[dict[str, Any]]:
    return [c for c in detail["calls"] if c["functionality"] == name]


async def _order(h: Any, task: str, *faults: dict[str, Any]) -> dict[str, Any]:
    for fault in faults:
        r = await h.http.post("/faults", json=fault)
        assert r.status_code == 201, r.text
    order = await h.mes.submit(task)
    return await h.mes.wait(order["id"], timeout_s=60)


def test_a_failed_paint_check_is_reworked(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "coat a steel sheet red", {
                "module": "inspection_1", "functionality": "test_quality", "mode": "defect",
                "feature": "coated"})
            assert detail["state"] == "done", detail["reason"]
            assert _recoveries(detail) == [("quality_defect", "rework")]
            assert len(_calls(detail, "coat")) == 2
            assert [c["params"]["color"] for c in _calls(detail, "select_color")] == \
                ["red", "red"]
            wp = h.plant.state.workpieces[detail["workpiece"]]
            assert "coated" in wp.features and "quality_tested" in wp.checks
            assert h.plant.state.location(wp.id).module == "storage_1"
    run(go())


def test_faulty_material_is_scrapped_and_replaced_from_new_stock(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "produce a steel sheet with a hole", {
                "module": "inspection_1", "functionality": "check_raw_material",
                "mode": "faulty_material"})
            assert detail["state"] == "done", detail["reason"]
            assert _recoveries(detail) == [("faulty_material", "scrap_and_replace")]
            state = h.plant.state
            assert state.workpieces["wp-steel-1"].rejected
            assert state.location("wp-steel-1").module == "storage_1"  # scrapped into storage
            assert detail["workpiece"] == "wp-steel-2"
            assert "drilled" in state.workpieces["wp-steel-2"].features
            assert detail["summary"]["workpiece"]["id"] == "wp-steel-2"
            # a rejected piece is never stock again: the next order takes wp-steel-3
            nxt = await _order(h, "produce a steel sheet with a hole")
            assert nxt["state"] == "done" and nxt["workpiece"] == "wp-steel-3"
    run(go())


def test_a_broken_tool_without_a_second_cnc_brings_the_piece_back_and_alerts(
        tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "produce a steel sheet with a hole", {
                "module": "cnc_1", "functionality": "drill", "mode": "broken_tool"})
            assert detail["state"] == "held"
            assert _recoveries(detail) == [("broken_tool", "return_to_storage")]
            alert = next(e for e in detail["events"] if e["kind"] == "alert")
            assert alert["data"]["cause"] == "broken_tool"
            assert alert["data"]["workpieces"] == {"wp-steel-1": "storage_1/A1"}
            assert "tool is broken" in detail["reason"]
            # the status says what the module cannot do, as a real machine would
            status = (await h.http.get("/cnc_1/status")).json()
            assert [u["cause"] for u in status["unavailable"]] == ["broken_tool"]
            # drilling was tried once: no operator re-plan of a broken tool
            assert len(_calls(detail, "drill")) == 1
    run(go())


def test_a_held_order_whose_piece_went_back_to_storage_is_finished_on_request(
        tmp_path: Path) -> None:
    """Found by a new user: after a broken tool the piece is brought back and the order
    held; once the tool is fixed, ``recover`` answered "return_to_storage: wp-alu-1 is
    already in storage" and held it again (the last recovery had been a return, and a
    return is only ever continued by returning)."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            held = await _order(h, "drill a hole in an aluminium sheet", {
                "module": "cnc_1", "functionality": "drill", "mode": "broken_tool"})
            assert held["state"] == "held"
            assert h.plant.state.location("wp-alu-1").module == "storage_1"
            await h.http.delete("/faults")
            await h.mes.recover(held["id"])
            done = await h.mes.wait(held["id"], timeout_s=60)
            assert done["state"] == "done", done["reason"]
            assert h.plant.state.workpieces["wp-alu-1"].features == ["drilled"]
            assert h.plant.state.location("wp-alu-1").module == "storage_1"
            assert _recoveries(done)[-1] == ("refused", "rework")
    run(go())


def _redundant() -> PlantDescription:
    return load_description(REDUNDANT)


def test_the_variant_plant_has_two_robots_and_two_cncs() -> None:
    desc = _redundant()
    kinds = [m.kind for m in desc.modules]
    assert kinds.count("transport") == 2 and kinds.count("cnc") == 2


def test_a_broken_tool_is_routed_around_to_the_second_cnc(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", description=_redundant(),
                           agents=make_agents("planner")) as h:
            detail = await _order(h, "produce a steel sheet with a hole", {
                "module": "cnc_1", "functionality": "drill", "mode": "broken_tool"})
            assert detail["state"] == "done", detail["reason"]
            assert _recoveries(detail) == [("broken_tool", "route_around")]
            drills = _calls(detail, "drill")
            assert [(c["module"], c["state"]) for c in drills] == \
                [("cnc_1", "failed"), ("cnc_2", "done")]
            # the piece was got out of cnc_1 first (stopped mid-process, door closed)
            release = [c["functionality"] for c in detail["calls"]
                       if c["module"] == "cnc_1" and c["state"] == "done"][-3:]
            assert sorted(release) == ["open_door", "stop_spindle", "unclamp"]
            assert "drilled" in h.plant.state.workpieces["wp-steel-1"].features
    run(go())


def test_a_recharging_robot_is_waited_for(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            plain = await _order(h, "produce a steel sheet with a hole")
            detail = await _order(h, "produce a steel sheet with a hole",
                                  {"module": "robotino_7", "mode": "recharge", "for_s": 120})
            assert detail["state"] == "done", detail["reason"]
            failed = [e for e in detail["events"] if e["kind"] == "call_failed"]
            assert [e["data"]["cause"] for e in failed] == ["recharge"]
            assert "retry" in _kinds(detail) and not _recoveries(detail)
            # the charge took its time on the robot's timeline: the retry starts 120 s later
            calls = sorted(detail["calls"], key=lambda c: (c["step_idx"], c["idx"], c["attempt"]))
            retry = next(i for i, c in enumerate(calls) if c["attempt"] == 2)
            before = [c for c in calls[:retry] if c["state"] == "done"][-1]
            assert calls[retry]["started_s"] - before["finished_s"] >= 120
            assert plain["state"] == "done"
    run(go())


def test_a_non_retryable_fault_mid_transport_goes_on_from_the_tray(tmp_path: Path) -> None:
    """Issue 10's reproduction: a non-retryable fault on ``unload`` mid-transport could not
    be re-planned ("there is no workpiece to work on; it is at robotino_7/tray")."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner")) as h:
            detail = await _order(h, "produce a steel sheet with a hole", {
                "module": "robotino_7", "functionality": "unload", "mode": "once",
                "retryable": False})
            assert detail["state"] == "done", detail["reason"]
            # the robot that failed still carries the piece: it goes on from its tray
            assert _recoveries(detail) == [("fault", "route_around")]
            recovery = next(e for e in detail["events"] if e["kind"] == "recovery")
            assert recovery["data"]["steps"][0]["params"]["from"] == "robotino_7"
            assert "drilled" in h.plant.state.workpieces["wp-steel-1"].features
    run(go())


def test_a_policy_in_the_twin_decides(tmp_path: Path) -> None:
    """The policies are data in the twin: a plant that says ``hold`` for quality defects
    holds the order where it is, with the alert, instead of reworking."""
    desc = load_description().model_copy(update={"recovery": RecoveryPolicy.model_validate(
        {"causes": {"quality_defect": ["hold"]}})})

    async def go() -> None:
        async with harness(tmp_path / "m.db", description=desc,
                           agents=make_agents("planner")) as h:
            assert h.twin.description.recovery.actions("quality_defect") == ["hold"]
            detail = await _order(h, "coat a steel sheet red", {
                "module": "inspection_1", "functionality": "test_quality", "mode": "defect"})
            assert detail["state"] == "held"
            assert "wp-steel-1 is at inspection_1/port" in detail["reason"]
            assert _recoveries(detail) == []
    run(go())


def test_a_held_order_is_recovered_or_cancelled_with_its_piece_back(tmp_path: Path) -> None:
    """``POST /orders/{id}/recover`` finishes a held order once the plant can; ``cancel`` of
    a held order brings its workpiece back to storage (it used to answer 409)."""
    desc = load_description().model_copy(update={"recovery": RecoveryPolicy.model_validate(
        {"causes": {"fault": ["hold"]}})})

    async def go() -> None:
        async with harness(tmp_path / "m.db", description=desc,
                           agents=make_agents("planner")) as h:
            fault = {"module": "cnc_1", "functionality": "drill", "mode": "always"}
            first = await _order(h, "produce a steel sheet with a hole", fault)
            assert first["state"] == "held" and "cnc_1/port" in first["reason"]
            await h.http.delete("/faults")
            await h.mes.recover(first["id"])
            done = await h.mes.wait(first["id"], timeout_s=60)
            assert done["state"] == "done", done["reason"]
            assert "drilled" in h.plant.state.workpieces["wp-steel-1"].features

            second = await _order(h, "produce an aluminium sheet with a hole", fault)
            assert second["state"] == "held"
            await h.mes.cancel(second["id"])
            cancelled = await h.mes.wait(second["id"], timeout_s=60)
            assert cancelled["state"] == "cancelled"
            assert "brought back to storage" in cancelled["reason"]
            assert h.plant.state.location("wp-alu-1").module == "storage_1"
    run(go())


def test_a_short_plant_outage_is_waited_out(tmp_path: Path) -> None:
    """Issue 10's reproduction: an outage of 0.2 s failed the order at once (one resend,
    no backoff). The MES backs off and resends with the same key."""
    async def go() -> None:
        desc = load_description()
        sim = SimulatedPlant(desc)
        real = httpx.ASGITransport(app=create_control_app(sim))
        outage: dict[str, float] = {"until": 0.0, "calls": 0}

        async def handle(request: httpx.Request) -> httpx.Response:
            loop = asyncio.get_running_loop()
            if "/functionalities/" in request.url.path:
                outage["calls"] += 1
                if outage["calls"] == 6:
                    outage["until"] = loop.time() + 0.2
            if loop.time() < outage["until"]:
                raise httpx.ConnectError("connection refused", request=request)
            return await real.handle_async_request(request)

        http = httpx.AsyncClient(transport=httpx.MockTransport(handle), base_url=CONTROL)
        store = OrderStore(tmp_path / "m.db")
        mes = Mes(store, twin_from_description(desc, CONTROL), make_agents("planner"),
                  http=http)
        await mes.start()
        try:
            order = await mes.submit("produce a steel sheet with a hole")
            detail = await mes.wait(order["id"], timeout_s=30)
            assert detail["state"] == "done", detail["reason"]
            assert "resend" in _kinds(detail) or "call_failed" in _kinds(detail)
            assert outage["until"] > 0
        finally:
            await mes.close()
            await http.aclose()
            store.close()
    run(go())


def test_an_operator_is_shown_the_modules_recent_events(tmp_path: Path) -> None:
    """A model operator re-planning after a fault sees it in the paper's log form."""
    from flexprod.agents.prompts import operator_prompt

    async def go() -> None:
        async with harness(tmp_path / "m.db") as h:
            detail = await _order(h, "produce a steel sheet with a hole", {
                "module": "cnc_1", "functionality": "drill", "mode": "once",
                "retryable": False})
            assert detail["state"] == "done", detail["reason"]
            replans = [seen for (module, _), seen in zip(h.agents.operator_calls,
                                                         h.agents.events_seen, strict=True)
                       if module == "cnc_1"]
            assert len(replans) == 2
            assert any("failed in drill" in line for line in replans[1])
            assert all(line.startswith("[cnc_1] [") for line in replans[1])
            prompt = operator_prompt(h.twin, SkillStep(skill="M1", module="cnc_1"),
                                     h.plant.state, replans[1])
            assert "Recent events of the module:\n[cnc_1]" in prompt
    run(go())


def test_a_held_module_is_planned_around_when_the_plant_has_another(tmp_path: Path) -> None:
    """Held never jams: with a second CNC, a later order is planned on it instead of
    waiting for the held piece in the first."""
    desc = _redundant().model_copy(update={"recovery": RecoveryPolicy.model_validate(
        {"causes": {"fault": ["hold"]}})})

    async def go() -> None:
        async with harness(tmp_path / "m.db", description=desc,
                           agents=make_agents("planner")) as h:
            first = await _order(h, "produce a steel sheet with a hole", {
                "module": "cnc_1", "functionality": "drill", "mode": "always"})
            assert first["state"] == "held" and "cnc_1/port" in first["reason"]
            await h.http.delete("/faults")
            second = await _order(h, "drill a hole into an aluminium sheet")
            assert second["state"] == "done", second["reason"]
            assert "waiting" not in _kinds(second)
            assert {c["module"] for c in _calls(second, "drill")} == {"cnc_2"}
    run(go())


class _Counting(httpx.AsyncBaseTransport):
    def __init__(self, inner: httpx.AsyncBaseTransport) -> None:
        self.inner, self.reads = inner, 0

    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        if request.method == "GET" and request.url.path.endswith("/status"):
            self.reads += 1
        return await self.inner.handle_async_request(request)


def _status_reads(tmp_path: Path, desc: PlantDescription) -> list[int]:
    async def go() -> list[int]:
        sim = SimulatedPlant(desc)
        counting = _Counting(httpx.ASGITransport(app=create_control_app(sim)))
        http = httpx.AsyncClient(transport=counting, base_url=CONTROL)
        store = OrderStore(tmp_path / f"{desc.id}.db")
        mes = Mes(store, twin_from_description(desc, CONTROL), make_agents("planner"),
                  http=http)
        await mes.start()
        reads = []
        try:
            for task in ("produce a steel sheet with a hole",
                         "produce a steel nameplate and there should be a painted logo"):
                before = counting.reads
                detail = await mes.wait((await mes.submit(task))["id"], timeout_s=60)
                assert detail["state"] == "done", detail["reason"]
                reads.append(counting.reads - before)
        finally:
            await mes.close()
            await http.aclose()
            store.close()
        return reads
    return run(go())


def test_status_reads_do_not_grow_with_the_plant(tmp_path: Path) -> None:
    """Issue 10 part 7: an order read every module at every step (66 status reads on the
    reference plant, 93% of a 50-module order's time). Now it reads what changed."""
    from flexprod.model.generate import generate_plant

    small = _status_reads(tmp_path, load_description())
    big = _status_reads(tmp_path, generate_plant())
    assert small[1] <= 6  # a transport's destination, once per transport
    assert big[1] <= small[1] + 1
    assert big[0] >= 50  # the first order sees the whole plant once


def test_a_module_reported_down_is_planned_around_from_the_start(tmp_path: Path) -> None:
    """An order planned while cnc_1 is offline goes to cnc_2 at once (no wasted transport,
    no recovery); on the reference plant it is planned as usual (and recovered there)."""
    async def go() -> None:
        async with harness(tmp_path / "m.db", description=_redundant(),
                           agents=make_agents("planner")) as h:
            await h.http.post("/faults", json={"module": "cnc_1", "mode": "offline"})
            detail = await _order(h, "produce a steel sheet with a hole")
            assert detail["state"] == "done", detail["reason"]
            assert not _recoveries(detail)
            assert not [c for c in detail["calls"] if c["module"] == "cnc_1"]
            assert any(s["params"].get("to") == "cnc_2" for s in detail["steps"])
    run(go())

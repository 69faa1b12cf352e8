"""Faults: retry once when retryable, re-plan from the live state, hold with the reason;
lost answers and a crash mid-call are healed with the same idempotency key."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import httpx
from mes_helpers import CONTROL, ScriptedAgents, harness, run

from flexprod.agents.types import FunctionalityCall, OperatorPlan, SkillStep
from flexprod.mes.executor import Mes, order_summary
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.state import PlantState
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.twin.view import TwinPlant, twin_from_description

TASK = "produce a steel sheet with a hole"


def _plant_events(h: Any, kind: str, functionality: str | None = None) -> list[dict[str, Any]]:
    return [e.to_dict() for e in h.plant.events.since(0) if e.kind == kind
            and (functionality is None or e.functionality == functionality)]


def test_a_retryable_fault_is_retried_once_and_the_order_completes(tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db") as h:
            r = await h.http.post("/faults", json={"module": "cnc_1", "functionality": "drill",
                                                   "mode": "once"})
            assert r.status_code == 201
            order = await h.mes.submit(TASK)
            detail = await h.mes.wait(order["id"], timeout_s=30)
            assert detail["state"] == "done", detail["reason"]
            drills = [c for c in detail["calls"] if c["functionality"] == "drill"]
            assert [(c["attempt"], c["state"], c["http_status"]) for c in drills] == \
                [(1, "failed", 503), (2, "done", 200)]
            assert drills[0]["idempotency_key"] != drills[1]["idempotency_key"]
            assert len(_plant_events(h, "fault", "drill")) == 1
            assert len(_plant_events(h, "call", "drill")) == 1
            assert order_summary(detail)["workpiece"]["features"] == ["drilled"]

    run(main())


def test_a_permanent_fault_is_replanned_then_the_order_is_held_with_the_place(
        tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db") as h:
            await h.http.post("/faults", json={"module": "cnc_1", "functionality": "drill",
                                               "mode": "always"})
            order = await h.mes.submit(TASK)
            detail = await h.mes.wait(order["id"], timeout_s=30)
            assert detail["state"] == "held"
            # no other CNC: the recovery brought the piece back to storage, then held
            assert "drill" in detail["reason"] and "brought back to storage" in detail["reason"]
            assert "wp-steel-1 is at storage_1/A1" in detail["reason"]
            assert [s["state"] for s in detail["steps"]][4] == "failed"
            assert [(s["skill"], s["state"]) for s in detail["steps"][5:]] == \
                [("T1", "done"), ("S2", "done")]
            # the CNC was made ready to hand the piece over with its functions that work
            release = [c["functionality"] for c in detail["calls"] if c["step_idx"] == 5]
            assert release[:3] == ["stop_spindle", "unclamp", "open_door"]
            # not retried as it is (not retryable), re-planned once by the operator
            drills = [c for c in detail["calls"] if c["functionality"] == "drill"]
            assert [(c["round"], c["attempt"]) for c in drills] == [(1, 1), (2, 1)]
            assert any(e["kind"] == "replan" for e in detail["events"])
            assert order_summary(detail)["workpiece"]["location"] == \
                {"module": "storage_1", "place": "A1"}
            assert h.store.location(detail["workpiece"])["module"] == "storage_1"
            assert all(c["state"] in ("done", "failed", "superseded") for c in detail["calls"])

    run(main())


def test_a_409_from_the_plant_makes_the_operator_replan(tmp_path: Path) -> None:
    bad_once: dict[str, bool] = {"done": False}

    def override(step: SkillStep, twin: TwinPlant, state: PlantState) -> OperatorPlan | None:
        if step.skill == "T1" and not bad_once["done"]:
            bad_once["done"] = True  # unload with an empty tray: the plant refuses (409)
            url = twin.url(step.module, "unload")
            assert url is not None
            return OperatorPlan(module=step.module, skill=step.skill, calls=[
                FunctionalityCall(step=1, action="unload", url=url)])
        return None

    async def main() -> None:
        agents = ScriptedAgents(operator_override=override)
        async with harness(tmp_path / "mes.db", agents=agents) as h:
            order = await h.mes.submit(TASK)
            detail = await h.mes.wait(order["id"], timeout_s=30)
            assert detail["state"] == "done", detail["reason"]
            first = detail["calls"][1]
            assert (first["functionality"], first["http_status"], first["state"]) == \
                ("unload", 409, "failed")
            assert len(_plant_events(h, "refused")) == 1

    run(main())


def test_a_url_the_twin_does_not_hold_is_never_called(tmp_path: Path) -> None:
    def override(step: SkillStep, twin: TwinPlant, state: PlantState) -> OperatorPlan | None:
        return OperatorPlan(module=step.module, skill=step.skill, calls=[
            FunctionalityCall(step=1, action="retrieve", url="http://evil.test/steal")])

    async def main() -> None:
        async with harness(tmp_path / "mes.db",
                           agents=ScriptedAgents(operator_override=override)) as h:
            order = await h.mes.submit(TASK)
            detail = await h.mes.wait(order["id"], timeout_s=30)
            assert detail["state"] == "held" and "evil.test" in detail["reason"]
            assert detail["calls"] == [] and h.plant_calls() == []

    run(main())


class _LoseAnswers(httpx.AsyncBaseTransport):
    """Forwards to the plant; for the listed functionalities, the first answer is lost."""

    def __init__(self, inner: httpx.AsyncBaseTransport, lose: set[str],
                 hang: set[str] | None = None) -> None:
        self.inner, self.lose, self.hang = inner, set(lose), set(hang or ())
        self.hung = asyncio.Event()

    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        resp = await self.inner.handle_async_request(request)
        name = request.url.path.rsplit("/", 1)[-1]
        if request.method == "POST" and name in self.lose:
            self.lose.discard(name)
            raise httpx.ReadTimeout("the answer was lost", request=request)
        if request.method == "POST" and name in self.hang:
            self.hang.discard(name)
            self.hung.set()
            await asyncio.Event().wait()  # the MES "dies" with this call in flight
        return resp


def test_a_lost_answer_is_resent_with_the_same_key_and_not_executed_twice(
        tmp_path: Path) -> None:
    async def main() -> None:
        desc = load_description()
        sim = SimulatedPlant(desc)
        transport = _LoseAnswers(httpx.ASGITransport(app=create_control_app(sim)),
                                 {"drill", "load"})
        http = httpx.AsyncClient(transport=transport, base_url=CONTROL)
        store = OrderStore(tmp_path / "mes.db")
        mes = Mes(store, twin_from_description(desc, CONTROL), ScriptedAgents(), http=http)
        await mes.start()
        order = await mes.submit(TASK)
        detail = await mes.wait(order["id"], timeout_s=30)
        await mes.close()
        await http.aclose()
        assert detail["state"] == "done", detail["reason"]
        drills = [c for c in detail["calls"] if c["functionality"] == "drill"]
        assert len(drills) == 1 and drills[0]["result"]["replayed"] is True
        plant_drills = [e for e in sim.events.since(0) if e.kind == "call"
                        and e.functionality == "drill"]
        assert len(plant_drills) == 1
        assert any(e["kind"] == "resend" for e in detail["events"])

    run(main())


def test_a_crash_mid_call_resumes_with_the_same_key(tmp_path: Path) -> None:
    async def main() -> None:
        desc = load_description()
        sim = SimulatedPlant(desc)
        app = create_control_app(sim)
        twin = twin_from_description(desc, CONTROL)
        db = tmp_path / "mes.db"
        # first life: dies while select_tool is in flight (the plant has executed it)
        transport = _LoseAnswers(httpx.ASGITransport(app=app), set(), {"select_tool"})
        http = httpx.AsyncClient(transport=transport, base_url=CONTROL)
        store = OrderStore(db)
        mes = Mes(store, twin, ScriptedAgents(), http=http)
        await mes.start()
        order = await mes.submit(TASK)
        await asyncio.wait_for(transport.hung.wait(), 30)
        await mes.close()
        await http.aclose()
        inflight = [c for c in store.calls(order["id"]) if c["state"] == "sent"]
        assert [c["functionality"] for c in inflight] == ["select_tool"]
        assert store.order(order["id"])["state"] == "running"
        store.close()
        # second life on the same file
        http = httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url=CONTROL)
        store = OrderStore(db)
        mes = Mes(store, twin, ScriptedAgents(), http=http)
        assert await mes.start() == [order["id"]]
        detail = await mes.wait(order["id"], timeout_s=30)
        await mes.close()
        await http.aclose()
        assert detail["state"] == "done", detail["reason"]
        assert all(c["state"] == "done" for c in detail["calls"])
        keys = [c["idempotency_key"] for c in detail["calls"]]
        assert len(keys) == len(set(keys))
        sel = [c for c in detail["calls"] if c["functionality"] == "select_tool"]
        assert sel[0]["idempotency_key"] == inflight[0]["idempotency_key"]
        assert sel[0]["result"]["replayed"] is True
        plant_calls = [e for e in sim.events.since(0) if e.kind == "call"]
        assert len(plant_calls) == len(detail["calls"])  # nothing executed twice
        sim.state.check_invariant()
        store.close()

    run(main())

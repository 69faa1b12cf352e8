"""Closed loop (issue 10, part 1): the MES checks what really happened after every step.

A call answered "ok" whose effect the plant does not show is a fault (``effect_missing``),
never done; an order is done only when its product is observed as ordered.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
from mes_helpers import CONTROL, run

from flexprod.mes.agents import make_agents
from flexprod.mes.executor import Mes
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.model.recovery import RecoveryPolicy
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.twin.view import twin_from_description


@contextlib.asynccontextmanager
async def _mes_over(transport: httpx.AsyncBaseTransport, tmp_path: Path
                    ) -> AsyncIterator[Mes]:
    """An MES with the real agents whose plant is reached through ``transport``."""
    desc = load_description()
    async with httpx.AsyncClient(transport=transport, base_url=CONTROL) as http:
        mes = Mes(OrderStore(tmp_path / "m.db"), twin_from_description(desc, CONTROL),
                  make_agents("planner"), http=http)
        await mes.start()
        try:
            yield mes
        finally:
            await mes.close()
            mes.store.close()


async def _one_order(transport: httpx.AsyncBaseTransport, tmp_path: Path,
                     task: str) -> dict[str, Any]:
    async with _mes_over(transport, tmp_path) as mes:
        return await mes.wait((await mes.submit(task))["id"], timeout_s=60)


def _liar(app: Any, lie_about: str) -> httpx.AsyncBaseTransport:
    """The plant's control services, except that one URL answers 200 {"ok": true} and does
    nothing (a listener that is not the machine)."""
    real = httpx.ASGITransport(app=app)

    async def handle(request: httpx.Request) -> httpx.Response:
        if request.url.path == lie_about:
            return httpx.Response(200, json={"ok": True})
        return await real.handle_async_request(request)

    return httpx.MockTransport(handle)


def test_an_ok_without_effect_is_never_done(tmp_path: Path) -> None:
    async def go() -> None:
        sim = SimulatedPlant(load_description())
        transport = _liar(create_control_app(sim), "/cnc_1/functionalities/drill")
        detail = await _one_order(transport, tmp_path, "produce a steel sheet with a hole")
        assert detail["state"] == "held", detail["reason"]
        assert "effect_missing" in detail["reason"] and "drilled" in detail["reason"]
        # the recovery brought the stranded piece back; the alert says where it is
        assert "wp-steel-1 is at storage_1/A1" in detail["reason"]
        assert sim.state.places["storage_1"]["A1"] == "wp-steel-1"
        assert "drilled" not in sim.state.workpieces["wp-steel-1"].features
        kinds = [e["kind"] for e in detail["events"]]
        # tried again, then returned the piece, then held with an alert
        assert kinds.index("replan") < kinds.index("recovery") < kinds.index("alert")
    run(go())


def test_a_step_whose_effect_shows_is_done(tmp_path: Path) -> None:
    async def go() -> None:
        sim = SimulatedPlant(load_description())
        detail = await _one_order(httpx.ASGITransport(app=create_control_app(sim)), tmp_path,
                                  "drill a 9 mm hole into a steel sheet")
        assert detail["state"] == "done", detail["reason"]
        assert not [e for e in detail["events"] if e["kind"] == "effect_missing"]
    run(go())


def test_a_step_done_with_other_parameters_is_not_done(tmp_path: Path) -> None:
    """Between the MES and the CNC something drops the diameter: the plant drills its default
    6 mm. The events the plant returns show it, so the step is not done."""
    async def go() -> None:
        desc = load_description()
        sim = SimulatedPlant(desc)
        real = httpx.ASGITransport(app=create_control_app(sim))

        async def handle(request: httpx.Request) -> httpx.Response:
            if request.url.path == "/cnc_1/functionalities/drill":
                request = httpx.Request(request.method, request.url,
                                        headers=request.headers, json={})
            return await real.handle_async_request(request)

        detail = await _one_order(httpx.MockTransport(handle), tmp_path,
                                  "drill a 9 mm hole into a steel sheet")
        assert detail["state"] == "held", detail["reason"]
        assert "diameter_mm 6" in detail["reason"] and "asked for 9" in detail["reason"]
    run(go())


def test_a_held_order_never_jams_the_next_one(tmp_path: Path) -> None:
    """Issue 10's reproduction: order 1 is held with its workpiece in the CNC; after the fault
    is removed, order 2 must not be planned as if the CNC were free (it made 8 calls and
    stranded a second workpiece). It waits, saying why, and touches nothing."""
    from mes_helpers import harness

    # a plant whose policy holds a faulted order where it is (no recovery): the piece stays
    desc = load_description().model_copy(update={"recovery": RecoveryPolicy.model_validate(
        {"causes": {"fault": ["hold"]}})})

    async def go() -> None:
        async with harness(tmp_path / "m.db", agents=make_agents("planner"),
                           description=desc) as h:
            await h.http.post("/faults", json={"module": "cnc_1", "functionality": "drill",
                                               "mode": "always"})
            first = await h.mes.wait((await h.mes.submit("produce a steel sheet with a hole")
                                      )["id"], timeout_s=60)
            assert first["state"] == "held" and "cnc_1/port" in first["reason"]
            await h.http.delete("/faults")
            calls_before = len(h.plant_calls())
            second = await h.mes.submit("drill a hole into an aluminium sheet")
            for _ in range(200):
                row = h.store.order(second["id"])
                if row["state"] == "waiting":
                    break
                await asyncio.sleep(0.01)
            assert row["state"] == "waiting", row
            assert "cnc_1 holds wp-steel-1 of held order" in row["reason"]
            assert len(h.plant_calls()) == calls_before  # nothing was moved
            # a later order that does not need the CNC still runs
            third = await h.mes.wait((await h.mes.submit("coat a plastic sheet red"))["id"],
                                     timeout_s=60)
            assert third["state"] == "done", third["reason"]
            await h.mes.cancel(second["id"])
            cancelled = await h.mes.wait(second["id"], timeout_s=10)
            assert cancelled["state"] == "cancelled"
            assert "wp-alu-1" not in [e["workpiece"] for e in h.plant_calls()]
    run(go())


def test_a_failed_order_says_where_its_workpiece_is_and_keeps_it(tmp_path: Path) -> None:
    """Issue 10's reproduction: a failed order did not say where its workpiece was, and gave
    up its claim on it, so that the next order could take it for stock."""
    async def go() -> None:
        desc = load_description()
        sim = SimulatedPlant(desc)
        real = httpx.ASGITransport(app=create_control_app(sim))
        down = {"now": False}

        async def handle(request: httpx.Request) -> httpx.Response:
            if down["now"]:
                raise httpx.ConnectError("the plant is unreachable", request=request)
            response = await real.handle_async_request(request)
            if request.url.path == "/cnc_1/functionalities/clamp":
                down["now"] = True  # the plant goes away once the piece is in the CNC
            return response

        async with _mes_over(httpx.MockTransport(handle), tmp_path) as mes:
            first = await mes.wait((await mes.submit("drill a hole into a steel sheet")
                                    )["id"], timeout_s=60)
            assert first["state"] == "failed", first["reason"]
            assert "the workpiece is at cnc_1/port" in first["reason"]
            assert "wp-steel-1" in mes.store.claimed_workpieces()
            down["now"] = False
            second = await mes.submit("drill a hole into a steel sheet")
            for _ in range(300):
                row = mes.store.order(second["id"])
                if row["state"] != "received":
                    break
                await asyncio.sleep(0.01)
            # the CNC still holds the first piece: the second order waits for it to be
            # recovered rather than taking it or running into it
            assert row["state"] == "waiting", row
            assert "cnc_1 holds wp-steel-1 of failed order" in row["reason"]
            assert row["workpiece"] is None
    run(go())

"""The approval gate (issue 14): an order that needs approval is planned, shows its plan, and
waits without touching the plant until it is approved (then runs to done) or discarded (then
nothing happened); it survives a restart of the MES; ``--approve manual`` makes every order
wait, and a request cannot lift it."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from mes_helpers import harness, run

from flexprod.errors import MesError
from flexprod.mes.agents import make_agents
from flexprod.mes.executor import MesConfig
from flexprod.mes.store import OrderStore

TASK = "produce a steel sheet with a hole"
TWO = "produce two steel sheets with a hole"


async def _until(mes: Any, order_id: int, state: str, timeout: float = 20) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while (row := mes.store.order(order_id))["state"] != state:
        assert time.monotonic() < deadline, (row["state"], row["reason"])
        await asyncio.sleep(0.01)
    return row


def test_an_order_waits_planned_until_approved(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "mes.db") as h:
            order = await h.mes.submit(TASK, approval="manual", requested_by="ann (operator)")
            row = await _until(h.mes, order["id"], "awaiting_approval")
            assert row["approval"] == "required"
            assert len(h.mes.store.steps(order["id"])) == 9  # the plan is there to be seen
            await asyncio.sleep(0.2)
            assert h.plant_calls() == []  # nothing touched the plant
            assert h.mes.store.order(order["id"])["state"] == "awaiting_approval"
            await h.mes.approve(order["id"], by="bob (operator)")
            done = await h.mes.wait(order["id"], timeout_s=30)
            assert done["state"] == "done", done["reason"]
            row = h.mes.store.order(order["id"])
            assert row["approval"] == "approved" and row["approved_by"] == "bob (operator)"
            kinds = [e["kind"] for e in h.mes.store.events(order["id"], 0)]
            assert kinds.index("awaiting_approval") < kinds.index("approved") < kinds.index("done")
            with pytest.raises(MesError, match="already done"):
                await h.mes.approve(order["id"])

    run(go())


def test_a_discarded_order_never_reaches_the_plant(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "mes.db", agents=make_agents("planner")) as h:
            order = await h.mes.submit(TWO, approval="manual")
            await _until(h.mes, order["id"], "awaiting_approval")
            jobs = h.mes.store.jobs(order["id"])
            assert len(jobs) == 2 and all(j["state"] == "planned" for j in jobs)
            await h.mes.cancel(order["id"], by="ann (operator)")
            row = await _until(h.mes, order["id"], "cancelled")
            assert row["reason"] == "discarded before it ran"
            for job in jobs:
                assert (await _until(h.mes, job["id"], "cancelled"))["started_at"] is None
            assert h.plant_calls() == []
            # the stock it had claimed is free again: the next order gets a workpiece
            nxt = await h.mes.submit(TASK)
            assert (await h.mes.wait(nxt["id"], timeout_s=30))["state"] == "done"

    run(go())


def test_an_approved_order_of_two_workpieces_runs_both(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "mes.db", agents=make_agents("planner")) as h:
            order = await h.mes.submit(TWO, approval="manual")
            waiting = await _until(h.mes, order["id"], "awaiting_approval")
            assert waiting["started_at"] is None  # it has not started: it waits
            await h.mes.approve(order["id"])
            done = await h.mes.wait(order["id"], timeout_s=60)
            assert done["state"] == "done", done["reason"]
            assert all(j["state"] == "done" for j in h.mes.store.jobs(order["id"]))
            assert h.mes.store.order(order["id"])["started_at"] is not None

    run(go())


def test_the_manual_gate_holds_every_order_and_survives_a_restart(tmp_path: Path) -> None:
    db = tmp_path / "mes.db"

    async def first() -> int:
        async with harness(db, config=MesConfig(approval="manual")) as h:
            order = await h.mes.submit(TASK, approval="auto")  # cannot lift the gate
            await _until(h.mes, order["id"], "awaiting_approval")
            return int(order["id"])

    order_id = run(first())

    async def second() -> None:
        async with harness(db, config=MesConfig(approval="manual")) as h:
            assert h.mes.store.order(order_id)["state"] == "awaiting_approval"
            await asyncio.sleep(0.1)
            assert h.mes.store.order(order_id)["state"] == "awaiting_approval"
            await h.mes.approve(order_id)
            assert (await h.mes.wait(order_id, timeout_s=30))["state"] == "done"

    run(second())


def test_an_order_that_needs_no_approval_cannot_be_approved(tmp_path: Path) -> None:
    async def go() -> None:
        async with harness(tmp_path / "mes.db") as h:
            order = await h.mes.submit(TASK)
            assert (await h.mes.wait(order["id"], timeout_s=30))["state"] == "done"
            with pytest.raises(MesError):
                await h.mes.approve(order["id"])
            assert OrderStore(tmp_path / "mes.db").order(order["id"])["approval"] is None

    run(go())


def test_the_api_approves(tmp_path: Path) -> None:
    from test_api import _served

    from flexprod.model import load_description

    with _served(tmp_path, load_description()) as (client, _):
        client: TestClient  # type: ignore[no-redef]
        r = client.post("/orders", json={"task": TASK, "approval": "manual"})
        assert r.status_code == 201, r.text
        oid = r.json()["id"]
        deadline = time.monotonic() + 20
        while client.get(f"/orders/{oid}").json()["state"] != "awaiting_approval":
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert client.get("/orders", params={"state": "awaiting_approval"}).json()[0]["id"] == oid
        assert client.post(f"/orders/{oid}/approve").json()["approval"] == "approved"
        assert client.post(f"/orders/{oid}/approve").status_code == 409  # once
        assert client.get(f"/orders/{oid}", params={"wait_s": 30}).json()["state"] == "done"
        bad = client.post("/orders", json={"task": TASK, "approval": "later"})
        assert bad.status_code == 422

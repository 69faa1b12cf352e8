"""The three tasks of DESIGN.md §2 with the real agents (planner backend), refusals, faults."""

from __future__ import annotations

from pathlib import Path

import pytest
from mes_helpers import RETURNED_WOOD, harness, run, stock_with

from flexprod.mes.agents import make_agents
from flexprod.mes.executor import order_summary

CASES = [
    ("produce a steel sheet with a hole", None, "steel", ["drilled"],
     ["S1", "T1", "I1", "T1", "M1", "T1", "I3", "T1", "S2"]),
    ("produce a steel nameplate and there should be a painted logo", None, "steel",
     ["milled", "painted_pattern"],
     ["S1", "T1", "I1", "T1", "M2", "T1", "P2", "T1", "I3", "T1", "S2"]),
    ("the customer returned a wood nameplate and said there should be a painted customer logo "
     "on the backside. The wood nameplate is now in the storage module.", RETURNED_WOOD, "wood",
     ["milled", "painted_pattern"], ["S1", "T1", "I2", "T1", "P2", "T1", "I3", "T1", "S2"]),
]


@pytest.mark.parametrize(("task", "extra", "material", "features", "chain"), CASES,
                         ids=["hole", "nameplate-logo", "returned-wood"])
def test_design_tasks_end_with_the_right_workpiece_in_storage(
        tmp_path: Path, task: str, extra: dict | None, material: str, features: list[str],
        chain: list[str]) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db", agents=make_agents("planner")) as h:
            if extra is not None:
                resp = await h.http.post("/admin/reset", json={"stock": stock_with(extra)})
                assert resp.status_code == 200
            order = await h.mes.submit(task)
            summary = order_summary(await h.mes.wait(order["id"], timeout_s=30))
            assert summary["outcome"] == "done", summary["reason"]
            assert [s["skill"] for s in summary["plan"]] == chain
            wp = summary["workpiece"]
            if extra is not None:
                assert wp["id"] == extra["id"]
            assert wp["material"] == material
            assert wp["features"] == sorted(features)
            assert "quality_tested" in wp["checks"]
            assert wp["location"]["module"] == "storage_1"
            assert h.plant.state.places["storage_1"][wp["location"]["place"]] == wp["id"]

    run(main())


@pytest.mark.parametrize("task", ["polish a wooden board",
                                  "engrave a logo into a plastic sheet",
                                  "produce a titanium sheet with a hole"])
def test_a_refused_task_executes_nothing(tmp_path: Path, task: str) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db", agents=make_agents("planner")) as h:
            order = await h.mes.submit(task)
            detail = await h.mes.wait(order["id"], timeout_s=30)
            summary = order_summary(detail)
            assert summary["outcome"] == "refused"
            assert summary["reason"]
            assert summary["calls"] == 0 and detail["calls"] == []
            assert h.plant_calls() == []

    run(main())


def test_a_requested_workpiece_is_the_one_used(tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db", agents=make_agents("planner")) as h:
            order = await h.mes.submit("produce a steel sheet with a hole", workpiece="wp-steel-3")
            summary = order_summary(await h.mes.wait(order["id"], timeout_s=30))
            assert summary["outcome"] == "done"
            assert summary["workpiece"]["id"] == "wp-steel-3"
            other = await h.mes.submit("produce a steel sheet with a hole", workpiece="wp-nope")
            detail = await h.mes.wait(other["id"], timeout_s=30)
            assert detail["state"] == "refused" and "wp-nope" in detail["reason"]

    run(main())


def test_a_shipped_product_is_reported_with_what_it_had_when_it_left(tmp_path: Path) -> None:
    async def main() -> None:
        async with harness(tmp_path / "mes.db", agents=make_agents("planner")) as h:
            order = await h.mes.submit("produce an aluminium sheet with a hole and ship it")
            summary = order_summary(await h.mes.wait(order["id"], timeout_s=30))
            assert summary["outcome"] == "done", summary["reason"]
            assert summary["plan"][-1]["skill"] == "T2"
            wp = summary["workpiece"]
            # no status service shows a product outside the area: the MES remembers it
            assert wp["location"] == {"module": None, "place": "outside"}
            assert wp["material"] == "aluminium"
            assert wp["features"] == ["drilled"]
            assert "quality_tested" in wp["checks"]

    run(main())

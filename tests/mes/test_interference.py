"""Someone drives a module behind the MES's back (found by an engineer's OPC UA trial): the
step's next call is refused, and the re-plan must start from what the plant shows now, not
from the MES's last picture of the module, so that nothing is done twice."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from mes_helpers import ScriptedAgents, harness, run

from flexprod.mes.agents import make_agents
from flexprod.model import load_description
from flexprod.plant.simulator import SimulatedPlant

TASK = "produce a steel sheet with a hole"


@pytest.mark.parametrize("agents", ["planner", "model"])
def test_a_replan_after_outside_calls_does_not_drill_twice(tmp_path: Path, agents: str) -> None:
    """Built-in agents (they plan on the step's modules) and a model's (the whole plant)."""
    plant = SimulatedPlant(load_description())
    own_call = plant.call
    meddled: list[str] = []

    async def call(module: str, name: str, params: dict[str, Any] | None = None,
                   **kw: Any) -> dict[str, Any]:
        answer = await own_call(module, name, params, **kw)
        if (module, name) == ("cnc_1", "drill") and not meddled:
            # a person at the machine stops the spindle and opens the door after the drill
            for outside in ("stop_spindle", "open_door"):
                await own_call("cnc_1", outside, {}, by="someone (admin)")
                meddled.append(outside)
        return answer

    plant.call = call  # type: ignore[method-assign]

    async def go() -> dict[str, Any]:
        chosen = make_agents("planner") if agents == "planner" else ScriptedAgents()
        async with harness(tmp_path / "mes.db", agents=chosen, plant=plant) as h:
            order = await h.mes.submit(TASK)
            return await h.mes.wait(order["id"], timeout_s=60)

    done = run(go())
    drills = [e for e in plant.events.since(0) if e.kind == "call"
              and e.functionality == "drill"]
    assert meddled == ["stop_spindle", "open_door"]
    assert len(drills) == 1, [e.text() for e in drills]
    assert done["state"] == "done", done["reason"]
    assert done["summary"]["products"][0]["features"] == ["drilled"]
    released = [e.functionality for e in plant.events.since(0) if e.kind == "call"
                and e.module == "cnc_1" and e.seq > drills[0].seq]
    assert released == ["stop_spindle", "open_door", "unclamp"]  # the person's two, then ours

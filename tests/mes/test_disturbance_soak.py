"""Issue 10: a soak run on a plant that draws disturbances at random (a seeded profile, as
``flexprod plant serve --disturbances FILE``). Whatever strikes, every order ends (no hang,
no internal error), the MES and the plant agree on where each workpiece is, and every
workpiece is in exactly one place."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from mes_helpers import harness, run

from flexprod.mes.agents import make_agents
from flexprod.model import load_description
from flexprod.plant.disturbances import DisturbanceProfile
from flexprod.plant.simulator import SimulatedPlant

PROFILE = {
    "seed": 4, "rate": 0.08,
    "disturbances": [
        {"mode": "defect", "module": "inspection_1", "functionality": "test_quality",
         "weight": 3},
        {"mode": "faulty_material", "module": "inspection_1",
         "functionality": "check_raw_material", "weight": 2},
        {"mode": "broken_tool", "module": "cnc_1", "functionality": "drill", "count": 1},
        {"mode": "offline", "module": "painting_1", "for_s": 120},
        {"mode": "recharge", "module": "robotino_7", "for_s": 60, "weight": 2},
        {"mode": "once", "module": "robotino_7", "functionality": "unload"},
        {"mode": "misread", "module": "laser_1", "functionality": "engrave"},
    ],
}
TASKS = ["produce a steel sheet with a hole", "coat an aluminium sheet red",
         "engrave a logo into a wooden sheet", "produce a plastic sheet with a hole",
         "polish a steel sheet", "print a logo on an aluminium sheet with paint"]


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("seed", [4, 11, 23])
def test_random_disturbances_never_hang_or_lose_a_workpiece(tmp_path: Path, seed: int) -> None:
    desc = load_description()
    profile = DisturbanceProfile.model_validate(PROFILE | {"seed": seed})
    sim = SimulatedPlant(desc, disturbances=profile)

    drawn = 0

    async def go() -> list[dict[str, Any]]:
        nonlocal drawn
        details = []
        async with harness(tmp_path / "m.db", plant=sim, agents=make_agents("planner")) as h:
            for batch in range(4):
                sim.reset()  # a fresh stock (and the profile's sequence again)
                ids = [(await h.mes.submit(TASKS[(batch + k) % len(TASKS)]))["id"]
                       for k in range(4)]
                for order_id in ids:
                    details.append(await h.mes.wait(order_id, timeout_s=120))
                _check(sim, details[-len(ids):])
                assert sim.disturbances is not None
                drawn += sim.disturbances.drawn
        return details

    details = run(go())
    states = [d["state"] for d in details]
    assert all(s in ("done", "held", "refused") for s in states), \
        [(d["state"], d["reason"]) for d in details if d["state"] not in ("done", "held")]
    assert not any("internal error" in (d["reason"] or "") for d in details)
    assert drawn > 0
    assert states.count("done") >= len(states) // 2


def _check(sim: SimulatedPlant, details: list[dict[str, Any]]) -> None:
    state = sim.state
    state.check_invariant()  # every workpiece in exactly one place
    assert sorted(state.workpieces) == sorted(w.id for w in sim.description.stock)
    for detail in details:
        wp = detail["workpiece"]
        if wp is None or detail["state"] == "refused":
            continue
        ref = state.location(wp)
        assert ref is not None
        last = detail["locations"][-1] if detail["locations"] else None
        if last is not None and ref.module is not None:
            assert (last["module"], last["place"]) == (ref.module, ref.place), (detail["id"],
                                                                                 last, ref)
        if detail["state"] == "done":
            assert ref.module == "storage_1" and ref.place != "port"

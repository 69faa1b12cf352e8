"""Every skill of the reference plant can be carried out by a sequence of its functionalities.

The sequence is found by breadth-first search over the module's functionalities (parameters
from the description), towards the goal of the skill's kind; then it is run on the simulator.
"""

from __future__ import annotations

import pytest
from plant_helpers import bfs, place_workpiece, run, skill_goal, workpiece_for

from flexprod.model import initial_state, load_description
from flexprod.model.description import ModuleSpec, PlantDescription, SkillSpec
from flexprod.plant.simulator import SimulatedPlant

PLANT = load_description()
SKILLS = [(m.id, s.id) for m in PLANT.modules for s in m.skills]


def _cases(plant: PlantDescription, mod: ModuleSpec, skill: SkillSpec) -> list[dict[str, str]]:
    """Skill parameters to try: for transport every ordered pair of non-robot modules."""
    producers = [m.id for m in plant.modules if m.kind != mod.kind]
    if skill.kind == "transport":
        return [{"from": a, "to": b} for a in producers for b in producers if a != b]
    if skill.kind == "ship":
        return [{"from": a} for a in producers]
    return [{}]


@pytest.mark.parametrize(("module_id", "skill_id"), SKILLS, ids=[s for _, s in SKILLS])
def test_skill_is_carried_out_by_its_functionalities(module_id: str, skill_id: str) -> None:
    mod = PLANT.module(module_id)
    assert mod is not None
    skill = mod.skill(skill_id)
    assert skill is not None
    for case in _cases(PLANT, mod, skill):
        state = initial_state(PLANT)
        wp = workpiece_for(PLANT, state, mod, skill)
        where = PLANT.module(case.get("from", mod.id))
        assert where is not None
        if skill.kind != "retrieve":
            state = place_workpiece(state, wp, where.id, where.working_place)
        goal = skill_goal(PLANT, mod, skill, wp, case.get("to"))
        assert not goal(state), "the goal must not hold before the skill runs"
        path = bfs(PLANT, state, mod.id, goal)
        assert path is not None, f"{skill_id} {case}: no sequence of functionalities reaches it"
        assert path, "a skill needs at least one call"
        used = {name for name, _ in path}
        assert used <= set(skill.realised_by), (
            f"{skill_id} needs {sorted(used - set(skill.realised_by))}, not in realised_by")

        sim = SimulatedPlant(PLANT)
        sim.set_state(state)

        async def go(sim: SimulatedPlant = sim, path: list = path) -> None:
            for name, params in path:
                body = await sim.call(mod.id, name, params)
                assert body["ok"] is True

        run(go())
        assert goal(sim.state), f"{skill_id} {case}: the simulator did not reach the goal"
        sim.state.check_invariant()


def test_table3_transport_is_the_shortest_sequence() -> None:
    """The BFS rediscovers the paper's Table 3 sequence (storage → painting)."""
    mod = PLANT.module("robotino_7")
    assert mod is not None
    t1 = mod.skill("T1")
    assert t1 is not None
    state = place_workpiece(initial_state(PLANT), "wp-wood-1", "storage_1", "port")
    path = bfs(PLANT, state, "robotino_7", skill_goal(PLANT, mod, t1, "wp-wood-1", "painting_1"))
    assert path == [("move_dock", {"target": "storage_1"}), ("load", {}), ("undock", {}),
                    ("move_dock", {"target": "painting_1"}), ("unload", {})]

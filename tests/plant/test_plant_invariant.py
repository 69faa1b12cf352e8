"""Property: random call sequences never lose or duplicate a workpiece; failures change
nothing; successes change exactly what the shared semantics predict."""

from __future__ import annotations

import asyncio

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plant_helpers import candidate_calls

from flexprod.errors import PlantError
from flexprod.model import load_description
from flexprod.model.generate import generate_plant
from flexprod.model.semantics import apply_call
from flexprod.plant.simulator import SimulatedPlant

PLANT = load_description()
CALLS = {m.id: candidate_calls(PLANT, m) for m in PLANT.modules}
MODULES = sorted(CALLS)

call_strategy = st.sampled_from(MODULES).flatmap(
    lambda m: st.tuples(st.just(m), st.sampled_from(CALLS[m])))


def _check_sequence(sim: SimulatedPlant, seq: list) -> int:
    ids = set(sim.state.workpieces)

    async def go() -> int:
        ok = 0
        for module_id, (name, params) in seq:
            before = sim.state.to_dict()
            try:
                predicted = apply_call(sim.description, sim.state, module_id, name, params)
            except PlantError:
                predicted = None
            try:
                await sim.call(module_id, name, params)
            except PlantError:
                assert predicted is None, "the simulator refused what the semantics allow"
                assert sim.state.to_dict() == before, "a failed call changed the state"
            else:
                assert predicted is not None
                assert sim.state.to_dict() == predicted.state.to_dict()
                ok += 1
            sim.state.check_invariant()
            assert set(sim.state.workpieces) == ids
            located = [w for ps in sim.state.places.values() for w in ps.values() if w]
            located += sim.state.outside
            assert sorted(located) == sorted(ids), "lost or duplicated"
        return ok

    return asyncio.run(go())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(call_strategy, min_size=1, max_size=40))
def test_random_call_sequences_keep_the_invariant(seq: list) -> None:
    _check_sequence(SimulatedPlant(PLANT), seq)


def test_a_long_random_walk_moves_workpieces_around() -> None:
    """A guided walk (only calls that are allowed) really moves things: the property test
    is not vacuous."""
    import random

    rng = random.Random(7)
    sim = SimulatedPlant(PLANT)
    seq = []
    state = sim.state
    for _ in range(300):
        module_id = rng.choice(MODULES)
        options = []
        for name, params in CALLS[module_id]:
            try:
                options.append((name, params, apply_call(PLANT, state, module_id, name,
                                                         params).state))
            except PlantError:
                continue
        if options:
            name, params, state = rng.choice(options)
            seq.append((module_id, (name, params)))
    assert _check_sequence(sim, seq) == len(seq)
    moved = {e.workpiece for e in sim.events.since(0) if e.data.get("moved_to")}
    assert len(moved) >= 3


def test_generated_plant_random_walk_keeps_the_invariant() -> None:
    import random

    plant = generate_plant(n_cnc=2, n_robots=3, n_painting=1, n_laser=1, n_inspection=1,
                           n_storage=1, stock_per_material=2)
    calls = {m.id: candidate_calls(plant, m) for m in plant.modules}
    rng = random.Random(3)
    sim = SimulatedPlant(plant)
    seq = [(m, rng.choice(calls[m])) for m in rng.choices(sorted(calls), k=200)]
    _check_sequence(sim, seq)

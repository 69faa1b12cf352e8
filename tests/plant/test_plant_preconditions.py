"""Each precondition of each functionality, when violated, fails with its own text.

The violating states are generated, not written by hand: random states built from the state
variables' domains and random workpiece placements, searched for one in which exactly that
precondition (or, failing that, at least it) does not hold.
"""

from __future__ import annotations

import random
from functools import cache, lru_cache
from typing import Any

import pytest
from plant_helpers import candidate_calls, run

from flexprod.errors import PreconditionError
from flexprod.model import initial_state, load_description
from flexprod.model.description import ModuleSpec, PlantDescription, StateVarSpec
from flexprod.model.semantics import failed_preconditions
from flexprod.model.state import PlantState
from flexprod.plant.simulator import SimulatedPlant

PLANT = load_description()
CASES = [(m.id, f.name, i) for m in PLANT.modules for f in m.functionalities
         for i in range(len(f.preconditions))]


def _domain(var: StateVarSpec, plant: PlantDescription) -> list[Any]:
    if var.type == "enum":
        return list(var.values or [var.initial])
    if var.type == "bool":
        return [True, False]
    if var.type == "module":
        return [m.id for m in plant.modules] + list(var.values or [])
    return [var.initial]


def random_state(plant: PlantDescription, rng: random.Random) -> PlantState:
    state = initial_state(plant)
    for mod in plant.modules:
        for var in mod.state:
            state.vars[mod.id][var.name] = rng.choice(_domain(var, plant))
    places = [(m, p) for m, ps in state.places.items() for p in ps]
    for m, p in places:
        state.places[m][p] = None
    spots = rng.sample(places, len(state.workpieces))
    # the working places are where the interesting things happen: fill some of them first
    working = [(m.id, m.working_place) for m in plant.modules]
    rng.shuffle(working)
    spots = list(dict.fromkeys(working[: rng.randint(0, len(working))] + spots))
    feats = [f.name for f in plant.features]
    for (m, p), wp in zip(spots, state.workpieces.values(), strict=False):
        state.places[m][p] = wp.id
        wp.returned = rng.random() < 0.3
        wp.features = rng.sample(feats, rng.randint(0, 2)) if rng.random() < 0.4 else []
    state.check_invariant()
    return state


@lru_cache(maxsize=1)
def state_pool() -> tuple[PlantState, ...]:
    rng = random.Random(20230912)
    return tuple(random_state(PLANT, rng) for _ in range(400))


@cache
def violation(module_id: str, name: str, index: int) -> tuple[PlantState, dict[str, Any], bool]:
    """A state and parameters in which precondition ``index`` fails (``exact``: only it)."""
    mod: ModuleSpec | None = PLANT.module(module_id)
    assert mod is not None
    func = mod.functionality(name)
    assert func is not None
    text = func.preconditions[index].text or func.preconditions[index].expr
    calls = [params for n, params in candidate_calls(PLANT, mod) if n == name]
    fallback = None
    for state in state_pool():
        for params in calls:
            failed = failed_preconditions(PLANT, state, module_id, name, params)
            if failed == [text]:
                return state, params, True
            if text in failed and fallback is None:
                fallback = (state, params, False)
    assert fallback is not None, f"no generated state violates {module_id}.{name}: {text!r}"
    return fallback


@pytest.mark.parametrize(("module_id", "name", "index"), CASES,
                         ids=[f"{m}.{n}[{i}]" for m, n, i in CASES])
def test_violated_precondition_is_refused_with_its_text(module_id: str, name: str,
                                                       index: int) -> None:
    mod = PLANT.module(module_id)
    assert mod is not None
    func = mod.functionality(name)
    assert func is not None
    clause = func.preconditions[index]
    state, params, _exact = violation(module_id, name, index)
    sim = SimulatedPlant(PLANT)
    sim.set_state(state)
    before = sim.state.to_dict()
    with pytest.raises(PreconditionError) as exc:
        run(sim.call(module_id, name, params))
    assert (clause.text or clause.expr) in str(exc.value)
    assert exc.value.state is not None and exc.value.state["vars"] == state.vars[module_id]
    assert sim.state.to_dict() == before
    last = sim.events.since(0)[-1]
    assert last.kind == "refused" and last.functionality == name
    assert (clause.text or clause.expr) in last.message


def test_violations_are_isolated_unless_coupled_by_a_missing_workpiece() -> None:
    """The generated states break exactly one precondition, so each test proves that this
    precondition alone is enforced; the exceptions are clauses that cannot fail alone
    (with no workpiece on the table, its material check fails too)."""
    for module_id, name, index in CASES:
        state, _, exact = violation(module_id, name, index)
        if not exact:
            mod = PLANT.module(module_id)
            assert mod is not None
            assert state.places[module_id][mod.working_place] is None, (module_id, name, index)
    exact = sum(violation(m, n, i)[2] for m, n, i in CASES)
    assert exact >= 0.8 * len(CASES)

"""The lock model: routes from plans, the safety check, and no deadlock under random plans."""

from __future__ import annotations

import asyncio
import random

from mes_helpers import run

from flexprod.agents.planner import plan_task
from flexprod.mes.locks import AdmissionGate, ModuleLocks, Route, is_safe, route_of
from flexprod.model import initial_state, load_description
from flexprod.twin.view import twin_from_description

DESC = load_description()
TWIN = twin_from_description(DESC, "http://plant.test")


def _route(task: str) -> Route:
    res = plan_task(task, TWIN, initial_state(DESC))
    assert res.planned, res.reason
    return route_of(res.steps, DESC)


def test_the_route_of_the_paper_plan() -> None:
    r = _route("produce a steel sheet with a hole")
    assert r.visits == ("storage_1", "inspection_1", "cnc_1", "inspection_1", "storage_1")
    assert r.enter == (0, 1, None, 2, None, 3, None, 4, None)
    assert r.mover == (None, "robotino_7", None, "robotino_7", None, "robotino_7", None,
                       "robotino_7", None)
    assert r.leave[1] == "storage_1" and r.leave[3] == "inspection_1"
    assert r.exclusive == ""


def test_the_crossing_deadlock_is_recognised_as_unsafe() -> None:
    a = Route(("inspection_1", "cnc_1"), (0, 1), (None, "r"), (None, "inspection_1"), (0, 0))
    b = Route(("cnc_1", "inspection_1"), (0, 1), (None, "r"), (None, "cnc_1"), (0, 0))
    assert is_safe({1: (a, 0)})
    assert not is_safe({1: (a, 0), 2: (b, 0)})  # each waits for the other's module


def test_random_orders_on_the_lock_model_never_deadlock() -> None:
    """Simulate many orders walking their routes concurrently through ModuleLocks."""
    tasks = ["produce a steel sheet with a hole", "produce a polished aluminium sheet",
             "produce a steel nameplate and there should be a painted logo",
             "engrave a logo into a wooden sheet", "produce a coated plastic sheet"]
    routes = [_route(t) for t in tasks]
    rng = random.Random(7)

    async def walk(locks: ModuleLocks, oid: int, route: Route,
                   where: dict[str, int]) -> None:
        for i in range(len(route.enter)):
            if route.enter[i] is not None:
                await locks.enter(oid, route, route.enter[i])  # type: ignore[arg-type]
                mod = route.visits[route.enter[i]]  # type: ignore[index]
                assert where.get(mod) in (None, oid), f"{mod} taken by two orders"
                where[mod] = oid
            if route.mover[i] is not None:
                await locks.take(oid, route.mover[i])  # type: ignore[arg-type]
            await asyncio.sleep(rng.random() / 1000)
            for mod in (route.mover[i], route.leave[i]):
                if mod is not None and where.get(mod) == oid:
                    del where[mod]
            await locks.release(oid, [route.mover[i], route.leave[i]])
        for mod in [m for m, o in where.items() if o == oid]:
            del where[mod]
        await locks.leave(oid)

    async def main() -> None:
        locks = ModuleLocks()
        where: dict[str, int] = {}
        orders = [walk(locks, k, rng.choice(routes), where) for k in range(40)]
        await asyncio.wait_for(asyncio.gather(*orders), timeout=30)
        assert locks.owners == {} and locks.positions == {}

    run(main())


def test_a_cancelled_exclusive_waiter_lets_shared_orders_in() -> None:
    """Shared orders that queued behind an exclusive one go on when it gives up waiting."""

    async def main() -> None:
        gate = AdmissionGate()
        entered: list[str] = []

        async def shared(name: str) -> None:
            async with gate.shared():
                entered.append(name)

        async def exclusive() -> None:
            async with gate.exclusive():
                entered.append("exclusive")

        async with gate.shared():  # a running order keeps the exclusive one waiting
            waiter = asyncio.create_task(exclusive())
            await asyncio.sleep(0.01)
            late = asyncio.create_task(shared("late"))  # queued behind the exclusive one
            await asyncio.sleep(0.01)
            assert entered == []
            waiter.cancel()
            await asyncio.wait_for(late, 1.0)
        assert entered == ["late"]

    run(main())

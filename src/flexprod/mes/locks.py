"""Which modules an order holds, and when it may take the next one, without deadlock.

A module's working place holds one workpiece and the transport robot carries one; there are
no buffers. Two orders that each hold a module and want the other's deadlock for real (their
workpieces block the places), so the MES must never let that state arise. The rules:

- an order **holds the module where its workpiece rests** (from the step that brings it
  there until the transport that takes it away has finished);
- a **mover** (a module with ``transport``/``ship`` skills: the robot) is held only for the
  transport step that uses it, after the destination has been granted;
- an order may **enter** a module (its first one, or the destination of a transport) only if
  the module is free *and* the plant stays in a **safe state** afterwards: there is an order
  of the admitted orders in which each could run to its end alone while the others stand
  still (none of the modules it still has to visit is blocked by a workpiece of an order
  later in that order). This is Banker's algorithm with one unit per module.

Why no deadlock: in a safe state the first order of the safe sequence can always go on; its
next entry keeps the state safe (the same sequence still works), a mover is never waited for
by its holder (its source and destination are already its own), and an order's end only frees
modules. So at every moment some admitted order can progress. Checking safety greedily is
exact here, because removing a finished order never blocks anybody.

Plans this model does not describe (a mover as a resting place, a step away from where the
workpiece is) run *exclusively*: :class:`AdmissionGate` lets them in alone.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from flexprod.errors import MesError
from flexprod.model.description import PlantDescription
from flexprod.model.skills import MOVER_KINDS

__all__ = ["AdmissionGate", "ModuleLocks", "Route", "is_safe", "module_roles", "route_of"]



class StepLike(Protocol):
    skill: str
    module: str
    params: dict[str, Any]


def module_roles(desc: PlantDescription) -> dict[str, str]:
    """``mover`` for modules with transport/ship skills, ``station`` for every other one."""
    return {m.id: "mover" if {s.kind for s in m.skills} & MOVER_KINDS else "station"
            for m in desc.modules}


@dataclass(frozen=True)
class Route:
    """Where an order's workpiece rests, and what each step enters, uses and leaves."""

    visits: tuple[str, ...]  # the modules the workpiece rests at, in order
    enter: tuple[int | None, ...]  # per step: the visit entered before it (by index)
    mover: tuple[str | None, ...]  # per step: the mover it uses
    leave: tuple[str | None, ...]  # per step: the module given back after it
    at: tuple[int, ...]  # per step: the visit the workpiece is at when the step begins
    exclusive: str = ""  # why this plan must run alone ("" if it need not)

    def held_on_resume(self, idx: int, started: bool) -> tuple[int | None, list[str]]:
        """The visit an order resumed before/at step ``idx`` is at, and the modules it holds."""
        if idx >= len(self.at):
            return None, []
        if idx == 0 and not started:
            return None, []
        j = self.at[idx]
        held = [self.visits[j]] if 0 <= j < len(self.visits) else []
        if started:
            entered = self.enter[idx]
            if entered is not None:
                j = entered
                held.append(self.visits[entered])
            mover = self.mover[idx]
            if mover is not None:
                held.append(mover)
        return j, list(dict.fromkeys(held))


def _kind(desc: PlantDescription, step: StepLike) -> str:
    mod = desc.module(step.module)
    skill = mod.skill(step.skill) if mod is not None else None
    if skill is None:
        raise MesError(f"step {step.skill} on {step.module}: no such skill in the twin")
    return skill.kind


def route_of(steps: Sequence[StepLike], desc: PlantDescription, start: str | None = None
             ) -> Route:
    """The route of a verified plan (see the module docstring); ``start`` is the module the
    workpiece rests at before the first step (a recovery plan), else it is in storage. A
    recovery may start on a mover (a workpiece left on the robot's tray)."""
    roles = module_roles(desc)
    visits: list[str] = [start] if start is not None else []
    enter: list[int | None] = []
    mover: list[str | None] = []
    leave: list[str | None] = []
    at: list[int] = []
    strange = ""
    current: str | None = start
    for i, step in enumerate(steps):
        kind = _kind(desc, step)
        at.append(max(len(visits) - 1, 0))
        if kind in MOVER_KINDS:
            src = str(step.params.get("from", ""))
            if current is None or src != current:
                strange = strange or (f"step {i + 1} ({step.skill}) takes the workpiece from "
                                      f"{src!r}, but it is at {current!r}")
            mover.append(step.module)
            leave.append(current)
            if kind == "ship":
                enter.append(None)
                current = None
            else:
                dst = str(step.params.get("to", ""))
                if dst == current:
                    strange = strange or f"step {i + 1} ({step.skill}) goes nowhere"
                visits.append(dst)
                enter.append(len(visits) - 1)
                current = dst
        else:
            mover.append(None)
            leave.append(None)
            if current is None and not visits:
                visits.append(step.module)
                enter.append(0)
                current = step.module
            else:
                enter.append(None)
                if step.module != current:
                    strange = strange or (f"step {i + 1} ({step.skill}) is on {step.module}, "
                                          f"but the workpiece is at {current!r}")
    for j, mod in enumerate(visits):
        if roles.get(mod) == "mover" and not (j == 0 and start is not None):
            strange = strange or f"the workpiece would rest on the mover {mod}"
        if desc.module(mod) is None:
            strange = strange or f"{mod!r} is not a module of the plant"
    return Route(tuple(visits), tuple(enter), tuple(mover), tuple(leave), tuple(at), strange)


def is_safe(positions: dict[int, tuple[Route, int]]) -> bool:
    """Whether every admitted order could finish, one after another (Banker's check).

    ``positions`` maps an order to its route and the visit index its workpiece is at
    (``len(route.visits)`` once it has left the production area).
    """
    pending = dict(positions)
    while pending:
        blocked = {oid: r.visits[j] for oid, (r, j) in pending.items() if j < len(r.visits)}
        for oid, (route, j) in pending.items():
            others = {m for o, m in blocked.items() if o != oid}
            if not set(route.visits[j + 1:]) & others:
                del pending[oid]
                break
        else:
            return False
    return True


class ModuleLocks:
    """Module tokens (owner per module) plus the admitted orders' positions for safety."""

    def __init__(self) -> None:
        self.owners: dict[str, int] = {}
        self.positions: dict[int, tuple[Route, int]] = {}
        self._changed: asyncio.Condition | None = None

    def _cond(self) -> asyncio.Condition:
        if self._changed is None:
            self._changed = asyncio.Condition()
        return self._changed

    def adopt(self, order_id: int, route: Route, position: int | None,
              modules: Sequence[str]) -> None:
        """Take tokens at once (resume after a crash); they must be free or already ours."""
        for mod in modules:
            owner = self.owners.get(mod)
            if owner is not None and owner != order_id:
                raise MesError(f"cannot resume order {order_id}: {mod} is held by {owner}")
        for mod in modules:
            self.owners[mod] = order_id
        if position is not None:
            self.positions[order_id] = (route, position)

    def _may_enter(self, order_id: int, route: Route, visit: int) -> bool:
        if self.owners.get(route.visits[visit]) not in (None, order_id):
            return False
        trial = dict(self.positions)
        trial[order_id] = (route, visit)
        return is_safe(trial)

    async def enter(self, order_id: int, route: Route, visit: int) -> None:
        """Wait until the order may move its workpiece to ``route.visits[visit]``; take it."""
        cond = self._cond()
        async with cond:
            await cond.wait_for(lambda: self._may_enter(order_id, route, visit))
            self.owners[route.visits[visit]] = order_id
            self.positions[order_id] = (route, visit)
            cond.notify_all()

    async def take(self, order_id: int, module: str) -> None:
        """Wait for a plain token (a mover) and take it."""
        cond = self._cond()
        async with cond:
            await cond.wait_for(lambda: self.owners.get(module) in (None, order_id))
            self.owners[module] = order_id

    async def release(self, order_id: int, modules: Sequence[str | None]) -> None:
        cond = self._cond()
        async with cond:
            for mod in modules:
                if mod is not None and self.owners.get(mod) == order_id:
                    del self.owners[mod]
            cond.notify_all()

    async def leave(self, order_id: int) -> None:
        """The order is over (done, held, failed, cancelled): all its tokens go back."""
        cond = self._cond()
        async with cond:
            for mod in [m for m, o in self.owners.items() if o == order_id]:
                del self.owners[mod]
            self.positions.pop(order_id, None)
            cond.notify_all()

    async def moved(self, order_id: int, route: Route, visit: int) -> None:
        """Note the order's new position (after a ship: ``len(route.visits)``)."""
        cond = self._cond()
        async with cond:
            self.positions[order_id] = (route, visit)
            cond.notify_all()

    async def reroute(self, order_id: int, route: Route, timeout_s: float) -> bool:
        """Follow a recovery plan from where the workpiece is (``route.visits[0]``): give
        every other token back, then wait (at most ``timeout_s``) until that module is free
        or ours and the new route leaves the plant safe, and take it; ``False`` if that did
        not happen (the order must stop)."""
        here = route.visits[0]
        cond = self._cond()
        async with cond:
            for mod in [m for m, o in self.owners.items() if o == order_id and m != here]:
                del self.owners[mod]
            self.positions.pop(order_id, None)
            cond.notify_all()

            def admissible() -> bool:
                if self.owners.get(here) not in (None, order_id):
                    return False
                trial = dict(self.positions)
                trial[order_id] = (route, 0)
                return is_safe(trial)

            try:
                await asyncio.wait_for(cond.wait_for(admissible), timeout_s)
            except TimeoutError:
                return False
            self.owners[here] = order_id
            self.positions[order_id] = (route, 0)
            cond.notify_all()
        return True

    def held_by(self, order_id: int) -> list[str]:
        return sorted(m for m, o in self.owners.items() if o == order_id)


class AdmissionGate:
    """Shared for ordinary orders, exclusive for plans the lock model does not describe.

    Writer preference: once an exclusive request waits, no new shared one is let in, so it
    cannot starve; shared holders never wait for it, so it cannot deadlock.
    """

    def __init__(self) -> None:
        self._shared = 0
        self._exclusive = False
        self._waiting_exclusive = 0
        self._cond: asyncio.Condition | None = None

    def _c(self) -> asyncio.Condition:
        if self._cond is None:
            self._cond = asyncio.Condition()
        return self._cond

    @contextlib.asynccontextmanager
    async def shared(self) -> AsyncIterator[None]:
        cond = self._c()
        async with cond:
            await cond.wait_for(lambda: not self._exclusive and not self._waiting_exclusive)
            self._shared += 1
        try:
            yield
        finally:
            async with cond:
                self._shared -= 1
                cond.notify_all()

    @contextlib.asynccontextmanager
    async def exclusive(self) -> AsyncIterator[None]:
        cond = self._c()
        async with cond:
            self._waiting_exclusive += 1
            try:
                await cond.wait_for(lambda: not self._exclusive and self._shared == 0)
            finally:
                self._waiting_exclusive -= 1
                cond.notify_all()  # if it gave up (cancelled), shared waiters may go on
            self._exclusive = True
        try:
            yield
        finally:
            async with cond:
                self._exclusive = False
                cond.notify_all()

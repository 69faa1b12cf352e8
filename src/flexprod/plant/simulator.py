"""The simulated plant: the shared state, one lock per module, the clock, faults, the log.

The meaning of a call (parameters, preconditions, effects, duration) is
:func:`flexprod.model.semantics.apply_call`; this class adds what a real plant has around it:

- a module does one thing at a time (an ``asyncio.Lock`` per module), different modules work
  concurrently; one short global lock around check + apply keeps the shared state consistent;
- time passes (:class:`~flexprod.plant.clock.Clock`): a call starts when its module and the
  workpiece it touches are free and ends after its duration;
- faults can be injected; every outcome goes to the event log;
- the invariant (every workpiece in exactly one place) is checked after every call;
- an ``Idempotency-Key`` makes a retried request return the stored result, executing nothing.

Idempotency follows the IETF draft "The Idempotency-Key HTTP Header Field"
(draft-ietf-httpapi-idempotency-key-header-06, "Error Scenarios"): the fingerprint of a
request is its module, functionality and parameters; only successful calls are stored (a
refused or faulted call may be retried with the same key); a key reused for a *different*
request is refused with 422, the draft's status for a key reused with a different payload
(here a ParameterError naming ``Idempotency-Key``), not 409. The draft's 409 is for a retry
that arrives while the first request is still being processed; we deliberately do not send
it, because 409 means "a precondition does not hold, nothing changed" in this API and would
mislead a client while its call is in fact running. Instead a retry of the *same* request
waits on the module's lock for the first one and then gets its stored answer (what the
client wanted); a *different* request under a key still in flight gets the 422.

A call that fails changes nothing. Checks happen when the call starts; in real-time mode the
effects are applied when its duration has passed (re-checked then, since other modules may
have changed the plant meanwhile).

Whatever a client sends costs the plant a bounded amount of memory and never corrupts what
other clients read: parameters holding a non-finite number (NaN, Infinity) anywhere are
refused (422) before anything else; the event log keeps the last ``max_events`` events with
their parameters cut to an excerpt when large (:mod:`flexprod.plant.events`); the
idempotency store keeps the answers of the last ``max_keys`` keys. Both bounds hold in the
journal too. ``call(..., by=...)`` records who asked in the call's events.
"""

from __future__ import annotations

import asyncio
import copy
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from flexprod.errors import (
    DescriptionError,
    FaultError,
    ParameterError,
    PreconditionError,
    UnknownModuleError,
)
from flexprod.model.description import (
    FunctionalitySpec,
    ModuleSpec,
    PlantDescription,
    WorkpieceSpec,
    check_references,
)
from flexprod.model.semantics import CallResult, apply_call, initial_state, resolve
from flexprod.model.state import OUTSIDE, PlantState
from flexprod.plant.clock import Clock, TimeScale, format_clock
from flexprod.plant.distributed import (
    HandoverRequest,
    PeerLink,
    handover_violation,
    merge_module,
    reads_other_modules,
)
from flexprod.plant.disturbances import DisturbanceDrawer, DisturbanceProfile
from flexprod.plant.events import (
    EVENTS_KEPT,
    Event,
    EventKind,
    EventLog,
    bounded_params,
    call_message,
    fault_message,
    module_title,
    refused_message,
)
from flexprod.plant.faults import Fault, FaultInjector, FaultSpec
from flexprod.plant.journal import PlantJournal, description_digest
from flexprod.text_safety import has_unsafe

__all__ = ["EVENTS_KEPT", "IDEMPOTENCY_KEYS_KEPT", "SimulatedPlant"]

#: how many idempotency keys are remembered (the oldest are forgotten first; reset clears)
IDEMPOTENCY_KEYS_KEPT = 10_000
#: parameters nested deeper are refused (no parameter type is a container at all)
_PARAMS_NESTING = 32


def _check_finite(params: dict[str, Any]) -> None:
    """Refuse (ParameterError) a non-finite number anywhere in ``params``: strict JSON, which
    every client reads the log in, has none. Iterative, so that deep nesting cannot crash it."""
    stack: list[tuple[str, Any, int]] = [(str(k), v, 1) for k, v in params.items()]
    while stack:
        top, value, depth = stack.pop()
        name = top if len(top) <= 64 else top[:64] + "..."
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(f"parameter {name!r}: expected a finite number, got {value!r}",
                                 parameter=name, problem="range")
        if isinstance(value, (dict, list, tuple)):
            if depth >= _PARAMS_NESTING:
                raise ParameterError(f"parameter {name!r}: nested too deeply", parameter=name)
            items = value.values() if isinstance(value, dict) else value
            stack.extend((top, v, depth + 1) for v in items)


@dataclass
class _Diff:
    """What a call changed: moved workpieces, gained features/checks, touched modules."""

    moved: dict[str, tuple[str, str]]  # wp -> (from, to) as "module/place" or "outside"
    added_features: dict[str, list[str]]
    added_checks: dict[str, list[str]]
    touched_modules: set[str]


def _where(state: PlantState, wp_id: str) -> str | None:
    ref = state.location(wp_id)
    if ref is None:
        return None
    return OUTSIDE if ref.module is None else f"{ref.module}/{ref.place}"


def _diff(before: PlantState, after: PlantState) -> _Diff:
    moved: dict[str, tuple[str, str]] = {}
    feats: dict[str, list[str]] = {}
    checks: dict[str, list[str]] = {}
    touched: set[str] = set()
    for module, places in after.places.items():
        if places != before.places.get(module):
            touched.add(module)
    for wp_id, wp in after.workpieces.items():
        old = before.workpieces.get(wp_id)
        src, dst = _where(before, wp_id), _where(after, wp_id)
        if src != dst and src is not None and dst is not None:
            moved[wp_id] = (src, dst)
        if old is not None:
            new_f = [f for f in wp.features if f not in old.features]
            new_c = [c for c in wp.checks if c not in old.checks]
            if new_f:
                feats[wp_id] = new_f
            if new_c:
                checks[wp_id] = new_c
    return _Diff(moved, feats, checks, touched)


def _stock_specs(stock: list[WorkpieceSpec] | list[dict[str, Any]]) -> list[WorkpieceSpec]:
    """Workpiece specs from specs or plain data; pydantic's errors become DescriptionError."""
    specs: list[WorkpieceSpec] = []
    for i, item in enumerate(stock):
        if isinstance(item, WorkpieceSpec):
            specs.append(item)
            continue
        try:
            specs.append(WorkpieceSpec.model_validate(item))
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(x) for x in first["loc"])
            raise DescriptionError(first["msg"], file="<reset stock>",
                                   path=f"stock[{i}]" + (f".{where}" if where else "")
                                   ) from exc
    return specs


class _Locks:
    """Per-module locks plus the global state lock, made anew for each event loop.

    asyncio primitives belong to one loop; a plant used from several loops (tests, a server
    restarted in one process) gets fresh locks whenever the running loop changes.
    """

    def __init__(self, modules: list[str]) -> None:
        self._modules = modules
        self._loop: asyncio.AbstractEventLoop | None = None
        self.module: dict[str, asyncio.Lock] = {}
        self.state = asyncio.Lock()

    def ensure(self) -> None:
        loop = asyncio.get_running_loop()
        if loop is not self._loop:
            self._loop = loop
            self.module = {m: asyncio.Lock() for m in self._modules}
            self.state = asyncio.Lock()

    def busy(self, module: str) -> bool:
        lock = self.module.get(module)
        return lock is not None and lock.locked()


class SimulatedPlant:
    """A running simulation of a plant description.

    By default the process owns every module. With ``owned`` and ``peers`` it owns only
    some and reaches the others through a :class:`~flexprod.plant.distributed.PeerLink`
    (one module per process, see :mod:`flexprod.plant.distributed`).

    ``max_events`` bounds the event log (memory and journal: the oldest are dropped, sequence
    numbers go on), ``max_keys`` the idempotency store (the oldest keys are forgotten).
    """

    def __init__(self, description: PlantDescription,
                 time_scale: TimeScale | str | float | None = None, *,
                 owned: Iterable[str] | None = None, peers: PeerLink | None = None,
                 disturbances: DisturbanceProfile | None = None,
                 journal: PlantJournal | None = None, max_events: int = EVENTS_KEPT,
                 max_keys: int = IDEMPOTENCY_KEYS_KEPT) -> None:
        if max_keys < 1:
            raise ValueError("the idempotency store keeps at least one key")
        self.description = description
        self.disturbances = DisturbanceDrawer(disturbances) if disturbances else None
        self.journal = journal
        self.restored = False  # whether the state came from the journal (a restart)
        self._initial_description = description
        self.clock = Clock(time_scale)
        self.events = EventLog(max_events)
        self.max_keys = max_keys
        self.faults = FaultInjector()
        self._locks = _Locks([m.id for m in description.modules])
        self._idempotent: dict[str, tuple[str, dict[str, Any]]] = {}
        self._in_flight: dict[str, str] = {}  # key -> fingerprint of the call now running
        self._ready_at: dict[str, float] = {}  # workpiece -> when its last call ended
        self._released = asyncio.Event()  # set: every call a timeout fault holds ends
        self._version = 0
        self.state: PlantState = initial_state(description)
        ids = [m.id for m in description.modules]
        self.owned: set[str] = set(owned) if owned is not None else set(ids)
        for m in self.owned:
            self.module(m)
        self.peers = peers
        if journal is not None:
            self._open_journal(journal)

    # --- inspection --------------------------------------------------------------------

    @property
    def module_ids(self) -> list[str]:
        return [m.id for m in self.description.modules]

    def module(self, module_id: str) -> ModuleSpec:
        mod = self.description.module(module_id)
        if mod is None:
            raise UnknownModuleError(
                f"unknown module {module_id!r} (modules: {', '.join(self.module_ids)})")
        return mod

    def status(self, module_id: str) -> dict[str, Any]:
        """Live operational data of one module (the body of ``GET /{module}/status``)."""
        mod = self.module(module_id)
        places = dict(self.state.places[mod.id])
        wps = {wp: self.state.workpieces[wp].to_dict() for wp in places.values() if wp}
        return {
            "module": mod.id, "name": mod.name, "kind": mod.kind,
            "busy": self._locks.busy(mod.id), "time_s": self.clock.now(),
            "vars": copy.deepcopy(self.state.vars[mod.id]), "places": places,
            "workpieces": wps, "unavailable": self.unavailable(mod.id),
        }

    def unavailable(self, module_id: str) -> list[dict[str, Any]]:
        """What the module reports it cannot do now (a broken tool, offline, recharging), as
        a real machine's state would say; ``functionality`` ``None`` means all of them."""
        now = self.clock.module_time(module_id)
        return [{"cause": f.cause, "functionality": f.spec.functionality,
                 "until_s": f.until_s, "message": f.reason}
                for f in self.faults.lasting(module_id, now)]

    def state_dump(self) -> dict[str, Any]:
        """The whole state (``GET /state``): ``PlantState.to_dict()`` plus the clock."""
        return {**self.state.to_dict(), "time_s": self.clock.now(),
                "makespan_s": self.clock.makespan, "time_scale": str(self.clock.scale)}

    def history(self, workpiece: str) -> list[Event]:
        """Every event that involved the workpiece."""
        return self.events.history(workpiece)

    # --- administration ----------------------------------------------------------------

    def reset(self, stock: list[WorkpieceSpec] | list[dict[str, Any]] | None = None) -> None:
        """A fresh plant: initial state (optionally another stock), time zero, empty log."""
        desc = self._initial_description
        if stock is not None:
            desc = desc.model_copy(update={"stock": _stock_specs(stock)})
            check_references(desc, file="<reset stock>")
        self.description = desc
        self.state = initial_state(desc)
        self.clock.reset()
        self.events.clear()
        self.faults.clear()
        if self.disturbances is not None:  # the same seed again: the same disturbances
            self.disturbances = DisturbanceDrawer(self.disturbances.profile)
        self._release_hanging()
        self._idempotent.clear()
        self._ready_at.clear()
        self._version += 1
        self.events.append(time_s=0.0, module=None, kind="info",
                           message=f"The plant {desc.name} was reset with "
                                   f"{len(desc.stock)} workpiece(s) in stock.",
                           data={"stock": [w.id for w in desc.stock]})
        self._persist(reset=True)

    def set_state(self, state: PlantState) -> None:
        """Replace the state (tests, benchmarks); it must satisfy the invariant."""
        state.check_invariant()
        self.state = state.copy()
        self._version += 1
        self._persist()

    def inject_fault(self, spec: FaultSpec) -> Fault:
        """Arm a fault on an existing module or functionality (404 kinds if there is none)."""
        mod = self.module(spec.module)
        if spec.functionality is not None:
            resolve(self.description, spec.module, spec.functionality)
        features = sorted(f.name for f in self.description.features)
        if spec.feature is not None and spec.feature not in features:
            raise ParameterError(f"unknown feature {spec.feature!r}", parameter="feature",
                                 allowed=features)
        fault = self.faults.add(spec, self.clock.module_time(mod.id))
        what = f"{spec.module}.{spec.functionality}" if spec.functionality else spec.module
        extra = {"timeout": f" after {spec.after_s:g} s"}.get(spec.mode, "")
        if spec.for_s is not None:
            extra = f" for {spec.for_s:g} s"
        self.events.append(
            time_s=self.clock.now(), module=spec.module, kind="info",
            functionality=spec.functionality,
            message=f"Fault {fault.id} armed on {what}: {spec.mode}{extra}.",
            data={"fault": fault.to_dict()})
        self._persist()
        return fault

    def remove_fault(self, fault_id: str | None = None) -> int:
        """Remove one fault (by id) or all of them; return how many were removed."""
        if fault_id is None:
            n = self.faults.clear()
        else:
            n = 1 if self.faults.remove(fault_id) is not None else 0
        # a timeout fault that struck has left the list, but its call still hangs: end it
        self._release_hanging()
        if n:
            self.events.append(time_s=self.clock.now(), module=None, kind="info",
                               message=f"{n} fault(s) cleared"
                                       + (f" ({fault_id})" if fault_id else "") + ".")
            self._persist()
        return n

    # --- calls -------------------------------------------------------------------------

    async def call(self, module_id: str, name: str, params: dict[str, Any] | None = None,
                   *, idempotency_key: str | None = None, by: str | None = None
                   ) -> dict[str, Any]:
        """Carry out one functionality; return the result body or raise a PlantError.

        ``by`` (who asked: a token's name and role, e.g. ``"mes (operator)"``) is recorded in
        the call's events, for the audit trail. A non-finite number anywhere in ``params`` is
        refused before anything else.
        """
        mod, func = resolve(self.description, module_id, name)
        if mod.id not in self.owned:
            raise UnknownModuleError(f"module {mod.id!r} is not simulated by this process "
                                     f"(it owns: {', '.join(sorted(self.owned))})")
        self._locks.ensure()
        try:
            _check_finite(params or {})
        except ParameterError as exc:
            async with self._locks.state:
                self._refused(mod, func, params, exc, by)
            raise
        fingerprint = json.dumps([module_id, name, params or {}], sort_keys=True, default=str)
        key = idempotency_key
        if key is not None:
            # a different request under a key in use elsewhere (another module's lock)
            self._check_key(key, fingerprint, self._in_flight.get(key))
        async with self._locks.module[mod.id]:
            if key is not None:
                stored = self._idempotent.get(key)
                self._check_key(key, fingerprint, stored[0] if stored else None)
                if stored is not None:
                    return {**stored[1], "replayed": True}
                self._in_flight[key] = fingerprint
            try:
                return await self._execute(mod, func, params, key, fingerprint, by)
            finally:
                if key is not None:
                    self._in_flight.pop(key, None)

    @staticmethod
    def _check_key(key: str, fingerprint: str, used_for: str | None) -> None:
        """Refuse a key already used for another request (422, as the IETF draft says)."""
        if used_for is not None and used_for != fingerprint:
            raise ParameterError(
                f"Idempotency-Key {key!r} was already used for another request",
                parameter="Idempotency-Key")

    def _check(self, mod: ModuleSpec, func: FunctionalitySpec,
               params: dict[str, Any] | None, by: str | None = None) -> CallResult:
        try:
            result = apply_call(self.description, self.state, mod.id, func.name, params)
            if not math.isfinite(result.duration_s):  # a clock at infinity stays there
                raise ParameterError(f"{mod.id}.{func.name}: the call would never end "
                                     f"(duration {result.duration_s!r} s)")
            return result
        except (ParameterError, PreconditionError) as exc:
            self._refused(mod, func, params, exc, by)
            raise

    def _refused(self, mod: ModuleSpec, func: FunctionalitySpec, params: dict[str, Any] | None,
                 exc: ParameterError | PreconditionError, by: str | None) -> None:
        """Log a refused call (its parameters as an excerpt when large) and commit it."""
        shown = bounded_params(params)
        self.events.append(
            time_s=self.clock.module_time(mod.id), module=mod.id, kind="refused",
            component=self._component(mod, func), functionality=func.name, params=shown,
            workpieces=self._at_module(mod), message=refused_message(mod, func, shown,
                                                                     str(exc)),
            data={"error": type(exc).__name__}, by=by)
        if exc.state is None:
            exc.state = self._module_state(mod.id)
        self._persist()

    async def _execute(self, mod: ModuleSpec, func: FunctionalitySpec,
                       params: dict[str, Any] | None, key: str | None = None,
                       fingerprint: str = "", by: str | None = None) -> dict[str, Any]:
        """Check, wait the duration, apply; the new state, the event and the answer under
        its idempotency key are one commit (kept by the journal together)."""
        if self.peers is not None and reads_other_modules(func):
            await self._refresh(mod, func, params, by)
        async with self._locks.state:
            result = self._check(mod, func, params, by)
            version = self._version
            diff = _diff(self.state, result.state)
            involved = self._involved(mod, diff)
            earliest = max([self._ready_at.get(w, 0.0) for w in involved]
                           + [self.clock.module_time(m) for m in diff.touched_modules
                              if m != mod.id] + [0.0])
            if self.disturbances is not None:
                drawn = self.disturbances.draw(mod.id, func.name)
                if drawn is not None:
                    self.inject_fault(drawn)
            fault = self.faults.strike(mod.id, func.name,
                                       max(self.clock.module_time(mod.id), earliest))
        if fault is not None:
            await self._fail(mod, func, result, fault, involved, earliest, by)
        start, end = self.clock.reserve(mod.id, result.duration_s, earliest)
        await self.clock.wait(result.duration_s)
        async with self._locks.state:
            if self._version != version:  # the plant changed while the call ran
                result = self._check(mod, func, params, by)
                diff = _diff(self.state, result.state)
                involved = self._involved(mod, diff)
            remote = sorted(m for m in diff.touched_modules if m not in self.owned)
            if remote:
                # held across the peers' answers: nothing here may change meanwhile
                await self._hand_over(mod, func, result, remote, end, by)
            result.state.check_invariant()
            self.state = result.state
            self._version += 1
            for wp in involved:
                self._ready_at[wp] = end
            event = self._log_call(mod, func, result, diff, involved, end, by)
            body = {
                "ok": True, "module": mod.id, "functionality": func.name,
                "params": result.params, "started_s": start, "finished_s": end,
                "duration_s": result.duration_s,
                # as the call ends: the module's lock, which this call holds, goes with it
                "status": {**self.status(mod.id), "busy": False},
                # the other modules whose places the call changed (a robot's unload),
                # as they are now: a client sees the effect without reading them
                "touched": {m: self.status(m) for m in sorted(diff.touched_modules)
                            if m != mod.id and m in self.owned},
                "events": [event.to_dict()], "log_seq": self.events.last_seq,
                "replayed": False,
            }
            keys, forget = self._remember(key, fingerprint, body)
            self._persist(keys, forget)
        return body

    # --- distributed: peers ------------------------------------------------------------

    async def _refresh(self, mod: ModuleSpec, func: FunctionalitySpec,
                       params: dict[str, Any] | None, by: str | None = None) -> None:
        """Bring the cached view of the peers' modules up to date before a call reads it."""
        assert self.peers is not None
        for module_id in self.peers.modules:
            if module_id in self.owned:
                continue
            try:
                body = await self.peers.fetch(module_id)
            except FaultError as exc:
                shown = bounded_params(params)
                self.events.append(
                    time_s=self.clock.module_time(mod.id), module=mod.id, kind="fault",
                    component=self._component(mod, func), functionality=func.name,
                    params=shown, message=fault_message(mod, func, shown, str(exc)),
                    data={"retryable": exc.retryable, "peer": module_id}, by=by)
                raise
            async with self._locks.state:
                merge_module(self.state, module_id, body, protected=self.owned)
                self.state.check_invariant()
                self._version += 1
            self.clock.observe(module_id, float(body.get("time_s", 0.0)))

    async def _hand_over(self, mod: ModuleSpec, func: FunctionalitySpec, result: CallResult,
                         remote: list[str], end: float, by: str | None = None) -> None:
        """Have the owners of ``remote`` modules apply this call's change of their places."""
        if self.peers is None:
            raise UnknownModuleError(f"{mod.id}.{func.name} changes {', '.join(remote)}, "
                                     "which no peer of this process serves")
        snapshots = [self._status_of(result.state, m) for m in sorted(self.owned)]
        for module_id in remote:
            request = HandoverRequest.model_validate({
                "module": module_id,
                "expect": {"vars": self.state.vars[module_id],
                           "places": self.state.places[module_id]},
                "places": result.state.places[module_id],
                "workpieces": {w: result.state.workpieces[w].to_dict()
                               for w in result.state.places[module_id].values() if w},
                "by": snapshots, "caller": mod.id, "functionality": func.name,
                "time_s": end})
            try:
                await self.peers.handover(module_id, request.model_dump())
            except (PreconditionError, FaultError) as exc:
                kind: EventKind = "refused" if isinstance(exc, PreconditionError) else "fault"
                shown = bounded_params(result.params)
                self.events.append(
                    time_s=end, module=mod.id, kind=kind, component=self._component(mod, func),
                    functionality=func.name, params=shown,
                    message=refused_message(mod, func, shown, str(exc)),
                    data={"peer": module_id}, by=by)
                if exc.state is None or isinstance(exc, PreconditionError):
                    exc.state = self._module_state(mod.id)
                raise

    async def receive_handover(self, request: HandoverRequest) -> dict[str, Any]:
        """The owner's side of a handover: check the caller's expectation, then apply."""
        module_id = request.module
        mod = self.module(module_id)
        if module_id not in self.owned:
            raise UnknownModuleError(f"module {module_id!r} is not simulated by this process")
        self._locks.ensure()
        async with self._locks.state:
            current = {"vars": self.state.vars[module_id],
                       "places": self.state.places[module_id]}
            if current != request.expect:
                raise PreconditionError(
                    f"handover at {module_id} for {request.caller}.{request.functionality} "
                    f"refused: {module_id} changed since it was looked at",
                    state=copy.deepcopy(current))
            self._check_handover(mod, request)
            new = self.state.copy()
            before = self.state
            body = request.model_dump(include={"places", "workpieces"})
            skipped = merge_module(new, module_id, body, protected=self.owned)
            if skipped:
                raise PreconditionError(
                    f"handover at {module_id} refused: {', '.join(skipped)} is held by "
                    "another module of this process", state=copy.deepcopy(current))
            for snapshot in request.by:
                if snapshot.module not in self.owned:
                    merge_module(new, snapshot.module, snapshot.model_dump(),
                                 protected=self.owned)
            violation = handover_violation(before, new)
            if violation:
                raise ParameterError(f"handover at {module_id} refused: {violation}",
                                     parameter="places")
            new.check_invariant()
            diff = _diff(before, new)
            self.state = new
            self._version += 1
            self.clock.reserve(module_id, 0.0, request.time_s)
            wps = list(diff.moved)
            for wp in wps:
                self._ready_at[wp] = request.time_s
            moved = diff.moved.get(wps[0]) if wps else None
            self.events.append(
                time_s=request.time_s, module=module_id, kind="info", workpieces=wps,
                message=f"{module_title(mod)}: handover of {', '.join(wps) or 'nothing'} "
                        f"for {request.caller}.{request.functionality}"
                        + (f" ({moved[0]} -> {moved[1]})." if moved else "."),
                data={"moved_from": moved[0] if moved else None,
                      "moved_to": moved[1] if moved else None, "caller": request.caller})
            self._persist()
        return self.status(module_id)

    def _check_handover(self, mod: ModuleSpec, request: HandoverRequest) -> None:
        """Refuse (422) a handover that does not describe a state of this plant: other places
        than the module's, a workpiece it does not describe, a snapshot of an unknown module."""
        caller = self.description.module(request.caller)
        if caller is None or caller.functionality(request.functionality) is None:
            raise ParameterError(f"handover at {mod.id}: {request.caller[:40]!r}."
                                 f"{request.functionality[:40]!r} is no functionality of this "
                                 "plant", parameter="caller", allowed=self.module_ids)
        for data in [*request.workpieces.values(),
                     *(w for s in request.by for w in s.workpieces.values())]:
            words = [data.material, data.shape, *data.features, *data.checks]
            if any(len(w) > 200 or has_unsafe(w) or "\n" in w for w in words):
                raise ParameterError(f"handover at {mod.id}: workpiece {data.id} is described "
                                     "with control characters or overlong words",
                                     parameter="workpieces")
        names = sorted(p.name for p in mod.places)
        if sorted(request.places) != names:
            raise ParameterError(
                f"handover at {mod.id}: the places must be {', '.join(names)}, got "
                f"{', '.join(sorted(request.places)) or 'none'}", parameter="places",
                allowed=names)
        snapshots = [(mod.id, request.places, request.workpieces)] + [
            (s.module, s.places, s.workpieces) for s in request.by]
        for module_id, places, workpieces in snapshots:
            other = self.description.module(module_id)
            if other is None:
                raise ParameterError(f"handover at {mod.id}: unknown module {module_id!r}",
                                     parameter="by", allowed=self.module_ids)
            if sorted(places) != sorted(p.name for p in other.places):
                raise ParameterError(f"handover at {mod.id}: {module_id} has other places "
                                     f"than {', '.join(sorted(places))}", parameter="by")
            for wp_id in filter(None, places.values()):
                if wp_id not in workpieces and wp_id not in self.state.workpieces:
                    raise ParameterError(
                        f"handover at {mod.id}: workpiece {wp_id!r} at {module_id} is not "
                        "described", parameter="workpieces")

    def _status_of(self, state: PlantState, module_id: str) -> dict[str, Any]:
        places = dict(state.places[module_id])
        return {"module": module_id, "vars": copy.deepcopy(state.vars[module_id]),
                "places": places,
                "workpieces": {w: state.workpieces[w].to_dict() for w in places.values() if w}}

    async def _fail(self, mod: ModuleSpec, func: FunctionalitySpec, result: CallResult,
                    fault: Fault, involved: list[str], earliest: float,
                    by: str | None = None) -> None:
        """Let the fault strike: spend its time, log it, raise. Only ``defect`` and
        ``faulty_material`` change the plant (the workpiece is found not as specified)."""
        mode = fault.spec.mode
        spent = {"timeout": fault.spec.after_s, "misread": result.duration_s,
                 "defect": result.duration_s, "faulty_material": result.duration_s}.get(mode, 0.0)
        if fault.until_s is not None:  # the module is away until then: its timeline says so
            spent = max(fault.until_s - max(self.clock.module_time(mod.id), earliest), 0.0)
        start, end = self.clock.reserve(mod.id, spent, earliest)
        hangs = mode == "timeout"
        ended_early = await self.clock.wait(spent, self._released) if hangs else False
        if mode in ("misread", "defect", "faulty_material"):
            await self.clock.wait(spent)
        reason = fault.reason
        if ended_early:  # the fault was removed or the plant reset while the call hung
            self.clock.release(mod.id)
            end = self.clock.now()
            spent = 0.0
            reason += ", ended early: the fault was removed"
        data: dict[str, Any] = {"fault": fault.id, "mode": mode, "duration_s": spent,
                                "cause": fault.cause}
        if mode == "timeout" and not ended_early:
            reason += f" after {spent:g} s"
        if mode == "misread":
            data["reading"] = "#~?%&" + "!" * (fault.hits % 3)
            reason += f": reading {data['reading']!r} is implausible, the effect was not applied"
        retry_after = None
        if fault.until_s is not None:
            back = fault.until_s - (self.clock.now() if not self.clock.instant else start)
            retry_after = round(max(back, 0.0) / (self.clock.scale.speed or float("inf")), 3)
            reason += f"; back at {format_clock(fault.until_s)} (plant time)"
            data["until_s"] = fault.until_s
        if mode in ("defect", "faulty_material"):
            reason, found = await self._find_defect(mod, fault, involved, reason)
            data |= found
        retryable = fault.retryable and (func.retryable or fault.windowed)
        data["retryable"] = retryable
        shown = bounded_params(result.params)
        self.events.append(
            time_s=end, module=mod.id, kind="fault", component=self._component(mod, func),
            functionality=func.name, params=shown, workpieces=involved,
            message=fault_message(mod, func, shown, reason), data=data, by=by)
        self._persist()
        raise FaultError(f"{mod.id}.{func.name}: {reason}", retryable=retryable,
                         state=self._module_state(mod.id), cause=fault.cause,
                         retry_after_s=retry_after,
                         details={k: v for k, v in data.items()
                                  if k in ("feature", "workpiece", "until_s")})

    async def _find_defect(self, mod: ModuleSpec, fault: Fault, involved: list[str],
                           reason: str) -> tuple[str, dict[str, Any]]:
        """What a failed check finds, applied to the workpiece: a defective feature is
        taken off (it must be made again), faulty material is rejected for good."""
        wp_id = involved[0] if involved else None
        if wp_id is None:
            return reason, {}
        async with self._locks.state:
            new = self.state.copy()
            wp = new.workpieces[wp_id]
            found: dict[str, Any] = {"workpiece": wp_id}
            if fault.spec.mode == "faulty_material":
                wp.rejected = True
                reason += f": {wp_id} is rejected"
            else:
                feature = fault.spec.feature or (wp.features[-1] if wp.features else None)
                if feature in wp.features:
                    wp.features.remove(feature)
                    found["feature"] = feature
                    reason += f": {feature} of {wp_id} is not as specified and must be redone"
            new.check_invariant()
            self.state = new
            self._version += 1
            self._persist()
        return reason, found

    # --- the journal (a plant that survives kill -9) --------------------------------------

    def _open_journal(self, journal: PlantJournal) -> None:
        """Go on from the journal's plant, or write this fresh one into it."""
        digest = description_digest(self._initial_description)
        snap = journal.load(digest)
        if snap is None:
            self._persist(reset=True)
            return
        self.description = PlantDescription.model_validate(snap.description)
        state = PlantState.from_dict(snap.state)
        state.check_invariant()
        self.state = state
        self.clock.restore(snap.clock)
        ready = snap.clock.get("ready_at")
        self._ready_at = {str(k): float(v) for k, v in ready.items()} \
            if isinstance(ready, dict) else {}
        # a journal written under larger bounds keeps its newest events and keys
        self.events.restore([Event.from_record(e) for e in snap.events], snap.base_seq)
        self._idempotent = {k: (f, b) for k, f, b in snap.keys}
        forget = self._forget_oldest_keys()
        self.restored = True
        self.events.append(time_s=self.clock.now(), module=None, kind="info",
                           message=f"The plant {self.description.name} went on from its "
                                   f"state file after a restart.")
        self._persist(forget=forget)

    def _persist(self, keys: list[tuple[str, str, dict[str, Any]]] | None = None,
                 forget: list[str] | None = None, reset: bool = False) -> None:
        """A commit point (called where the state changed, inside the state lock)."""
        if self.journal is None:
            return
        clock = {**self.clock.to_dict(), "ready_at": dict(self._ready_at)}
        since = self.events.base if reset else self.journal.last_seq
        self.journal.save(
            state=self.state.to_dict(), clock=clock,
            events=[e.to_record() for e in self.events.since(since)], keys=keys or [],
            forget=forget or [], base_seq=self.events.base if reset else None,
            description=self.description if reset else None,
            digest=description_digest(self._initial_description) if reset else None,
            keep_events=self.events.max_events, keep_keys=self.max_keys)

    def _remember(self, key: str | None, fingerprint: str, body: dict[str, Any]
                  ) -> tuple[list[tuple[str, str, dict[str, Any]]], list[str]]:
        """Store a successful call's answer under its key; the oldest are forgotten."""
        if key is None:
            return [], []
        self._idempotent[key] = (fingerprint, body)
        return [(key, fingerprint, body)], self._forget_oldest_keys()

    def _forget_oldest_keys(self) -> list[str]:
        """Drop the oldest keys beyond ``max_keys`` (memory); return them (for the journal)."""
        forget = []
        while len(self._idempotent) > self.max_keys:
            old = next(iter(self._idempotent))
            self._idempotent.pop(old)
            forget.append(old)
        return forget

    # --- helpers -----------------------------------------------------------------------

    def _release_hanging(self) -> None:
        """End every call a timeout fault holds (they answer at once, as failed)."""
        self._released.set()
        self._released = asyncio.Event()

    def _module_state(self, module_id: str) -> dict[str, Any]:
        return {"vars": copy.deepcopy(self.state.vars[module_id]),
                "places": dict(self.state.places[module_id])}

    @staticmethod
    def _component(mod: ModuleSpec, func: FunctionalitySpec) -> str | None:
        comp = mod.component_of(func.name)
        return comp.id if comp else None

    def _at_module(self, mod: ModuleSpec) -> list[str]:
        """The workpiece at the module's working place, if any (as a list)."""
        first = self.state.places[mod.id].get(mod.working_place)
        return [first] if first else []

    def _involved(self, mod: ModuleSpec, diff: _Diff) -> list[str]:
        """The workpieces a call works on: those it moved or changed, else the one at the
        module's working place (a robot's tray, a machine's fixture)."""
        found = list(dict.fromkeys([*diff.moved, *diff.added_features, *diff.added_checks]))
        return found or self._at_module(mod)

    def _log_call(self, mod: ModuleSpec, func: FunctionalitySpec, result: CallResult,
                  diff: _Diff, involved: list[str], end: float, by: str | None = None
                  ) -> Event:
        wp = involved[0] if involved else None
        moved = diff.moved.get(wp) if wp else None
        data: dict[str, Any] = {
            "added_features": diff.added_features.get(wp, []) if wp else [],
            "added_checks": diff.added_checks.get(wp, []) if wp else [],
            "moved_from": moved[0] if moved else None,
            "moved_to": moved[1] if moved else None,
            "duration_s": result.duration_s,
        }
        if data["added_features"]:  # what it was made with: the colour loaded, the tool
            data["vars"] = dict(result.state.vars.get(mod.id, {}))
        return self.events.append(
            time_s=end, module=mod.id, kind="call", component=self._component(mod, func),
            functionality=func.name, params=result.params, workpieces=involved,
            message=call_message(mod, func, result.params, data, wp,
                                 result.state.vars.get(mod.id)), data=data, by=by)

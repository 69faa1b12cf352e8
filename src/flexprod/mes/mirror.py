"""The MES's mirror of the plant: the last observed status of every module, kept current so
that a step reads only what may have changed.

A module's status is observed when it is read (``GET /{module}/status``) or when a call on it
answers (the answer carries the module's status, taken inside the plant right after the
call, and the call's event with its sequence number). A mirrored status stays current until
the plant's event log shows a later event that touched the module: an event *of* the module,
or one that moved a workpiece from or to it (a robot's ``load``/``unload``), or a reset. The
log is read incrementally (``GET /events?since=N``, one request for the whole plant), so
that a plan over a 50-module plant reads the events and the few modules that changed, not
50 statuses.

A call's answer also carries the status of the other modules whose places it changed (a
robot's ``unload`` shows the destination with the workpiece in it: the observation of a
transport's effect) and the plant's last event number (``log_seq``). Modules an order holds
change only by that order's own calls (the locks see to that), so within a step the mirror
is used without reading the log (``sync=False``); a transport (the robot may have served
another order) reads the log only if an event happened that no answer of this MES carried
(``sync="quiet"``); a plan always reads it (someone may have reset the plant a moment ago).
Without an events service in the twin, every status is read every time.
"""

from __future__ import annotations

import asyncio
from typing import Any, Literal

from flexprod.errors import ExecutionError, InvariantError
from flexprod.mes.plant_client import PlantClient
from flexprod.model.state import PlantState
from flexprod.twin.view import state_from_statuses

__all__ = ["PlantMirror"]


def _moved_modules(event: dict[str, Any]) -> set[str]:
    data = event.get("data") or {}
    out = set()
    for key in ("moved_from", "moved_to"):
        value = data.get(key)
        if isinstance(value, str) and "/" in value:
            out.add(value.split("/", 1)[0])
    return out


class PlantMirror:
    """See the module doc."""

    def __init__(self, client: PlantClient) -> None:
        self.client = client
        self._modules = list(client.twin.status_urls)
        self._bodies: dict[str, dict[str, Any]] = {}
        self._as_of: dict[str, int] = {}  # module -> the last event its status reflects
        self._seq = 0  # the plant's events are read up to here
        self._noted = 0  # the latest event an answer carried (a later read reflects it)
        self._heard: set[int] = set()  # events beyond _seq that answers carried
        self._latest = 0  # the plant's last event as the latest answer said
        self._stale: set[str] = set(self._modules)
        self._lock = asyncio.Lock()
        self.reads = 0  # status reads (for the benchmark)

    @property
    def _follows_log(self) -> bool:
        return self.client.twin.events_url is not None

    def note_answer(self, body: Any) -> None:
        """A call's answer: its module's status as of its event; the modules it moved a
        workpiece from or to are stale."""
        if not isinstance(body, dict) or not isinstance(body.get("status"), dict):
            return  # an answer that shows nothing (the executor reads the module then)
        events = [e for e in body.get("events") or [] if isinstance(e, dict)]
        seq = max((int(e.get("seq") or 0) for e in events), default=0)
        self._noted = max(self._noted, seq)
        self._heard |= {int(e.get("seq") or 0) for e in events}
        if isinstance(body.get("log_seq"), int) and not body.get("replayed"):
            self._latest = max(self._latest, int(body["log_seq"]))
        status = body.get("status")
        own = status.get("module") if isinstance(status, dict) else None
        for event in events:
            self._moved(event, own)
        touched = body.get("touched")
        others = list(touched.values()) if isinstance(touched, dict) else []
        for observed in [status, *others]:
            if isinstance(observed, dict) and isinstance(observed.get("module"), str) and seq:
                self._observe(str(observed["module"]), observed, seq)

    def _observe(self, module: str, status: dict[str, Any], seq: int) -> None:
        """A status taken inside the plant right after event ``seq``."""
        if seq >= self._as_of.get(module, -1):
            self._bodies[module] = status
            self._as_of[module] = seq
            self._stale.discard(module)

    def _quiet(self) -> bool:
        """Whether every event up to the latest answer's ``log_seq`` came with the answers
        of this MES's own calls (so nothing else has happened since the log was read)."""
        while self._seq + 1 in self._heard:
            self._seq += 1
            self._heard.discard(self._seq)
        return self._latest > 0 and self._seq >= self._latest

    def _moved(self, event: dict[str, Any], own: Any) -> None:
        """A call of one module moved a workpiece from or to another one. Only places can
        change that way (an effect assigns its own module's variables only), so a current
        source is brought up to date (the place is empty now); the destination is read
        (that is the observation of the effect)."""
        data = event.get("data") or {}
        seq = int(event.get("seq") or 0)
        src, dst = data.get("moved_from"), data.get("moved_to")
        if isinstance(dst, str) and "/" in dst and dst.split("/", 1)[0] != own:
            self._stale.add(dst.split("/", 1)[0])
        if not (isinstance(src, str) and "/" in src):
            return
        module, place = src.split("/", 1)
        body = self._bodies.get(module)
        if module == own or body is None or module in self._stale:
            if module != own:
                self._stale.add(module)
            return
        places = dict(body.get("places") or {})
        held = places.get(place)
        places[place] = None
        pieces = {k: v for k, v in (body.get("workpieces") or {}).items() if k != held}
        self._bodies[module] = {**body, "places": places, "workpieces": pieces}
        self._as_of[module] = max(self._as_of.get(module, -1), seq)

    async def _sync(self) -> None:
        """Read the plant's new events; what they touched is stale."""
        if not self._follows_log:
            self._stale = set(self._modules)
            return
        if not self._as_of:  # nothing observed yet: only where the log stands matters
            self._stale = set(self._modules)
            for event in await self.client.events_since(0, last=1):
                self._seq = max(self._seq, int(event.get("seq") or 0))
            return
        for event in await self.client.events_since(self._seq):
            seq = int(event.get("seq") or 0)
            module = event.get("module")
            touched = _moved_modules(event) | ({str(module)} if module else set())
            if not module:  # a reset, or an event of the whole plant
                touched = set(self._modules)
            for mod in touched:
                if seq > self._as_of.get(mod, -1):
                    self._stale.add(mod)
            self._seq = max(self._seq, seq)

    async def bodies(self, modules: list[str] | None = None, *,
                     sync: bool | Literal["quiet"] = True) -> dict[str, dict[str, Any]]:
        """The status of ``modules`` (all: ``None``), read where it may have changed.
        ``sync``: read the log first (``True``); only if something may have happened that
        this MES's answers did not carry (``"quiet"``); or not at all (``False``)."""
        names = list(self._modules) if modules is None else list(modules)
        async with self._lock:
            if sync is True or (sync == "quiet" and not self._quiet()):
                await self._sync()
            read = [m for m in names if m in self._stale or m not in self._bodies]
            as_of = max(self._seq, self._noted)  # what happened before the reads begin
            if read:
                fresh = await self.client.statuses(read)
                self.reads += len(read)
                for module, body in fresh.items():
                    self._bodies[module] = body
                    self._as_of[module] = as_of
                    self._stale.discard(module)
            return {m: self._bodies[m] for m in names}

    def forget(self, modules: list[str] | None = None) -> None:
        """Read these again next time (a torn snapshot, an answer that was lost)."""
        self._stale |= set(self._modules if modules is None else modules)

    async def state(self, modules: list[str] | None = None, *,
                    sync: bool | Literal["quiet"] = True, attempts: int = 8) -> PlantState:
        """One consistent state of ``modules`` (all: ``None``). A workpiece that moved
        between two observations shows up twice; those modules are read again."""
        for _ in range(attempts):
            state = state_from_statuses(await self.bodies(modules, sync=sync))
            try:
                state.check_invariant()
            except InvariantError:
                self.forget(modules)
                sync = True
                await asyncio.sleep(0.005)
                continue
            return state
        raise ExecutionError(f"no consistent snapshot of the plant in {attempts} reads: "
                             "workpieces keep moving between the status reads")

"""The plant's event log: structured records, the paper's text form, per-workpiece history.

Records follow docs/architecture.md::

    {"seq", "time_s", "module", "component", "kind", "functionality", "params", "workpiece",
     "message", "data": {"added_features", "added_checks", "moved_from", "moved_to",
     "duration_s", ...}}

``kind`` is ``call`` (succeeded), ``refused`` (parameter/precondition error), ``fault``
(injected fault) or ``info``. Messages are written from the description (the module's name,
the functionality's description, the parameters), never per plant. The text form is the
paper's: ``[robotino_7] [00:00:12] Robotino_7 has docked with cnc_1.``
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

from flexprod.model.description import FunctionalitySpec, ModuleSpec
from flexprod.plant.clock import format_clock

__all__ = [
    "Event",
    "EventKind",
    "EventLog",
    "call_message",
    "fault_message",
    "module_title",
    "refused_message",
]

EventKind = Literal["call", "refused", "fault", "info"]


def _empty_data() -> dict[str, Any]:
    return {"added_features": [], "added_checks": [], "moved_from": None, "moved_to": None,
            "duration_s": 0.0}


@dataclass(frozen=True)
class Event:
    """One entry of the log; ``workpiece`` is the (first) workpiece the call involved."""

    seq: int
    time_s: float
    module: str | None
    kind: EventKind
    message: str
    component: str | None = None
    functionality: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    workpiece: str | None = None
    data: dict[str, Any] = field(default_factory=_empty_data)
    workpieces: tuple[str, ...] = ()  # every workpiece involved (for the history index)

    def to_dict(self) -> dict[str, Any]:
        return {
            "seq": self.seq, "time_s": self.time_s, "module": self.module,
            "component": self.component, "kind": self.kind,
            "functionality": self.functionality, "params": dict(self.params),
            "workpiece": self.workpiece, "message": self.message, "data": dict(self.data),
        }

    def to_record(self) -> dict[str, Any]:
        """Everything, for the plant's journal (``to_dict`` plus the workpieces)."""
        return self.to_dict() | {"workpieces": list(self.workpieces)}

    @classmethod
    def from_record(cls, data: dict[str, Any]) -> Event:
        return cls(seq=int(data["seq"]), time_s=float(data["time_s"]), module=data["module"],
                   kind=data["kind"], message=str(data["message"]),
                   component=data.get("component"), functionality=data.get("functionality"),
                   params=dict(data.get("params") or {}), workpiece=data.get("workpiece"),
                   data=dict(data.get("data") or {}),
                   workpieces=tuple(data.get("workpieces") or ()))

    def text(self) -> str:
        """The paper's form: ``[module] [hh:mm:ss] message``."""
        return f"[{self.module or 'plant'}] [{format_clock(self.time_s)}] {self.message}"


def module_title(mod: ModuleSpec) -> str:
    """The module's name with a capital first letter, as a sentence subject."""
    name = mod.name.strip() or mod.id
    return name[0].upper() + name[1:]


def _params_text(params: dict[str, Any]) -> str:
    shown = {k: v for k, v in params.items() if v is not None}
    if not shown:
        return ""
    return " (" + ", ".join(f"{k}={v}" for k, v in shown.items()) + ")"


class _Blank(dict[str, Any]):
    """Placeholders without a value (a parameter left out) read as "-"."""

    def __missing__(self, key: str) -> str:
        return "-"


def call_message(mod: ModuleSpec, func: FunctionalitySpec, params: dict[str, Any],
                 data: dict[str, Any], workpiece: str | None,
                 values: dict[str, Any] | None = None) -> str:
    """A sentence for a successful call, built only from the description and the outcome.

    The functionality's own ``message`` template (the paper's "Robotino has docked with
    cnc_1.") is used where the description has one; ``values`` fills its placeholders. The
    generic sentence says what moved and what was gained, which a template says in its words
    (and the event's data holds in any case).
    """
    if func.message is not None:
        fields = {**(values or {}), **{k: v for k, v in params.items() if v is not None},
                  "module": module_title(mod), "module_id": mod.id,
                  "workpiece": workpiece or "the workpiece"}
        return func.message.format_map(_Blank(fields))
    text = (f"{module_title(mod)} finished {func.name}{_params_text(params)}: "
            f"{func.description.strip().rstrip('.')}.")
    if data.get("moved_from") and data.get("moved_to"):
        text += f" {workpiece} moved from {data['moved_from']} to {data['moved_to']}."
    gained = list(data.get("added_features", [])) + list(data.get("added_checks", []))
    if gained and workpiece:
        text += f" {workpiece} now has {', '.join(gained)}."
    return text


def _reason(mod: ModuleSpec, func: FunctionalitySpec, reason: str) -> str:
    prefix = f"{mod.id}.{func.name}: "
    return reason[len(prefix):] if reason.startswith(prefix) else reason


def refused_message(mod: ModuleSpec, func: FunctionalitySpec, params: dict[str, Any],
                    reason: str) -> str:
    return (f"{module_title(mod)} refused {func.name}{_params_text(params)}: "
            f"{_reason(mod, func, reason)}")


def fault_message(mod: ModuleSpec, func: FunctionalitySpec, params: dict[str, Any],
                  reason: str) -> str:
    return (f"{module_title(mod)} failed in {func.name}{_params_text(params)}: "
            f"{_reason(mod, func, reason)}")


class EventLog:
    """Append-only list of events with a per-workpiece index and async waiting for news."""

    def __init__(self) -> None:
        self._events: list[Event] = []
        self._history: dict[str, list[Event]] = {}
        self._base = 0  # sequence number of the event before the first kept one
        self._waiters: set[asyncio.Future[None]] = set()

    def __len__(self) -> int:
        return len(self._events)

    @property
    def last_seq(self) -> int:
        return self._events[-1].seq if self._events else self._base

    def clear(self) -> None:
        """Forget every event (a plant reset); sequence numbers keep growing, so a client
        following the log with ``since`` never mistakes new events for old ones."""
        self._base = self.last_seq
        self._events.clear()
        self._history.clear()
        self._wake()

    def restore(self, events: list[Event], base: int) -> None:
        """The log as a journal kept it (a restarted plant)."""
        self._base = base
        self._events = list(events)
        self._history.clear()
        for event in self._events:
            for wp in event.workpieces:
                self._history.setdefault(wp, []).append(event)

    @property
    def base(self) -> int:
        """The sequence number before the first event kept (a reset forgets the older)."""
        return self._base

    def append(self, *, time_s: float, module: str | None, kind: EventKind, message: str,
               component: str | None = None, functionality: str | None = None,
               params: dict[str, Any] | None = None, workpieces: Iterable[str] = (),
               data: dict[str, Any] | None = None) -> Event:
        wps = tuple(dict.fromkeys(workpieces))
        full = _empty_data()
        full.update(data or {})
        event = Event(
            seq=self.last_seq + 1, time_s=round(time_s, 3), module=module, kind=kind,
            message=message, component=component, functionality=functionality,
            params=dict(params or {}), workpiece=wps[0] if wps else None, data=full,
            workpieces=wps,
        )
        self._events.append(event)
        for wp in wps:
            self._history.setdefault(wp, []).append(event)
        self._wake()
        return event

    def since(self, seq: int = 0) -> list[Event]:
        """Events with a sequence number greater than ``seq``."""
        # sequence numbers are base+1 .. base+n without gaps
        start = max(seq - self._base, 0)
        return self._events[start:]

    def history(self, workpiece: str) -> list[Event]:
        """Every event that involved the workpiece, oldest first."""
        return list(self._history.get(workpiece, []))

    def text(self, since: int = 0) -> str:
        return "\n".join(e.text() for e in self.since(since))

    async def wait(self, since: int, timeout_s: float | None = None) -> list[Event]:
        """Events after ``since``; if there are none yet, wait for the next append."""
        news = self.since(since)
        if news:
            return news
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiters.add(fut)
        try:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(fut, timeout_s)
        finally:
            self._waiters.discard(fut)
        return self.since(since)

    def _wake(self) -> None:
        for fut in list(self._waiters):
            if not fut.done():
                loop = fut.get_loop()
                if loop.is_closed():
                    continue
                loop.call_soon_threadsafe(_resolve, fut)
        self._waiters.clear()


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)

"""The plant's event log: structured records, the paper's text form, per-workpiece history.

Records follow docs/architecture.md::

    {"seq", "time_s", "module", "component", "kind", "functionality", "params", "workpiece",
     "message", "data": {"added_features", "added_checks", "moved_from", "moved_to",
     "duration_s", "vars" (a call that made a feature: the module's variables), ...}}

``kind`` is ``call`` (succeeded), ``refused`` (parameter/precondition error), ``fault``
(injected fault) or ``info``. Messages are written from the description (the module's name,
the functionality's description, the parameters), never per plant. The text form is the
paper's: ``[robotino_7] [00:00:12] Robotino_7 has docked with cnc_1.`` A call's events also
carry ``by`` (who asked, e.g. ``"mes (operator)"``) when the caller said so; the text form
leaves it out.

Whatever a client sends, the log stays small and valid JSON, because every client can read
it and a refused call must cost the plant nothing:

- an event holds only finite numbers: ``NaN``/``Infinity`` anywhere in ``params`` or
  ``data`` become the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"`` (strict JSON has no
  such numbers), other values that are not JSON become their ``str``; strings in ``data``
  are cut to :data:`MESSAGE_KEPT_CHARS`;
- ``params`` whose JSON is longer than :data:`PARAMS_KEPT_BYTES` are kept as an excerpt:
  ``{"_excerpt": <the first PARAMS_EXCERPT_CHARS characters of the JSON>,
  "_size_bytes": <the size of the whole JSON>}``; a ``message`` longer than
  :data:`MESSAGE_KEPT_CHARS` is cut and says how long it was;
- the log keeps the last :data:`EVENTS_KEPT` events (configurable), dropping the oldest.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

from flexprod.model.description import FunctionalitySpec, ModuleSpec
from flexprod.plant.clock import format_clock
from flexprod.text_safety import one_line

__all__ = [
    "EVENTS_KEPT",
    "MESSAGE_KEPT_CHARS",
    "PARAMS_EXCERPT_CHARS",
    "PARAMS_KEPT_BYTES",
    "Event",
    "EventKind",
    "EventLog",
    "bounded_params",
    "json_safe",
    "call_message",
    "events_text",
    "fault_message",
    "module_title",
    "refused_message",
]

EventKind = Literal["call", "refused", "fault", "info"]

#: how many events the log keeps (in memory and in the journal); the oldest go first
EVENTS_KEPT = 50_000
#: ``params`` whose JSON (as ``json.dumps`` writes it: ASCII) is at most this long are kept
PARAMS_KEPT_BYTES = 1024
#: ... longer ones as an excerpt of this many characters of their JSON
PARAMS_EXCERPT_CHARS = 200
#: a longer message (an error quoting a huge value) is cut to this many characters
MESSAGE_KEPT_CHARS = 2000
#: ``by`` (who asked) is a token's name and role: longer is cut
BY_KEPT_CHARS = 200
_INT_BITS_KEPT = 1024  # a float's range: larger integers are no sensible parameter
_NESTING_KEPT = 32  # deeper lists/dicts are shown as "..." (and recursion stays bounded)


def json_safe(value: Any, max_str: int | None = None) -> Any:
    """``value`` as strict JSON can hold it: non-finite floats become ``"NaN"``,
    ``"Infinity"`` or ``"-Infinity"``, tuples lists, keys strings, anything else its ``str``
    (``json.dumps(..., allow_nan=False)`` never fails on the result); with ``max_str``,
    longer strings are cut."""
    return _safe(value, 0, max_str)


def _safe(value: Any, depth: int, max_str: int | None) -> Any:
    if isinstance(value, (dict, list, tuple)) and depth >= _NESTING_KEPT:
        return "..."
    if isinstance(value, str):
        return value if max_str is None else _clip(value, max_str)
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, int):  # Python cannot even print an int of 4300 digits
        return value if value.bit_length() <= _INT_BITS_KEPT else f"<integer of " \
            f"{value.bit_length()} bits>"
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, dict):
        return {_safe(str(k), depth, max_str): _safe(v, depth + 1, max_str)
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_safe(v, depth + 1, max_str) for v in value]
    return _safe(str(value), depth, max_str)


def bounded_params(params: dict[str, Any] | None) -> dict[str, Any]:
    """What an event keeps of a call's parameters: them (JSON-safe) if short, else an
    excerpt with the original size, so that a refused 3 MB body costs the log ~200 bytes."""
    safe: dict[str, Any] = json_safe(dict(params or {}))
    text = json.dumps(safe, allow_nan=False)  # ASCII: characters are bytes
    if len(text) <= PARAMS_KEPT_BYTES:
        return safe
    return {"_excerpt": text[:PARAMS_EXCERPT_CHARS], "_size_bytes": len(text)}


def _clip(text: str, limit: int) -> str:
    """``text`` cut to ``limit`` characters, saying how long it was."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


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
    by: str | None = None  # who asked for the call (a token's name and role), if known

    def __post_init__(self) -> None:
        # every event, however made (appended, restored), is small and strict JSON
        set_ = object.__setattr__
        set_(self, "params", bounded_params(self.params))
        set_(self, "data", json_safe(dict(self.data), MESSAGE_KEPT_CHARS))
        set_(self, "message", _clip(str(self.message), MESSAGE_KEPT_CHARS))
        if not math.isfinite(self.time_s):  # a clock can't say this; keep the JSON valid
            set_(self, "data", self.data | {"time_s": json_safe(self.time_s)})
            set_(self, "time_s", 0.0)
        if self.by is not None:
            set_(self, "by", _clip(str(self.by), BY_KEPT_CHARS))

    def to_dict(self) -> dict[str, Any]:
        """The record clients read (``by`` only where it is known)."""
        out = {
            "seq": self.seq, "time_s": self.time_s, "module": self.module,
            "component": self.component, "kind": self.kind,
            "functionality": self.functionality, "params": dict(self.params),
            "workpiece": self.workpiece, "message": self.message, "data": dict(self.data),
        }
        if self.by is not None:
            out["by"] = self.by
        return out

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
                   workpieces=tuple(data.get("workpieces") or ()), by=data.get("by"))

    def text(self) -> str:
        """The paper's form: ``[module] [hh:mm:ss] message``, one line whatever a parameter
        value in the message holds (no control characters, no line breaks)."""
        return one_line(f"[{self.module or 'plant'}] [{format_clock(self.time_s)}] "
                        f"{self.message}")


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


def events_text(events: list[Event]) -> str:
    """Events in the paper's text form, one line each."""
    return "".join(e.text() + "\n" for e in events)


class EventLog:
    """The last ``max_events`` events with a per-workpiece index and async waiting for news.

    Sequence numbers grow without gaps for the life of the plant (a reset or the bound
    drops events, never numbers): ``base`` is the number before the first event kept.
    """

    def __init__(self, max_events: int = EVENTS_KEPT) -> None:
        if max_events < 1:
            raise ValueError("an event log keeps at least one event")
        self.max_events = max_events
        self._events: deque[Event] = deque()
        self._history: dict[str, deque[Event]] = {}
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
        """The log as a journal kept it (a restarted plant); of a longer one, the last
        ``max_events``. ``base`` counts where the journal kept no events before the first."""
        kept = list(events)[-self.max_events:]
        self._base = kept[0].seq - 1 if kept else base
        self._events = deque(kept)
        self._history.clear()
        for event in self._events:
            for wp in event.workpieces:
                self._history.setdefault(wp, deque()).append(event)

    @property
    def base(self) -> int:
        """The sequence number before the first event kept (a reset forgets the older, the
        bound drops the oldest)."""
        return self._base

    def append(self, *, time_s: float, module: str | None, kind: EventKind, message: str,
               component: str | None = None, functionality: str | None = None,
               params: dict[str, Any] | None = None, workpieces: Iterable[str] = (),
               data: dict[str, Any] | None = None, by: str | None = None) -> Event:
        """Log one event (its params and message bounded, see the module doc); beyond
        ``max_events`` the oldest is dropped."""
        wps = tuple(dict.fromkeys(workpieces))
        full = _empty_data()
        full.update(data or {})
        event = Event(
            seq=self.last_seq + 1, time_s=round(time_s, 3), module=module, kind=kind,
            message=message, component=component, functionality=functionality,
            params=dict(params or {}), workpiece=wps[0] if wps else None, data=full,
            workpieces=wps, by=by,
        )
        self._events.append(event)
        for wp in wps:
            self._history.setdefault(wp, deque()).append(event)
        while len(self._events) > self.max_events:
            self._drop_oldest()
        self._wake()
        return event

    def _drop_oldest(self) -> None:
        old = self._events.popleft()
        self._base = old.seq
        for wp in old.workpieces:
            hist = self._history.get(wp)
            if hist and hist[0] is old:
                hist.popleft()
            if not hist:
                self._history.pop(wp, None)

    def query(self, since: int = 0, module: str | None = None,
              last: int | None = None) -> list[Event]:
        """What a reader of the log asks for (REST ``GET /events``, OPC UA
        ``plant.events_since``): the events after ``since``, of ``module`` only when given,
        the last ``last`` of those when given."""
        found = self.since(since)
        if module:
            found = [e for e in found if e.module == module]
        return found[-last:] if last else found

    def since(self, seq: int = 0) -> list[Event]:
        """Events with a sequence number greater than ``seq``, of those kept: a ``seq``
        before ``base`` (events dropped by a reset or the bound) gets every event kept."""
        # sequence numbers are base+1 .. base+n without gaps: the news are the last ones
        count = self.last_seq - seq
        if count <= 0:
            return []
        if count >= len(self._events):
            return list(self._events)
        news = list(itertools.islice(reversed(self._events), count))
        news.reverse()
        return news

    def history(self, workpiece: str) -> list[Event]:
        """Every event kept that involved the workpiece, oldest first."""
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

"""Plant events as OPC UA events: one event type, one generator per emitting node.

Each plant event is emitted twice: on its module's object (or the plant object, for events
of no served module) and on the standard ``Server`` object, where a client that wants every
event subscribes. Its source is the module object; Message is the paper's text form.
"""

from __future__ import annotations

import json
from typing import Any

from asyncua import Node, Server, ua
from asyncua.server.event_generator import EventGenerator

from flexprod.plant.events import Event, events_text

__all__ = ["EVENT_TYPE", "SEVERITY", "PlantEvents", "events_body"]

#: browse name of the event type (a subtype of BaseEventType)
EVENT_TYPE = "FlexprodEventType"
#: event kind -> OPC UA severity (1..1000)
SEVERITY = {"info": 100, "call": 200, "refused": 500, "fault": 800}
_FIELDS = [("Seq", ua.VariantType.Int64), ("Kind", ua.VariantType.String),
           ("Module", ua.VariantType.String), ("Functionality", ua.VariantType.String),
           ("Record", ua.VariantType.String)]
_SERVER = ua.NodeId(ua.Int32(ua.ObjectIds.Server))


def events_body(found: list[Event], fmt: str) -> str:
    """The body of REST ``GET /events`` for these events: a JSON list or text lines."""
    if fmt == "text":
        return events_text(found)
    return json.dumps([e.to_dict() for e in found])


class PlantEvents:
    """Emits plant events; :meth:`setup` once the sources exist."""

    def __init__(self, server: Server, ns: int) -> None:
        self.server, self.ns = server, ns
        self._generators: dict[ua.NodeId, EventGenerator] = {}
        self._names: dict[ua.NodeId, str] = {}
        self._type: Node | None = None

    async def setup(self, sources: dict[str, Node]) -> None:
        """A generator for each source node (by name) and one for the Server object."""
        self._type = await self.server.create_custom_event_type(
            self.ns, EVENT_TYPE, ua.ObjectIds.BaseEventType, list(_FIELDS))
        server_node = _SERVER
        for name, node in sources.items():
            self._generators[node.nodeid] = await self.server.get_event_generator(
                self._type, node.nodeid)
            self._names[node.nodeid] = name
        self._generators[server_node] = await self.server.get_event_generator(
            self._type, server_node)

    async def emit(self, event: Event, source: Node) -> None:
        """Trigger the event on its source and on the Server object."""
        for emitting in (source.nodeid, _SERVER):
            gen = self._generators[emitting]
            _fill(gen.event, event, source.nodeid, self._names[source.nodeid])
            await gen.trigger(message=event.text())


def _fill(obj: Any, event: Event, source: ua.NodeId, name: str) -> None:
    obj.SourceNode, obj.SourceName = source, name
    obj.Severity = SEVERITY.get(event.kind, 100)
    obj.Seq, obj.Kind = event.seq, event.kind
    obj.Module, obj.Functionality = event.module or "", event.functionality or ""
    obj.Record = json.dumps(event.to_dict())

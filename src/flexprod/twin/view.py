"""What a reader of the twin gets: the plant as rebuilt from the AAS, plus its service URLs.

The agents and the MES work on a :class:`TwinPlant` only. It is produced by
``flexprod.twin.client`` from any AAS API v3 server, or (for tests and offline tools) by
:func:`twin_from_description` with the same result the AAS round trip gives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

from flexprod.model.description import PlantDescription
from flexprod.model.state import PlantState, WorkpieceState
from flexprod.security.hosts import ControlHosts
from flexprod.twin.addresses import ServiceAddresses
from flexprod.twin.interfaces import ModuleInterface, OpcUaAddress

__all__ = ["TwinPlant", "state_from_statuses", "twin_from_description"]


@dataclass(frozen=True)
class TwinPlant:
    """The plant as its digital twin describes it.

    ``description`` holds modules, skills, functionalities (with parameters, preconditions and
    effects), technical data, materials and process rules; its ``stock`` is empty because
    dynamic data is not copied into the twin. ``functionality_urls`` maps (module id,
    functionality name) to the control URL the AAS holds; ``status_urls`` maps a module id to
    its live status service. No other URL may ever be called.
    """

    description: PlantDescription
    functionality_urls: dict[tuple[str, str], str]
    status_urls: dict[str, str]
    events_url: str | None = None
    faults_url: str | None = None  # the disturbance service (admin), if the plant has one
    aas_url: str | None = None
    shell_ids: dict[str, str] = field(default_factory=dict)  # module id -> AAS id
    # module id -> its Asset Interfaces Description, by protocol ("http", "opcua")
    interfaces: dict[str, dict[str, ModuleInterface]] = field(default_factory=dict)

    def url(self, module_id: str, name: str) -> str | None:
        return self.functionality_urls.get((module_id, name))

    def _cached(self, name: str, build: Callable[[], frozenset[str]]) -> frozenset[str]:
        """Built once per content: the URL sets are asked before every request."""
        key = (id(self.functionality_urls), len(self.functionality_urls),
               id(self.status_urls), len(self.status_urls), self.events_url, self.faults_url)
        cached = self.__dict__.get(name)
        if cached is None or cached[0] != key:
            self.__dict__[name] = cached = (key, build())
        return cast(frozenset[str], cached[1])

    @property
    def call_urls(self) -> frozenset[str]:
        """The URLs a functionality may be called at (POST)."""
        return self._cached("_call_urls", lambda: frozenset(self.functionality_urls.values()))

    def urls_outside(self, hosts: ControlHosts) -> list[str]:
        """The URLs of this twin that are not on the plant's control ``hosts``, sorted."""
        return sorted(u for u in self.allowed_urls if not hosts.allows(u))

    @property
    def allowed_urls(self) -> frozenset[str]:
        """Every URL the MES may reach: the twin's functionality, status, events and faults
        URLs."""
        def build() -> frozenset[str]:
            services = {u for u in (self.events_url, self.faults_url) if u}
            return self.call_urls | frozenset(self.status_urls.values()) | frozenset(services)
        return self._cached("_allowed", build)


def twin_from_description(description: PlantDescription, control_url: str, *,
                          opcua: OpcUaAddress | None = None) -> TwinPlant:
    """The twin view of a description without an AAS server (what the AAS round trip yields,
    the interfaces aside); with ``opcua``, the modules are reached over OPC UA."""
    where = ServiceAddresses(control_url, opcua)
    urls = {(m.id, f.name): where.functionality(m.id, f.name)
            for m in description.modules for f in m.functionalities}
    return TwinPlant(
        description=description.model_copy(update={"stock": []}),
        functionality_urls=urls,
        status_urls={m.id: where.status(m.id) for m in description.modules},
        events_url=where.events(),
        faults_url=where.faults(),
    )


def state_from_statuses(statuses: dict[str, dict[str, Any]]) -> PlantState:
    """Rebuild a :class:`PlantState` from the JSON of every module's ``GET /{module}/status``.

    A status body is ``{"module": id, "vars": {...}, "places": {place: wp_id | null},
    "workpieces": {wp_id: {id, material, shape, features, checks, returned}}, ...}`` listing
    the workpieces at that module.
    """
    state = PlantState()
    for module_id, body in statuses.items():
        state.vars[module_id] = dict(body.get("vars", {}))
        state.places[module_id] = dict(body.get("places", {}))
        for wp_id, wp in body.get("workpieces", {}).items():
            state.workpieces[wp_id] = WorkpieceState.from_dict(wp)
    return state

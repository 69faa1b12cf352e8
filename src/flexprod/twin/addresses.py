"""Where the twin says the plant is reached: one choice between the REST control services
and an OPC UA server, for the twin written to the AAS server and for the one made without.

Every functionality, status and events address is REST or, when the modules speak OPC UA, an
``opc.tcp://`` one (named as :mod:`flexprod.model.addresses` says); the simulator's
disturbance service stays REST.
"""

from __future__ import annotations

from dataclasses import dataclass

from flexprod.model.addresses import PLANT_OBJECT, functionality_path, method_node, variable_node
from flexprod.twin.interfaces import OpcUaAddress

__all__ = ["ServiceAddresses", "events_url", "faults_url", "functionality_url", "status_url"]


def functionality_url(control_url: str, module_id: str, name: str) -> str:
    """The control-service URL of a functionality (the paper's URL scheme)."""
    return f"{control_url.rstrip('/')}/{functionality_path(module_id, name)}"


def status_url(control_url: str, module_id: str) -> str:
    """The live status service of a module."""
    return f"{control_url.rstrip('/')}/{module_id}/status"


def faults_url(control_url: str) -> str:
    """The plant's disturbance service (GET the armed faults; POST one, DELETE all: admin)."""
    return control_url.rstrip("/") + "/faults"


def events_url(control_url: str) -> str:
    """The plant-wide event log of the control services."""
    return f"{control_url.rstrip('/')}/events"


@dataclass(frozen=True)
class ServiceAddresses:
    """The plant's services under ``control_url``, its modules on ``opcua`` when given."""

    control_url: str
    opcua: OpcUaAddress | None = None

    def functionality(self, module_id: str, name: str) -> str:
        if self.opcua is not None:
            return self.opcua.url(method_node(module_id, name))
        return functionality_url(self.control_url, module_id, name)

    def status(self, module_id: str) -> str:
        if self.opcua is not None:
            return self.opcua.url(variable_node(module_id, "status"))
        return status_url(self.control_url, module_id)

    def events(self) -> str:
        if self.opcua is not None:
            return self.opcua.url(method_node(PLANT_OBJECT, "events_since"))
        return events_url(self.control_url)

    def faults(self) -> str:
        return faults_url(self.control_url)

"""The simulated plant: modules, workpieces, clock, faults, and its REST control services.

The core (:class:`SimulatedPlant`, the clock, the event log, fault injection) does no I/O;
:mod:`flexprod.plant.service` is the FastAPI adapter over it and
:mod:`flexprod.plant.distributed` the HTTP link between processes that each own a module.
"""

from flexprod.plant.clock import Clock, TimeScale, format_clock
from flexprod.plant.distributed import HandoverRequest, HttpPeers, PeerLink, merge_module
from flexprod.plant.events import Event, EventKind, EventLog
from flexprod.plant.faults import Fault, FaultInjector, FaultMode, FaultSpec
from flexprod.plant.service import create_control_app, error_body
from flexprod.plant.simulator import SimulatedPlant

__all__ = [
    "Clock",
    "Event",
    "EventKind",
    "EventLog",
    "Fault",
    "FaultInjector",
    "FaultMode",
    "FaultSpec",
    "HandoverRequest",
    "HttpPeers",
    "PeerLink",
    "SimulatedPlant",
    "TimeScale",
    "create_control_app",
    "error_body",
    "format_clock",
    "merge_module",
]

"""How a functionality, a status and the plant's event log are addressed on each protocol.

The plant serves these names and the twin writes them into its Asset Interfaces Description;
one definition, so that what the twin describes is what the plant answers (docs/opcua.md):

- REST: ``{control URL}/{module}/functionalities/{name}`` (the paper's URL scheme);
- OPC UA (string node ids in the plant's namespace): a module object ``{module}``, its
  methods ``{module}.{functionality}``, its variables path-like ``{module}/status``,
  ``{module}/vars/{name}``; the plant-level object ``plant`` with ``plant.events_since`` and
  ``plant/last_seq``. A ``/`` is in no functionality name, so a variable never clashes with
  a method.
"""

from __future__ import annotations

__all__ = ["PLANT_OBJECT", "functionality_path", "method_node", "variable_node"]

#: the node id (and browse name) of the plant-level OPC UA object
PLANT_OBJECT = "plant"


def functionality_path(module_id: str, name: str) -> str:
    """The REST path of a functionality, below the control URL."""
    return f"{module_id}/functionalities/{name}"


def method_node(owner: str, name: str) -> str:
    """The string node id of a method: ``{module}.{functionality}``, ``plant.events_since``."""
    return f"{owner}.{name}"


def variable_node(owner: str, *path: str) -> str:
    """The string node id of a variable: ``{module}/busy``, ``{module}/vars/{name}``,
    ``plant/last_seq``."""
    return "/".join((owner, *path))

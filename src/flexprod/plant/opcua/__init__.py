"""The plant's modules over OPC UA (asyncua), beside the REST control services.

- :mod:`.server`: :func:`serve_opcua` / :class:`OpcUaPlantServer`, the methods' handlers
- :mod:`.nodes`: the address space (node ids, module and plant objects)
- :mod:`.arguments`: functionality parameters as typed method arguments
- :mod:`.refusals`: our errors as Bad status codes and ``last_error`` reasons
- :mod:`.access`: tokens and roles (UserName identity, the REST policy's roles)
- :mod:`.events`: plant events as OPC UA events

The contract is docs/opcua.md.
"""

from __future__ import annotations

from flexprod.plant.opcua.server import (
    ENDPOINT_PATH,
    OpcUaPlantServer,
    namespace_uri,
    serve_opcua,
)

__all__ = ["ENDPOINT_PATH", "OpcUaPlantServer", "namespace_uri", "serve_opcua"]

"""Digital twins: Asset Administration Shells built from the plant description.

Served over the AAS HTTP/REST API v3.0; read back from any AAS server by the client.
"""

__all__: list[str] = []

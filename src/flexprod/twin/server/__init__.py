"""Our AAS server: the AAS HTTP/REST API v3.0 (IDTA 01002) over the twin, on FastAPI."""

from flexprod.twin.server.app import PROFILES, create_aas_app
from flexprod.twin.server.store import TwinStore

__all__ = ["PROFILES", "TwinStore", "create_aas_app"]

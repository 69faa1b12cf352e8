"""The live state of the plant, read from the status services whose URLs the twin holds.

Dynamic data is not copied into the AAS; its OperationalData submodel points at each module's
``GET /{module}/status``. :func:`fetch_state` reads every one of those URLs (and no other)
and rebuilds a :class:`~flexprod.model.state.PlantState` for the agents.
"""

from __future__ import annotations

from typing import Any

import httpx

from flexprod.errors import TwinConnectionError
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant, state_from_statuses

__all__ = ["fetch_state"]


def fetch_state(twin: TwinPlant, client: httpx.Client) -> PlantState:
    """GET every status URL of the twin; httpx errors become :class:`TwinConnectionError`."""
    bodies: dict[str, dict[str, Any]] = {}
    for module_id, url in twin.status_urls.items():
        try:
            resp = client.get(url)
            resp.raise_for_status()
            body = resp.json()
        except httpx.HTTPStatusError as exc:
            raise TwinConnectionError(
                f"status service of {module_id} answered {exc.response.status_code} ({url})"
            ) from exc
        except httpx.HTTPError as exc:
            raise TwinConnectionError(f"cannot read the status of {module_id} at {url}: "
                                      f"{exc}") from exc
        except ValueError as exc:
            raise TwinConnectionError(f"the status of {module_id} at {url} is not JSON") from exc
        if not isinstance(body, dict):
            raise TwinConnectionError(f"the status of {module_id} at {url} is not an object")
        bodies[module_id] = body
    return state_from_statuses(bodies)

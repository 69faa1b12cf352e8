"""The live state of the plant, read from the status services whose URLs the twin holds.

Dynamic data is not copied into the AAS; its OperationalData submodel points at each module's
``GET /{module}/status``. :func:`fetch_state` reads every one of those URLs (and no other)
and rebuilds a :class:`~flexprod.model.state.PlantState` for the agents.
"""

from __future__ import annotations

import time
from typing import Any

import httpx

from flexprod.errors import InvariantError, TwinConnectionError
from flexprod.model.state import PlantState
from flexprod.twin.view import TwinPlant, state_from_statuses

__all__ = ["fetch_state"]


def fetch_state(twin: TwinPlant, client: httpx.Client, *, attempts: int = 8) -> PlantState:
    """GET every status URL of the twin into one consistent snapshot.

    The modules are read one after another while the plant may be working, so a workpiece
    that moves between two reads shows up twice (on the robot and at the module): such a torn
    snapshot is read again. httpx errors become :class:`TwinConnectionError`.
    """
    for _ in range(attempts):
        state = _read_once(twin, client)
        try:
            state.check_invariant()
        except InvariantError:
            time.sleep(0.005)
            continue
        return state
    raise TwinConnectionError(
        f"no consistent snapshot of the plant in {attempts} reads: workpieces kept moving"
    )


def _read_once(twin: TwinPlant, client: httpx.Client) -> PlantState:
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

"""Reading the live state through the status URLs of the twin."""

from __future__ import annotations

import httpx
import pytest

from flexprod.errors import TwinConnectionError
from flexprod.model import initial_state, load_description
from flexprod.twin.live import fetch_state
from flexprod.twin.view import twin_from_description

WP = {"id": "wp-1", "material": "steel", "shape": "sheet", "features": [], "checks": [],
      "returned": False}


def _status(module: str, places: dict[str, str | None], vars_: dict) -> dict:
    held = {wp: WP for wp in places.values() if wp}
    return {"module": module, "vars": vars_, "places": places, "workpieces": held}


def _handler(torn_reads: int) -> tuple[httpx.MockTransport, list[str]]:
    plant = load_description()
    state = initial_state(plant)
    seen: list[str] = []
    rounds = {"n": 0}

    def handle(request: httpx.Request) -> httpx.Response:
        module = request.url.path.split("/")[1]
        seen.append(module)
        if module == plant.modules[0].id:
            rounds["n"] += 1
        places = {p: None for p in state.places[module]}
        torn = rounds["n"] <= torn_reads
        if module == "robotino_7" and torn:
            places["tray"] = "wp-1"  # read before the unload finished …
        if module == "painting_1":
            places["port"] = "wp-1"  # … and after it: the workpiece shows up twice
        return httpx.Response(200, json=_status(module, places, state.vars[module]))

    return httpx.MockTransport(handle), seen


def test_a_torn_snapshot_is_read_again_until_consistent() -> None:
    twin = twin_from_description(load_description(), "http://127.0.0.1:5010")
    transport, seen = _handler(torn_reads=2)
    with httpx.Client(transport=transport) as client:
        state = fetch_state(twin, client)
    assert state.location("wp-1").module == "painting_1"  # type: ignore[union-attr]
    assert state.places["robotino_7"]["tray"] is None
    assert len(seen) == 3 * len(twin.status_urls)
    assert set(seen) == set(twin.status_urls)


def test_a_plant_that_never_settles_is_an_error() -> None:
    twin = twin_from_description(load_description(), "http://127.0.0.1:5010")
    transport, _ = _handler(torn_reads=100)
    with httpx.Client(transport=transport) as client, pytest.raises(
        TwinConnectionError, match="no consistent snapshot"
    ):
        fetch_state(twin, client, attempts=3)

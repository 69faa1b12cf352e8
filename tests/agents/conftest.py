"""Fixtures for the agent tests: the reference twin offline, states, a fake OpenAI server.

No test here may reach a real model service: the guard below makes the openai backend refuse
every base URL that is not loopback, and the fake server runs on 127.0.0.1.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from flexprod.model import PlantDescription, PlantState, initial_state, load_description
from flexprod.model.state import WorkpieceState
from flexprod.twin.view import TwinPlant, twin_from_description
from testkit import FakeOpenAI

CONTROL = "http://127.0.0.1:5010"
PAPER_CONTROL = "http://129.69.102.129:5010"


@pytest.fixture(autouse=True)
def _no_real_model_requests(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXPROD_LOOPBACK_ONLY", "1")
    monkeypatch.delenv("FLEXPROD_ALLOW_MODEL_REQUESTS", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("FLEXPROD_AGENT", raising=False)


@pytest.fixture(scope="session")
def desc() -> PlantDescription:
    return load_description()


@pytest.fixture(scope="session")
def twin(desc: PlantDescription) -> TwinPlant:
    return twin_from_description(desc, CONTROL)


@pytest.fixture
def state(desc: PlantDescription) -> PlantState:
    return initial_state(desc)


def add_returned(state: PlantState, *, material: str = "wood", features: list[str] | None = None,
                 slot: str = "B5", wp_id: str = "wp-returned-1") -> str:
    """Put a returned workpiece (a customer return) into a storage slot."""
    state.workpieces[wp_id] = WorkpieceState(wp_id, material, "nameplate",
                                             list(features if features is not None else
                                                  ["milled"]), [], True)
    state.places["storage_1"][slot] = wp_id
    state.check_invariant()
    return wp_id


@pytest.fixture
def returned_state(state: PlantState) -> PlantState:
    add_returned(state)
    return state


@pytest.fixture
def fake_openai() -> Iterator[FakeOpenAI]:
    """A fake OpenAI server on loopback; a test sets ``fake_openai.answers``."""
    with FakeOpenAI() as fake:
        yield fake


@pytest.fixture
def put_returned() -> Any:
    """The helper that puts a returned workpiece into storage (for variants in a test)."""
    return add_returned

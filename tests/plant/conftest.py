from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from flexprod.model import load_description
from flexprod.model.description import PlantDescription
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant


@pytest.fixture(scope="session")
def reference() -> PlantDescription:
    return load_description()


@pytest.fixture
def sim(reference: PlantDescription) -> SimulatedPlant:
    return SimulatedPlant(reference)


@pytest.fixture
def client(sim: SimulatedPlant) -> Iterator[TestClient]:
    with TestClient(create_control_app(sim)) as c:
        yield c

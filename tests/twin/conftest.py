"""Fixtures of the twin tests: the reference plant, its twin, our AAS app, a live server."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest
import uvicorn
from fastapi import FastAPI
from fastapi.testclient import TestClient

from flexprod.model import load_description
from flexprod.model.description import PlantDescription
from flexprod.twin.builder import TwinEnvironment, build_twin
from flexprod.twin.server import TwinStore, create_aas_app

CONTROL = "http://control.test:5010"


@pytest.fixture(scope="session")
def plant() -> PlantDescription:
    return load_description()


@pytest.fixture(scope="session")
def env(plant: PlantDescription) -> TwinEnvironment:
    return build_twin(plant, CONTROL)


@pytest.fixture(scope="session")
def app(env: TwinEnvironment) -> FastAPI:
    return create_aas_app(TwinStore(env))


@pytest.fixture(scope="session")
def api(app: FastAPI) -> TestClient:
    return TestClient(app)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LiveServer:
    """uvicorn serving an app on a free port in a thread."""

    def __init__(self, app: FastAPI):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=self.port,
                                                    log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.server.started:
            if time.monotonic() > deadline:
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


@pytest.fixture
def live() -> Iterator[type[LiveServer]]:
    yield LiveServer

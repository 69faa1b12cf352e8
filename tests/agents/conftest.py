"""Fixtures for the agent tests: the reference twin offline, states, a fake OpenAI server.

No test here may reach a real model service: the guard below makes the openai backend refuse
every base URL that is not loopback, and the fake server runs on 127.0.0.1.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest

from flexprod.model import PlantDescription, PlantState, initial_state, load_description
from flexprod.model.state import WorkpieceState
from flexprod.twin.view import TwinPlant, twin_from_description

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


class FakeOpenAI:
    """A tiny OpenAI-compatible server: canned completions, every request recorded."""

    def __init__(self) -> None:
        self.answers: list[str] = []
        self.requests: list[dict[str, Any]] = []
        self.paths: list[str] = []
        self.reject_schema = False
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:
                pass

            def _send(self, code: int, body: dict[str, Any]) -> None:
                data = json.dumps(body).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def do_GET(self) -> None:  # noqa: N802
                fake.paths.append(self.path)
                self._send(404, {"error": {"message": "not found"}})

            def do_POST(self) -> None:  # noqa: N802
                fake.paths.append(self.path)
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                if self.path != "/v1/chat/completions":
                    self._send(404, {"error": {"message": f"no route {self.path}"}})
                    return
                fake.requests.append(body)
                if fake.reject_schema and "response_format" in body:
                    self._send(400, {"error": {"message": "response_format is not supported",
                                               "type": "invalid_request_error"}})
                    return
                index = min(len([r for r in fake.requests if not (
                    fake.reject_schema and "response_format" in r)]) - 1, len(fake.answers) - 1)
                text = fake.answers[index] if fake.answers else ""
                self._send(200, {
                    "id": f"chatcmpl-{len(fake.requests)}", "object": "chat.completion",
                    "created": 0, "model": body.get("model", "fake"),
                    "choices": [{"index": 0, "finish_reason": "stop",
                                 "message": {"role": "assistant", "content": text}}],
                    "usage": {"prompt_tokens": 100 + len(fake.requests),
                              "completion_tokens": 50, "total_tokens": 150}})

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, args=(0.05,),
                                       daemon=True)

    @property
    def base_url(self) -> str:
        return self.url + "/v1"


@pytest.fixture
def fake_openai() -> Iterator[FakeOpenAI]:
    fake = FakeOpenAI()
    fake.thread.start()
    try:
        yield fake
    finally:
        fake.server.shutdown()
        fake.server.server_close()


@pytest.fixture
def put_returned() -> Any:
    """The helper that puts a returned workpiece into storage (for variants in a test)."""
    return add_returned

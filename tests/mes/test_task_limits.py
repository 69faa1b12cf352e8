"""A task the reader refuses is refused through the MES too: ``POST /plans`` answers with the
refusal (not 500) and ``POST /orders`` makes an order that ends ``refused`` with the reason
(not ``failed`` with an internal error); a terminal's colour code in a task is no number."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from mes_helpers import planner_mes

from flexprod.mes.api import create_mes_app
from flexprod.model.order import MAX_QUANTITY

#: tasks the reader refuses, and words the reason must hold
REFUSED = [
    ("produce 1000 steel sheets with a hole", [f"at most {MAX_QUANTITY}", "split"]),
    (f"produce {MAX_QUANTITY + 1} steel sheets with a hole", [f"at most {MAX_QUANTITY}"]),
    ("produce -3 steel sheets with a hole", ["-3", "positive whole number"]),
    ("make a titanium gear", ["titanium is not a material"]),
]


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    _, mes = planner_mes(tmp_path / "mes.db")
    with TestClient(create_mes_app(mes)) as test_client:
        yield test_client
    mes.store.close()


def _ended(client: TestClient, order_id: int) -> dict[str, Any]:
    for _ in range(3000):
        body: dict[str, Any] = client.get(f"/orders/{order_id}").json()
        if body["state"] in ("done", "failed", "held", "refused"):
            return body
        time.sleep(0.01)
    raise AssertionError(f"order {order_id} did not end: {body['state']}")


@pytest.mark.parametrize(("task", "words"), REFUSED)
def test_a_preview_of_a_refused_task_says_why(client: TestClient, task: str,
                                              words: list[str]) -> None:
    resp = client.post("/plans", json={"task": task})
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert body["outcome"] == "refused" and body["plans"] == [], body
    for word in words:
        assert word in body["reason"], (word, body["reason"])


@pytest.mark.parametrize(("task", "words"), REFUSED)
def test_an_order_of_a_refused_task_ends_refused(client: TestClient, task: str,
                                                 words: list[str]) -> None:
    made = client.post("/orders", json={"task": task})
    assert made.status_code == 201, made.text
    body = _ended(client, made.json()["id"])
    assert body["state"] == "refused", (body["state"], body["reason"])
    assert "internal error" not in body["reason"] and "pydantic" not in body["reason"]
    for word in words:
        assert word in body["reason"], (word, body["reason"])


def test_an_order_as_data_over_the_limit_is_a_request_error(client: TestClient) -> None:
    order = {"products": [{"quantity": MAX_QUANTITY + 1, "material": "steel",
                           "features": {"drilled": {}}}]}
    for path in ("/plans", "/orders"):
        resp = client.post(path, json={"order": order})
        assert resp.status_code == 422, (path, resp.text)
        assert "quantity" in resp.json()["error"]["message"]
    assert client.get("/orders").json() == []


def test_a_colour_code_in_a_task_is_not_read_as_a_measure(client: TestClient) -> None:
    resp = client.post("/plans", json={"task": "produce a steel sheet\x1b[31m with a hole"})
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert body["outcome"] == "planned", body["reason"]
    assert body["order"]["products"][0]["features"] == {"drilled": {}}

"""Fuzz the MES from its OpenAPI description (schemathesis) over real HTTP, behind its guard.

The schema is the MES app's own; the requests go to a running stack (plant, AAS server and
MES on loopback, planner agents) with the stack's token, so generated orders really run. No
answer may be a server error, every error has the one MES shape, every status is declared.
A second run sends no token: every answer is then a 401 in the same shape.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import strategies as st
from schemathesis.specs.openapi.checks import negative_data_rejection

from flexprod.mes.agents import make_agents
from flexprod.mes.api import create_mes_app
from flexprod.mes.executor import Mes
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.stack import Stack
from flexprod.twin.view import twin_from_description

from .fuzz_helpers import EXAMPLES, SLOW_EXAMPLES, body_json, fuzz_settings, spec_checks


def _schema() -> dict[str, Any]:
    """The MES's OpenAPI description (built without serving anything)."""
    desc = load_description()
    mes = Mes(OrderStore(":memory:"), twin_from_description(desc, "http://127.0.0.1:1"),
              make_agents("planner"))
    schema = create_mes_app(mes).openapi()
    # an event stream never ends: a request to it would wait for its end (tests/console
    # reads it); the faults service would arm random faults for the other cases to meet
    for path in ("/plant/stream", "/plant/faults"):
        schema["paths"].pop(path)
    return schema


SCHEMA = schemathesis.openapi.from_dict(_schema())
MODULES = [m.id for m in load_description().modules]
#: the hook below puts real ids into generated requests, so a request schemathesis made
#: invalid on purpose may be valid when sent: the negative-data check cannot judge those
CHECKS = [c for c in spec_checks() if c is not negative_data_rejection]


@SCHEMA.hook
def flatmap_path_parameters(context: Any, path_parameters: dict[str, Any] | None) -> Any:
    """Half of the generated ids are orders that exist and modules the plant has."""
    if not path_parameters:
        return st.just(path_parameters)
    real: dict[str, Any] = {}
    if "order_id" in path_parameters:
        real["order_id"] = st.integers(1, 4)
    if "module" in path_parameters:
        real["module"] = st.sampled_from(MODULES)
    return st.one_of(st.just(path_parameters),
                     st.fixed_dictionaries({**{k: st.just(v) for k, v in
                                               path_parameters.items()}, **real}))


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    db = Path(tmp_path_factory.mktemp("fuzz-mes")) / "mes.db"
    with Stack(time_scale="instant", db=db) as s:
        yield s


def _no_server_error(ctx: Any, response: Any, case: Any) -> None:
    assert response.status_code < 500, f"{response.status_code}: {response.content[:500]!r}"


def _error_shape(ctx: Any, response: Any, case: Any) -> None:
    if response.status_code < 400:
        return
    body = body_json(response)
    assert isinstance(body, dict) and set(body) == {"error"}, body
    assert {"type", "message"} <= set(body["error"]), body


def _run(case: Any, stack: Stack, token: str | None) -> None:
    assert stack.urls is not None
    if token is None:  # refused before routing: nothing about the routes is told (even 405)
        response = case.call(base_url=stack.urls.mes_url, timeout=30)
        assert response.status_code == 401, response.content[:300]
        _error_shape(None, response, case)
        return
    case.call_and_validate(base_url=stack.urls.mes_url, timeout=30,
                           headers={"Authorization": f"Bearer {token}"},
                           checks=[_no_server_error, _error_shape, *CHECKS])


@SCHEMA.parametrize()
@fuzz_settings(EXAMPLES)
def test_the_mes_conforms_to_its_openapi(case: Any, stack: Stack) -> None:
    _run(case, stack, stack.token)


@SCHEMA.parametrize()
@fuzz_settings(2)
def test_without_a_token_the_mes_answers_401_everywhere(case: Any, stack: Stack) -> None:
    _run(case, stack, None)


@pytest.mark.slow
@SCHEMA.parametrize()
@fuzz_settings(SLOW_EXAMPLES)
def test_the_mes_conforms_to_its_openapi_long(case: Any, stack: Stack) -> None:
    _run(case, stack, stack.token)

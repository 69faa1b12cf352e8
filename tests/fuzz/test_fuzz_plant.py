"""Fuzz the plant's control services from their OpenAPI description (schemathesis, ASGI).

Every operation, including the concrete one the description publishes per functionality
(its body schema from the parameters), gets a few generated requests against a fresh
simulated plant; some calls meet an armed fault. Each answer must be documented (status,
content type, schema), never a 5xx other than the 503 of a fault, and every error must have
our body shape.
"""

from __future__ import annotations

import itertools
from typing import Any

import pytest
import schemathesis
from hypothesis import strategies as st

from flexprod.model import load_description
from flexprod.plant.faults import FaultSpec
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant

from .fuzz_helpers import (
    EXAMPLES,
    SLOW_EXAMPLES,
    body_json,
    fuzz_settings,
    spec_checks,
)

DESCRIPTION = load_description()
SIM = SimulatedPlant(DESCRIPTION)
APP = create_control_app(SIM)
SCHEMA = schemathesis.openapi.from_asgi("/openapi.json", APP)
#: the event stream ends only on ``limit`` or ``idle_timeout_s``: an in-process client would
#: wait for ever on a generated request without them (tested in tests/plant instead)
FUZZED = SCHEMA.exclude(path="/events/stream")

MODULES = [m.id for m in DESCRIPTION.modules]
FUNCTIONALITIES = [(m.id, f.name) for m in DESCRIPTION.modules for f in m.functionalities]
#: a fault armed before every n-th call of a functionality (None: no fault)
FAULT_MODES = itertools.cycle([None, "once", None, "misread", None, "timeout", None, "always"])


@SCHEMA.hook
def flatmap_path_parameters(context: Any, path_parameters: dict[str, Any] | None) -> Any:
    """Half of the generated ids are real modules / functionalities, so routes get past 404."""
    if not path_parameters:
        return st.just(path_parameters)
    if set(path_parameters) >= {"module", "name"}:
        real = st.sampled_from(FUNCTIONALITIES).map(
            lambda mf: {**path_parameters, "module": mf[0], "name": mf[1]})
    elif "module" in path_parameters:
        real = st.sampled_from(MODULES).map(lambda m: {**path_parameters, "module": m})
    else:
        return st.just(path_parameters)
    return st.one_of(st.just(path_parameters), real)


def _no_server_error(ctx: Any, response: Any, case: Any) -> None:
    """5xx only for the documented 503 of an injected fault."""
    if response.status_code < 500:
        return
    body = body_json(response)
    if response.status_code == 503 and body.get("error", {}).get("type") == "fault":
        assert isinstance(body["error"].get("retryable"), bool), body
        return
    raise AssertionError(f"server error {response.status_code}: {response.content[:500]!r}")


def _error_shape(ctx: Any, response: Any, case: Any) -> None:
    """Every error body is ``{"error": {"type": str, "message": str, ...}}``."""
    if response.status_code < 400:
        return
    body = body_json(response)
    assert isinstance(body, dict) and set(body) == {"error"}, body
    err = body["error"]
    assert isinstance(err.get("type"), str) and err["type"], body
    assert isinstance(err.get("message"), str) and err["message"], body


def _arm_fault(case: Any) -> None:
    mode = next(FAULT_MODES)
    path = case.operation.path
    if mode is None or path.count("/") != 3 or "{" in path:
        return
    module, _, name = path.strip("/").split("/")
    SIM.inject_fault(FaultSpec(module=module, functionality=name, mode=mode, after_s=5))


def _run(case: Any) -> None:
    SIM.reset()  # every example starts from a fresh plant: independent, replayable
    if case.method == "POST":
        _arm_fault(case)
    case.call_and_validate(checks=[_no_server_error, _error_shape, *spec_checks()])
    SIM.state.check_invariant()


@FUZZED.parametrize()
@fuzz_settings(EXAMPLES)
def test_control_services_conform_to_their_openapi(case: Any) -> None:
    _run(case)


@pytest.mark.slow
@FUZZED.parametrize()
@fuzz_settings(SLOW_EXAMPLES)
def test_control_services_conform_to_their_openapi_long(case: Any) -> None:
    _run(case)

"""Fuzz our AAS API v3.0 server from its OpenAPI description (schemathesis, ASGI).

Half of the generated ids are real: shells, submodels (directly and through their shell),
idShort paths of their elements, concept descriptions, so requests reach the serialisers and
the delegated invocation (which goes, in process, to a simulated plant). Every answer must be
documented (status, content type, schema), never a 5xx, and every error the spec's Result.
"""

from __future__ import annotations

from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import strategies as st

from flexprod.model import load_description
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.twin.builder import build_twin
from flexprod.twin.ids import b64url_encode as enc
from flexprod.twin.server import TwinStore, create_aas_app
from flexprod.twin.server.serialize import element_paths

from .fuzz_helpers import EXAMPLES, SLOW_EXAMPLES, body_json, fuzz_settings, spec_checks

CONTROL = "http://control.test:5010"
DESCRIPTION = load_description()
SIM = SimulatedPlant(DESCRIPTION)
ENV = build_twin(DESCRIPTION, CONTROL)
APP = create_aas_app(TwinStore(ENV),
                     control_transport=httpx.ASGITransport(create_control_app(SIM)))
SCHEMA = schemathesis.openapi.from_asgi("/openapi.json", APP)


def _real_path_parameters() -> list[dict[str, str]]:
    """Every (shell, submodel, element path) of the twin, and every concept description."""
    combos: list[dict[str, str]] = []
    submodels = {sm.id: sm for sm in ENV.submodels}
    for shell in ENV.shells:
        for sm_id in ENV.submodel_order[shell.id]:
            for path in element_paths(submodels[sm_id], "") or [""]:
                combos.append({"aas_id": enc(shell.id), "submodel_id": enc(sm_id),
                               "path": path})
    combos.extend({"cd_id": enc(cd.id)} for cd in ENV.concept_descriptions)
    return combos


REAL = _real_path_parameters()


@SCHEMA.hook
def flatmap_path_parameters(context: Any, path_parameters: dict[str, Any] | None) -> Any:
    """Half the time, ids (and paths) of objects the twin really holds."""
    if not path_parameters:
        return st.just(path_parameters)
    keys = set(path_parameters)
    choices = sorted({tuple(sorted((k, c[k]) for k in keys)) for c in REAL
                      if keys <= set(c) and all(c[k] for k in keys)})
    if not choices:
        return st.just(path_parameters)
    return st.one_of(st.just(path_parameters),
                     st.sampled_from(choices).map(lambda kv: {**path_parameters, **dict(kv)}))


def _no_server_error(ctx: Any, response: Any, case: Any) -> None:
    # 501 is the spec's "not implemented", declared for asynchronous invocation
    declared = response.status_code == 501 and "/invoke-async" in case.path
    assert response.status_code < 500 or declared, (
        f"server error {response.status_code}: {response.content[:500]!r}")


def _result_shape(ctx: Any, response: Any, case: Any) -> None:
    """Every error is the spec's Result, its message code the HTTP status."""
    if response.status_code < 400:
        return
    body = body_json(response)
    assert isinstance(body, dict) and isinstance(body.get("messages"), list), body
    assert body["messages"], body
    for message in body["messages"]:
        assert message["code"] == str(response.status_code), body
        assert message["messageType"] == "Error" and message["text"], body
        assert message["timestamp"].endswith("Z"), body


def _run(case: Any) -> None:
    SIM.reset()
    case.call_and_validate(checks=[_no_server_error, _result_shape, *spec_checks()])
    SIM.state.check_invariant()


@SCHEMA.parametrize()
@fuzz_settings(EXAMPLES)
def test_aas_server_conforms_to_its_openapi(case: Any) -> None:
    _run(case)


@pytest.mark.slow
@SCHEMA.parametrize()
@fuzz_settings(SLOW_EXAMPLES)
def test_aas_server_conforms_to_its_openapi_long(case: Any) -> None:
    _run(case)

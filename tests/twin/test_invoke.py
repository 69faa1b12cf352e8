"""Invoking a functionality's Operation through the AAS server reaches the control service."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from fastapi.testclient import TestClient

from flexprod.twin.builder import TwinEnvironment
from flexprod.twin.ids import b64url_encode as enc
from flexprod.twin.server import TwinStore, create_aas_app

from .conftest import CONTROL

FUNCS = "urn:flexprod:ias_lab:sm:robotino_7:Functionalities"
INVOKE = f"/submodels/{enc(FUNCS)}/submodel-elements/move_dock.Invoke/invoke"


class Control:
    """A tiny control service recording what it was asked to do."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, dict[str, Any]]] = []
        self.app = FastAPI()

        @self.app.post("/{module}/functionalities/{name}")
        async def call(module: str, name: str, request: Request) -> JSONResponse:
            body = await request.json()
            self.calls.append((f"{module}/{name}", body))
            if body.get("target") == "robotino_7":
                return JSONResponse({"error": {"type": "precondition",
                                               "message": "the target must be a production "
                                                          "module, not a robot"}},
                                    status_code=409)
            return JSONResponse({"ok": True, "module": module, "functionality": name,
                                 "params": body})


@pytest.fixture
def control() -> Control:
    return Control()


@pytest.fixture
def api(env: TwinEnvironment, control: Control) -> TestClient:
    return TestClient(create_aas_app(TwinStore(env),
                                     control_transport=httpx.ASGITransport(control.app)))


def arg(name: str, value: str, value_type: str = "xs:string") -> dict[str, Any]:
    return {"value": {"modelType": "Property", "idShort": name, "valueType": value_type,
                      "value": value}}


def outputs(result: dict[str, Any]) -> dict[str, Any]:
    return {o["value"]["idShort"]: o["value"].get("value") for o in result["outputArguments"]}


def test_invoke_delegates_the_input_variables_to_the_control_url(api: TestClient,
                                                                  control: Control) -> None:
    r = api.post(INVOKE, json={"inputArguments": [arg("target", "cnc_1")],
                               "clientTimeoutDuration": "PT10S"})
    assert r.status_code == 200, r.text
    result = r.json()
    assert result["executionState"] == "Completed" and result["success"] is True
    assert control.calls == [("robotino_7/move_dock", {"target": "cnc_1"})]
    out = outputs(result)
    assert out["Success"] == "true"
    assert json.loads(out["Response"])["functionality"] == "move_dock"


def test_a_refusal_of_the_control_service_is_a_failed_result(api: TestClient) -> None:
    result = api.post(INVOKE, json={"inputArguments": [arg("target", "robotino_7")]}).json()
    assert result["executionState"] == "Failed" and result["success"] is False
    assert "production module" in result["messages"][0]["text"]
    assert result["messages"][0]["code"] == "409"


def test_value_only_invoke_and_typed_arguments(api: TestClient, control: Control) -> None:
    drill = (f"/submodels/{enc('urn:flexprod:ias_lab:sm:cnc_1:Functionalities')}"
             "/submodel-elements/drill.Invoke/invoke")
    result = api.post(drill, json={"inputArguments": [arg("diameter_mm", "8.5", "xs:double")]})
    assert result.json()["success"] is True
    assert control.calls[-1] == ("cnc_1/drill", {"diameter_mm": 8.5})
    value = api.post(drill + "/$value", json={"inputArguments": {"depth_mm": 2}}).json()
    assert value["success"] is True and value["outputArguments"]["Success"] is True
    assert control.calls[-1] == ("cnc_1/drill", {"depth_mm": 2})
    # no parameters at all
    undock = (f"/submodels/{enc(FUNCS)}/submodel-elements/undock.Invoke/invoke")
    assert api.post(undock, json={}).json()["success"] is True
    assert control.calls[-1] == ("robotino_7/undock", {})


def test_bad_invocations_are_400(api: TestClient, control: Control) -> None:
    r = api.post(INVOKE, json={"inputArguments": [arg("speed", "3")]})
    assert r.status_code == 400 and "unknown input argument" in r.json()["messages"][0]["text"]
    r = api.post(INVOKE, content=b"{not json", headers={"Content-Type": "application/json"})
    assert r.status_code == 400
    r = api.post(INVOKE, content=b"{not json")  # no media type: not taken at all
    assert r.status_code == 415
    r = api.post(INVOKE, json={"inputArguments": [{"value": {"modelType": "Nonsense"}}]})
    assert r.status_code == 400
    not_an_op = f"/submodels/{enc(FUNCS)}/submodel-elements/move_dock.Name/invoke"
    assert api.post(not_an_op, json={}).status_code == 400
    assert control.calls == []


def test_an_unreachable_control_service_is_a_failed_result(env: TwinEnvironment) -> None:
    def refuse(request: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("connection refused", request=request)

    api = TestClient(create_aas_app(TwinStore(env),
                                    control_transport=httpx.MockTransport(refuse)))
    result = api.post(INVOKE, json={"inputArguments": [arg("target", "cnc_1")]}).json()
    assert result["executionState"] == "Failed"
    assert "unreachable" in result["messages"][0]["text"]
    assert f"{CONTROL}/robotino_7/functionalities/move_dock" in result["messages"][0]["text"]


@pytest.mark.parametrize("plant_knows_the_caller", [True, False])
def test_the_plant_hears_who_invoked(env: TwinEnvironment, plant_knows_the_caller: bool) -> None:
    """Found by attacking: a call made through the AAS server was recorded at the plant as
    the AAS server's own token ("internal (operator)"), not as the operator who invoked it.
    It now carries the caller's token; a plant that does not know it (401, nothing done)
    gets the AAS server's own."""
    from flexprod.security.client import BearerAuth
    from flexprod.security.guard import AccessConfig
    from flexprod.security.tokens import Principal, Role, TokenSet

    caller, own = "op-token-0000000000001", "aas-server-token-00001"
    heard: list[str] = []
    plant = FastAPI()

    @plant.post("/{module}/functionalities/{name}")
    async def call(request: Request) -> JSONResponse:
        token = request.headers.get("authorization", "")
        heard.append(token)
        if token == f"Bearer {caller}" and not plant_knows_the_caller:
            return JSONResponse({"error": {"type": "unauthorized"}}, status_code=401)
        return JSONResponse({"ok": True})

    access = AccessConfig(tokens=TokenSet([(caller, Principal("op", Role.OPERATOR))]))
    app = create_aas_app(TwinStore(env), control_transport=httpx.ASGITransport(plant),
                         access=access, control_auth=BearerAuth(own))
    client = TestClient(app, base_url="http://127.0.0.1")
    res = client.post(INVOKE, json={"inputArguments": [arg("target", "cnc_1")]},
                      headers={"Authorization": f"Bearer {caller}"})
    assert res.status_code == 200 and res.json()["success"] is True, res.text
    expected = [f"Bearer {caller}"] if plant_knows_the_caller else [f"Bearer {caller}",
                                                                     f"Bearer {own}"]
    assert heard == expected

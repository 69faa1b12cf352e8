"""Third-party OPC UA clients: asyncua's command-line tools (``uals``, ``uaread``, ``uacall``)
browse and call a module of a plant behind tokens; ``flexprod plant serve --opcua`` serves."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from asyncua import Client

from flexprod.model import load_description
from flexprod.plant.opcua import OpcUaPlantServer, serve_opcua
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant
from flexprod.security import AccessConfig, Principal, Role, TokenSet
from flexprod.stack import ServerThread, free_port

OPERATOR = "operator-secret-0123456789abcdef"
TOKENS = TokenSet([(OPERATOR, Principal("tool", Role.OPERATOR))])


def tool(name: str) -> str:
    """A console script of the venv (next to the interpreter, or on PATH)."""
    here = Path(sys.executable).with_name(name)
    found = str(here) if here.exists() else shutil.which(name)
    if found is None:
        pytest.skip(f"{name} is not installed")
    return found


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[SimulatedPlant, OpcUaPlantServer]]:
    plant = SimulatedPlant(load_description())
    access = AccessConfig(tokens=TOKENS)
    app = create_control_app(plant, access=access)
    opcua = serve_opcua(app, plant, port=free_port(), access=access)
    rest = ServerThread(app, name="plant control services").start()
    try:
        yield plant, opcua
    finally:
        rest.stop()


def ua_tool(name: str, opcua: OpcUaPlantServer, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([tool(name), "-u", opcua.endpoint, "--user", "flexprod",
                           "--password", OPERATOR, *args],
                          capture_output=True, text=True, timeout=60)


def test_uals_browses_the_modules(served: tuple[SimulatedPlant, OpcUaPlantServer]) -> None:
    plant, opcua = served
    done = ua_tool("uals", opcua, "-n", "ns=2;s=robotino_7", "-l")
    assert done.returncode == 0, done.stderr
    for name in ("move_dock", "load", "busy", "status", "last_error", "vars", "places"):
        assert name in done.stdout


def test_uaread_and_uacall_call_a_module(served: tuple[SimulatedPlant, OpcUaPlantServer]
                                          ) -> None:
    plant, opcua = served
    plant.reset()
    read = ua_tool("uaread", opcua, "-n", "ns=2;s=robotino_7/status")
    assert read.returncode == 0, read.stderr
    assert json.loads(read.stdout.strip())["module"] == "robotino_7"
    called = ua_tool("uacall", opcua, "-n", "ns=2;s=robotino_7", "-m", "2:move_dock",
                     "-t", "string", "tool-1,cnc_1")
    assert called.returncode == 0, called.stdout + called.stderr
    assert '\\"ok\\": true' in called.stdout or '"ok": true' in called.stdout
    assert plant.status("robotino_7")["vars"] == {"location": "cnc_1", "docked": True}
    refused = ua_tool("uacall", opcua, "-n", "ns=2;s=robotino_7", "-m", "2:unload",
                      "-t", "string", "tool-2")
    assert refused.returncode == 1 and "BadInvalidState" in refused.stdout
    reason = ua_tool("uaread", opcua, "-n", "ns=2;s=robotino_7/last_error")
    assert '"request_id": "tool-2"' in reason.stdout
    anonymous = subprocess.run([tool("uals"), "-u", opcua.endpoint, "-n", "ns=2;s=cnc_1"],
                               capture_output=True, text=True, timeout=60)
    assert anonymous.returncode != 0 and "BadIdentityTokenRejected" in (
        anonymous.stdout + anonymous.stderr)


@pytest.mark.slow
def test_flexprod_plant_serve_opcua_serves(tmp_path: Path) -> None:
    port, opcua_port = free_port(), free_port()
    tokens = tmp_path / "tokens.yaml"
    tokens.write_text(f"tokens:\n  - {{name: ops, role: operator, token: {OPERATOR}}}\n")
    tokens.chmod(0o600)
    proc = subprocess.Popen(
        [sys.executable, "-m", "flexprod", "plant", "serve", "--port", str(port),
         "--opcua", str(opcua_port), "--tokens", str(tokens)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "COLUMNS": "200"})
    endpoint = f"opc.tcp://127.0.0.1:{opcua_port}/flexprod/"
    try:
        body = _call_when_up(endpoint)
        assert body["ok"] is True and body["events"][0]["by"] == "ops (operator)"
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert f"OPC UA on {endpoint}" in out


def _call_when_up(endpoint: str) -> dict[str, Any]:
    import asyncio

    async def go() -> dict[str, Any]:
        client = Client(endpoint, timeout=10)
        client.set_user("flexprod")
        client.set_password(OPERATOR)
        async with client:
            ns = await client.get_namespace_index("urn:flexprod:plant:" + _plant_id())
            robot = await client.nodes.objects.get_child(f"{ns}:robotino_7")
            return dict(json.loads(await robot.call_method(f"{ns}:move_dock", "cli-1",
                                                           "cnc_1")))

    deadline = time.monotonic() + 30
    while True:
        try:
            return asyncio.run(go())
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def _plant_id() -> str:
    return load_description().id

"""A killed and restarted OPC UA module: the plant process (REST + OPC UA) is killed with
SIGKILL mid-order and started again on its state file; the MES, which reaches it only over
OPC UA, reconnects and resends with the same request id, and the order ends done with no
functionality executed twice."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from flexprod.mes.agents import make_agents
from flexprod.mes.executor import Mes, MesConfig
from flexprod.mes.store import OrderStore
from flexprod.model import load_description
from flexprod.stack import free_port
from flexprod.twin.interfaces import OpcUaAddress
from flexprod.twin.view import twin_from_description

TASK = "produce a steel sheet with a hole"
TOKEN = "opcua-restart-test-token-0123456789"

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


def _start_plant(port: int, opcua: int, state: Path) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-c", "from flexprod.cli import main; main()", "plant", "serve",
           "--port", str(port), "--opcua", str(opcua), "--state", str(state),
           "--time-scale", "100"]
    env = {**os.environ, "FLEXPROD_TOKEN": TOKEN}
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def _wait_up(url: str, proc: subprocess.Popen[bytes], timeout_s: float = 30) -> None:
    deadline = time.monotonic() + timeout_s
    headers = {"Authorization": f"Bearer {TOKEN}"}
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        try:
            if httpx.get(url + "/events", headers=headers, timeout=1).status_code == 200:
                time.sleep(0.3)  # the OPC UA server starts in the app's lifespan, just after
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.05)
    raise AssertionError("the plant did not come up")


async def _until_drilling(mes: Mes, order_id: int) -> None:
    deadline = time.monotonic() + 30
    while not any(c["functionality"] == "drill" and c["state"] == "sent"
                  for c in mes.store.calls(order_id)):
        assert time.monotonic() < deadline, "the order never reached the drilling"
        await asyncio.sleep(0.005)


def test_a_killed_opc_ua_plant_is_reconnected_and_the_order_ends_done(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXPROD_TOKEN", TOKEN)  # the MES's token, as the plant's
    port, opcua = free_port(), free_port()
    control = f"http://127.0.0.1:{port}"
    state = tmp_path / "plant.db"
    desc = load_description()
    address = OpcUaAddress(f"opc.tcp://127.0.0.1:{opcua}/flexprod/",
                           f"urn:flexprod:plant:{desc.id}")
    twin = twin_from_description(desc, control, opcua=address)
    proc = _start_plant(port, opcua, state)
    try:
        _wait_up(control, proc)

        async def run() -> dict[str, object]:
            nonlocal proc
            mes = Mes(OrderStore(tmp_path / "mes.db"), twin, make_agents("planner"),
                      config=MesConfig(call_timeout_s=30))
            await mes.start()
            try:
                order_id = (await mes.submit(TASK))["id"]
                await _until_drilling(mes, order_id)
                proc.kill()  # SIGKILL mid-call: the MES's session is gone with it
                proc.wait(10)
                proc = _start_plant(port, opcua, state)
                await asyncio.to_thread(_wait_up, control, proc)
                return await mes.wait(order_id, timeout_s=90)
            finally:
                await mes.close()
                mes.store.close()

        detail = asyncio.run(run())
        events = httpx.get(control + "/events", headers={"Authorization": f"Bearer {TOKEN}"},
                           timeout=10).json()
    finally:
        proc.kill()
        proc.wait(10)
    assert detail["state"] == "done", detail.get("reason")
    calls = detail["calls"]
    assert isinstance(calls, list) and all(c["url"].startswith("opc.tcp://") for c in calls)
    assert all(c["state"] == "done" for c in calls)
    drill = [c for c in calls if c["functionality"] == "drill"]
    assert len(drill) == 1  # resent with the same key, not retried as a new call
    kinds = [e["kind"] for e in detail["events"]]  # type: ignore[attr-defined]
    assert "resend" in kinds, kinds
    executed = [e for e in events if e["kind"] == "call"]
    assert [e["functionality"] for e in executed] == [c["functionality"] for c in calls]

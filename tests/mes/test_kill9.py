"""Once for real: an MES process killed with SIGKILL mid-order resumes on its SQLite file."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from flexprod.stack import Stack, free_port
from testkit import authed

TASK = "produce a steel sheet with a hole"


def _start_mes(aas_url: str, db: Path, port: int) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-c", "from flexprod.cli import main; main()", "serve",
           "--aas", aas_url, "--db", str(db), "--mes-port", str(port)]
    env = {**os.environ, "FLEXPROD_AGENT": "planner"}
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def _wait_up(url: str, proc: subprocess.Popen[bytes], timeout_s: float = 30) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        try:
            if authed.get(url + "/", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.05)
    raise AssertionError("the MES did not come up")


def _order(url: str, order_id: int) -> dict[str, Any]:
    return authed.get(f"{url}/orders/{order_id}", timeout=5).json()


def test_kill_9_mid_order_then_restart_completes_the_order(tmp_path: Path) -> None:
    db = tmp_path / "mes.db"
    # 25×: the drilling (40 s) lasts 1.6 s, time enough to see it sent and kill the MES even on
    # a busy machine (at 100× a poll once came back after the drilling had ended)
    with Stack(time_scale="25", with_mes=False) as stack:
        assert stack.urls is not None
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        proc = _start_mes(stack.urls.aas_url, db, port)
        try:
            _wait_up(url, proc)
            order_id = authed.post(url + "/orders", json={"task": TASK}).json()["id"]
            deadline = time.monotonic() + 30
            while True:  # kill it while the drilling is in flight
                calls = _order(url, order_id)["calls"]
                if any(c["functionality"] == "drill" and c["state"] == "sent" for c in calls):
                    break
                assert time.monotonic() < deadline, "the order never reached the drilling"
                time.sleep(0.01)
            proc.kill()  # SIGKILL: no clean-up of any kind
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
        with sqlite3.connect(db) as conn:
            state = conn.execute("SELECT state FROM orders WHERE id = ?", (order_id,)).fetchone()
            sent = conn.execute("SELECT functionality, idempotency_key FROM calls WHERE "
                                "state = 'sent'").fetchall()
        assert state == ("running",)
        assert [s[0] for s in sent] == ["drill"]

        proc = _start_mes(stack.urls.aas_url, db, port)
        try:
            _wait_up(url, proc)
            deadline = time.monotonic() + 60
            while (detail := _order(url, order_id))["state"] not in ("done", "held", "failed"):
                assert time.monotonic() < deadline, "the resumed order did not finish"
                time.sleep(0.05)
        finally:
            proc.terminate()
            proc.wait(10)

        assert detail["state"] == "done", detail["reason"]
        calls = detail["calls"]
        unfinished = [(c["functionality"], c["state"], c["attempt"], c.get("error_type"))
                      for c in calls if c["state"] != "done" or c["result"] is None]
        assert unfinished == [], unfinished
        drill = [c for c in calls if c["functionality"] == "drill"]
        assert [c["idempotency_key"] for c in drill] == [sent[0][1]]
        assert len({c["idempotency_key"] for c in calls}) == len(calls)
        assert any(e["kind"] == "resume" for e in detail["events"])
        # the plant's own log: every call executed exactly once, nothing lost or duplicated
        events = authed.get(stack.urls.control_url + "/events").json()
        executed = [e for e in events if e["kind"] == "call"]
        assert len(executed) == len(calls)
        assert [e["functionality"] for e in executed] == [c["functionality"] for c in calls]
        plant_state = authed.get(stack.urls.control_url + "/state").json()
        wp = detail["summary"]["workpiece"]
        assert wp["features"] == ["drilled"]
        slots = plant_state["places"]["storage_1"]
        assert slots[wp["location"]["place"]] == wp["id"]
        held = [w for places in plant_state["places"].values() for w in places.values() if w]
        assert sorted(held) == sorted(plant_state["workpieces"])  # each exactly once
        assert len(held) == len(set(held)) == 12


pytestmark = pytest.mark.timeout(120)

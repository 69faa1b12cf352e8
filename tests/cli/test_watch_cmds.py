"""flexprod status, orders, order N [--follow], events and approve against a real running
system: the whole stack on loopback, reached over HTTP with the token it published."""

from __future__ import annotations

import json
import os
import queue
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from typer.testing import CliRunner

from flexprod.cli import app
from flexprod.stack import Stack
from testkit import authed

runner = CliRunner()
TASK = "produce a steel sheet with a hole"
MODULES = ("storage_1", "inspection_1", "robotino_7", "cnc_1", "painting_1", "laser_1")
PAPER_LINE = re.compile(r"^\[[a-z0-9_]+\] \[\d\d:\d\d:\d\d\] \S", re.MULTILINE)


def _out(res: Any) -> str:
    """stdout and stderr together, on one line (rich wraps long lines)."""
    return " ".join((res.output + (getattr(res, "stderr", "") or "")).split())


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    """A running system whose orders take a few seconds (time scale 60: the paper's task,
    214 simulated seconds, takes about 4 s), so that a running order can be attached to."""
    with Stack(time_scale="60") as running:
        yield running


@pytest.fixture
def mes(stack: Stack) -> str:
    """The MES's URL, on a plant with its full stock again (each test's orders have ended)."""
    assert stack.urls is not None
    assert authed.post(stack.urls.control_url + "/admin/reset").status_code == 200
    return stack.urls.mes_url


def _submit(mes: str, **body: Any) -> int:
    resp = authed.post(mes + "/orders", json={"task": TASK} | body)
    assert resp.status_code == 201, resp.text
    return int(resp.json()["id"])


def _until(mes: str, order_id: int, *states: str, timeout: float = 30) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while (row := authed.get(f"{mes}/orders/{order_id}").json())["state"] not in states:
        assert time.monotonic() < deadline, row["state"]
        time.sleep(0.05)
    return dict(row)


def test_status_shows_the_mes_the_orders_and_all_six_modules(mes: str) -> None:
    res = runner.invoke(app, ["status", "--mes", mes], env={"COLUMNS": "250"})
    assert res.exit_code == 0, _out(res)
    out = _out(res)
    assert f"MES {mes}: plant IAS matrix production laboratory (ias_lab), backend planner" \
        in out
    assert "6 modules" in out
    for module in MODULES:
        assert module in out
    assert "A2 wp-steel-2" in out  # a workpiece at its place in the storage
    data = json.loads(runner.invoke(app, ["status", "--mes", mes, "--json"]).stdout)
    assert [m["id"] for m in data["plant"]["modules"]] == list(MODULES)
    assert data["mes"]["backend"] == "planner" and "orders" in data["stats"]


def test_status_with_the_mes_unreachable_names_the_url_and_exits_1() -> None:
    url = "http://127.0.0.1:9"
    res = runner.invoke(app, ["status", "--mes", url])
    assert res.exit_code == 1
    assert f"cannot reach the MES at {url}" in _out(res)
    assert "Traceback" not in _out(res)


def test_orders_lists_a_submitted_order(mes: str) -> None:
    order_id = _submit(mes)
    res = runner.invoke(app, ["orders", "--mes", mes], env={"COLUMNS": "250"})
    assert res.exit_code == 0, _out(res)
    row = next(line for line in res.stdout.splitlines() if re.match(rf"^│ +{order_id} │", line))
    assert TASK in row and "local (admin)" in row
    rows = json.loads(runner.invoke(app, ["orders", "--mes", mes, "--json"]).stdout)
    assert {"id": order_id, "task": TASK}.items() <= rows[-1].items()
    done = _until(mes, order_id, "done")
    listed = runner.invoke(app, ["orders", "--mes", mes, "--state", "done", "--json"])
    assert order_id in [o["id"] for o in json.loads(listed.stdout)]
    assert all(o["state"] == "done" for o in json.loads(listed.stdout))
    assert done["workpiece"]
    bad = runner.invoke(app, ["orders", "--mes", mes, "--state", "finished"])
    assert bad.exit_code == 64 and "awaiting_approval" in _out(bad)


def test_order_follow_attaches_to_a_running_order_and_ends_done(mes: str) -> None:
    order_id = _submit(mes)
    _until(mes, order_id, "running")
    res = runner.invoke(app, ["order", str(order_id), "--follow", "--mes", mes],
                        env={"COLUMNS": "250"})
    assert res.exit_code == 0, _out(res)
    out = _out(res)
    assert f"Order {order_id}: {TASK}" in out
    assert "Process plan for order" in out  # its history first, the plan with it
    assert "✓ Step 9 (S2 on storage_1) done." in out
    assert out.rstrip().split("Outcome: ")[-1].startswith("done")
    assert out.count(f"Order {order_id} done") == 0  # said once, by the outcome line
    assert authed.get(f"{mes}/orders/{order_id}").json()["state"] == "done"


def test_order_shows_state_plan_and_where_the_workpiece_is(mes: str) -> None:
    order_id = _submit(mes)
    done = _until(mes, order_id, "done")
    res = runner.invoke(app, ["order", str(order_id), "--mes", mes], env={"COLUMNS": "250"})
    assert res.exit_code == 0, _out(res)
    out = _out(res)
    assert "state done" in out and "understood 1 × steel sheet · drilled" in out
    assert "Plan of " + done["workpiece"] in out and "workpiece=" + done["workpiece"] in out
    where = done["summary"]["products"][0]["location"]
    assert f"{done['workpiece']} │ {where['module']}/{where['place']}" in out
    same = runner.invoke(app, ["order", "show", str(order_id), "--mes", mes, "--json"])
    assert json.loads(same.stdout)["id"] == order_id
    # a finished order followed: its history and the run's exit code at once
    again = runner.invoke(app, ["order", str(order_id), "-f", "--mes", mes, "--json"])
    assert again.exit_code == 0 and json.loads(again.stdout)["outcome"] == "done"


def test_an_unknown_order_is_exit_1_with_a_clear_error(mes: str) -> None:
    for args in (["order", "9999"], ["order", "9999", "--follow"], ["approve", "9999"]):
        res = runner.invoke(app, [*args, "--mes", mes])
        assert res.exit_code == 1, args
        assert f"no order 9999 at the MES at {mes}" in _out(res)


def test_events_prints_the_plant_log_in_the_papers_form(mes: str) -> None:
    _until(mes, _submit(mes), "done")
    res = runner.invoke(app, ["events", "--mes", mes], env={"COLUMNS": "250"})
    assert res.exit_code == 0, _out(res)
    lines = PAPER_LINE.findall(res.stdout)
    assert len(lines) > 20
    assert re.search(r"^\[storage_1\] \[\d\d:\d\d:\d\d\] Storage module has stored wp-\S+ in "
                     r"slot", res.stdout, re.MULTILINE)
    last = json.loads(runner.invoke(app, ["events", "--mes", mes, "--last", "3",
                                          "--json"]).stdout)
    assert len(last) == 3
    since = runner.invoke(app, ["events", "--mes", mes, "--since", str(last[0]["seq"])])
    assert len(PAPER_LINE.findall(since.stdout)) == 2


def test_events_follow_prints_new_events_as_they_come(mes: str) -> None:
    last = authed.get(mes + "/plant/events", params={"last": 1}).json()[0]["seq"]
    proc = subprocess.Popen([sys.executable, "-m", "flexprod", "events", "--follow", "--since",
                             str(last), "--mes", mes], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env=os.environ | {"COLUMNS": "250"})
    lines: queue.Queue[str] = queue.Queue()
    out = proc.stdout
    assert out is not None
    threading.Thread(target=lambda: [lines.put(line) for line in out], daemon=True).start()
    try:
        order_id = _submit(mes)
        seen: list[str] = []
        deadline = time.monotonic() + 30
        while not seen or "has stored" not in seen[-1]:
            seen.append(lines.get(timeout=max(deadline - time.monotonic(), 0.01)))
        assert all(PAPER_LINE.match(line) for line in seen), seen
        assert "retrieved" in seen[0]  # nothing from before --since
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    _until(mes, order_id, "done")


def test_approve_lets_a_waiting_order_run_to_done(mes: str) -> None:
    order_id = _submit(mes, approval="manual")
    _until(mes, order_id, "awaiting_approval")
    shown = runner.invoke(app, ["order", str(order_id), "--mes", mes])
    assert f"flexprod approve {order_id}" in _out(shown)
    res = runner.invoke(app, ["approve", str(order_id), "--mes", mes])
    assert res.exit_code == 0, _out(res)
    assert f"Order {order_id} approved" in _out(res)
    done = authed.get(f"{mes}/orders/{order_id}", params={"wait_s": 60}).json()
    assert done["state"] == "done", done["reason"]
    assert done["approval"] == "approved"
    again = runner.invoke(app, ["approve", str(order_id), "--mes", mes])
    assert again.exit_code == 1
    assert f"order {order_id} cannot be approved: order {order_id} is already done" \
        in _out(again)


def test_recover_and_cancel_a_held_order_from_the_command_line(stack: Stack, mes: str) -> None:
    """A new user found no command for them (only curl): a broken tool holds the order with
    its piece back in storage; once the tool is fixed, ``flexprod recover`` finishes it; a
    second held order is cancelled with ``flexprod cancel``."""
    assert stack.urls is not None
    control = stack.urls.control_url
    fault = {"module": "cnc_1", "functionality": "drill", "mode": "broken_tool"}
    for command, end in (("recover", "done"), ("cancel", "cancelled")):
        assert authed.post(control + "/faults", json=fault).status_code in (200, 201)
        order_id = _submit(mes)
        _until(mes, order_id, "held", timeout=60)
        assert authed.delete(control + "/faults").status_code in (200, 204)
        res = runner.invoke(app, [command, str(order_id), "--mes", mes, "--json"])
        assert res.exit_code == 0, _out(res)
        assert json.loads(res.stdout)["id"] == order_id
        final = _until(mes, order_id, end, "held", "failed", timeout=60)
        assert final["state"] == end, final["reason"]
    again = runner.invoke(app, ["recover", str(order_id), "--mes", mes])
    assert again.exit_code == 1 and f"order {order_id} cannot be recovered" in _out(again)
